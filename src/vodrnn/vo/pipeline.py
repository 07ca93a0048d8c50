"""The monocular VO pipeline: online (:meth:`MonocularVO.step`) and over a sequence (:meth:`MonocularVO.run`).

For each new frame k: features and correspondences with frame k-1
(:mod:`~vodrnn.vo.features`), essential matrix and pose (:mod:`~vodrnn.vo.motion`),
the moments of the inlier pixel motion, and a :class:`~vodrnn.vo.log.FrameStatus`.

Hard frames never stop the pipeline.  Checks, in order:

1. fewer than ``min_matches`` matches (black or textureless image, lost track):
   TOO_FEW_MATCHES, the previous increment is repeated;
2. the parallax left once the best pure rotation is removed is below
   ``min_parallax`` px (duplicate frame, standstill, turning on the spot): the
   translation is unobservable, DEGENERATE with the rotation of that pure-rotation
   fit (zero for a still camera) and the previous direction; repeating the
   previous increment here would accumulate a turn while the car waits;
3. no essential matrix or fewer than ``min_inliers`` inliers: DEGENERATE with the
   pure-rotation fit where the parallax is below ``low_parallax`` px (distant scenery in
   a turn: MSAC then finds an essential matrix with every point behind a camera), else
   the previous increment is repeated;
4. a rotation above ``max_rotation_deg``: FALLBACK, the previous increment is repeated;
5. a parallax below ``low_parallax`` px, where the essential matrix is
   ill-conditioned (short baseline, e.g. pulling away while turning), and a
   rotation that disagrees with the pure-rotation fit by more than
   ``max_rotation_disagreement_deg``, when the pure rotation is also the better
   model of the matches (GRIC, :func:`~vodrnn.vo.motion.rotation_explains_better`):
   DEGENERATE with the pure-rotation fit and the previous direction (the symptom of
   a wrong decomposition; where the parallax is still far above the matching noise,
   e.g. distant features in a turn, the essential matrix is kept);
6. an accepted estimate whose translation direction turns by more than
   ``max_direction_change_deg`` from the previous one, itself measured (OK) and within
   ``max_direction_change_deg`` of the one before it (so a first or single wrong pair is
   no prior; MSAC on the wrong side of the
   rotation-translation ambiguity, when distant features dominate): refitted to all
   matches from the previous increment (:func:`~vodrnn.vo.motion.refine_from_prior`),
   FALLBACK if the refit turns as far; a turn of nearly 180 deg (a sign flip, which
   the epipolar residuals cannot tell) is left to the pair's own cheirality test;
   6a. before it, an estimate whose direction turns by more than ``three_view_gate_deg``
   from the previous one, when the previous pair is trusted structure (it was examined
   here, or it is OK and its direction was confirmed as for check 6): three-view check
   (:mod:`~vodrnn.vo.threeview`).  The previous pair's inliers, triangulated with its
   reported motion (its step the unit of length), are found again among this pair's
   matches (the same corner in frame k-1 within ``THREE_VIEW_RADIUS_PX``), frame k is
   posed against them (RANSAC PnP), and of the two-view and the three-view answer the
   one of lower cost on the pair's matches and the tracks together is kept (OK either
   way; check 6 then applies to it).  Known depths tell a turn from a sideways step,
   which two views of distant features at the end of a turn cannot: synthetic 00 frames
   1244-1246 drifted 6, 15 then 25 deg off in direction, each step under check 6's test,
   and 0.79 deg off in rotation;
7. an increment (from any check above but the first) that differs from the last
   measured one by more than ``max_rotation_change_deg`` for each frame since that one
   was measured: FALLBACK, the previous increment is repeated.  A car cannot change its
   turn rate that fast: the frame-to-frame change of the KITTI ground-truth increments
   (00-10, 10 Hz) is at most 2.5 deg, while gross essential-matrix failures jump by
   several degrees.  The bound grows over frames without a measured increment, so that a
   turn whose end the VO did not see (lost frames, or a wrong first pair) is not repeated
   for good.

Step lengths: with ``config.scale == "gt"`` the VO has none of its own
(:attr:`FrameResult.scale` is None) and :meth:`MonocularVO.run_stream` takes them
from the ground truth; with ``"camera-height"`` every step measures it from the
road (:class:`~vodrnn.vo.scale.CameraHeightScale`), no ground truth needed.

"Previous increment" is the last one reported (constant-velocity model); before
any, it is zero rotation and a zero (unknown) direction.  Moments are taken on
the inlier matches when the estimate is accepted (a three-view answer's: the matches
within ``ransac_threshold`` of it), else on all matches.
Memory stays flat: only the previous frame's features and the previous pair's inliers are kept.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vodrnn import __version__
from vodrnn.datasets.kitti import Calibration, Sequence, principal_point_inside
from vodrnn.geometry import matrix_to_rotvec, rotation_angle, rotvec_to_matrix
from vodrnn.threads import opencv_threads, thread_count
from vodrnn.vo.config import VOConfig
from vodrnn.vo.features import make_tracker
from vodrnn.vo.log import FrameStatus, VOLog
from vodrnn.vo.motion import (MotionEstimate, estimate_motion, motion_moments, msac_cost, refine_from_prior,
                              rotation_explains_better, rotation_only, usac_params)
from vodrnn.vo.scale import (CameraHeightScale, ConstantScale, GroundTruthScale, ScaleProvider, ScaleSource,
                             fill_start)
from vodrnn.vo.threeview import associate, pose_from_structure, three_view_cost, triangulate, with_pair_inliers

#: Pipeline stages timed per frame (columns of VOLog.time_ms); "read" is image decoding in run(),
#: "scale" the camera-height scale (0 with ground-truth scale).
STAGES = ("read", "detect", "match", "motion", "scale")

ProgressCallback = Callable[[int, int], None]

#: A structure point (tracked into frame k-1) and a corner detected in frame k-1 within this
#: distance are the same feature (three-view check) [px].
THREE_VIEW_RADIUS_PX = 1.0


def _angle_deg(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Angle between two unit vectors [deg]."""
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def _check_calibration(calibration: Any) -> None:
    """ValueError unless ``calibration`` has a ``K`` (a :class:`Calibration`, or any object with
    one: the VO reads only K) that is a finite 3x3 matrix with fx, fy > 0 [px]."""
    if not hasattr(calibration, "K"):
        raise ValueError(f"calibration must be a Calibration (with its K), got a {type(calibration).__name__}")
    K = np.asarray(calibration.K)
    if K.shape != (3, 3) or K.dtype.kind not in "iuf":
        raise ValueError(f"calibration.K must be a 3x3 matrix of numbers [px], got a {K.dtype} array of "
                         f"shape {K.shape}")
    if not np.all(np.isfinite(K)) or not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"calibration.K must be finite with focal lengths fx, fy > 0 px, got {K.tolist()}")


@dataclass(frozen=True)
class FrameResult:
    """What the VO measured on the pair (k-1, k).

    Attributes
    ----------
    rotvec : (3,) rotation increment [rad], rotation of camera k in camera k-1.
    direction : (3,) unit direction of the camera displacement in camera k (zero if unknown).
    moments : (8,) pixel-motion moments in MOMENT_NAMES order [px, px^2, 1, px].
    n_keypoints, n_matches, n_inliers : features in frame k, matches, inliers.
    status : FrameStatus.
    time_ms : stage name -> wall time [ms] (stages of STAGES except "read").
    scale : step length [m] measured by the VO, None when it has no scale of its own
        (``config.scale == "gt"``: the caller supplies it).
    scale_source : a ScaleSource code (meaningful when ``scale`` is not None).
    scale_confidence : in [0, 1] (see :class:`~vodrnn.vo.scale.ScaleStep`).
    """

    rotvec: NDArray[np.float64]
    direction: NDArray[np.float64]
    moments: NDArray[np.float64]
    n_keypoints: int
    n_matches: int
    n_inliers: int
    status: FrameStatus
    time_ms: dict[str, float] = field(default_factory=dict)
    scale: float | None = None
    scale_source: ScaleSource = ScaleSource.GROUND_TRUTH
    scale_confidence: float = 1.0


class MonocularVO:
    """Feature-based monocular VO (the paper's pipeline), one frame at a time.

    Parameters
    ----------
    calibration : camera calibration (``K`` is used, finite with fx, fy > 0 [px]; images are
        assumed rectified).
    config : VO parameters; None = ``VOConfig()``.
    threads : OpenCV threads while a frame is processed, an integer >= 0; None = the default of
        :mod:`vodrnn.threads` (one), 0 = leave OpenCV's setting.  The results do
        not depend on it.

    A wrong argument raises ValueError naming it.
    """

    def __init__(self, calibration: Calibration, config: VOConfig | None = None,
                 threads: int | None = None) -> None:
        _check_calibration(calibration)
        if config is not None and not isinstance(config, VOConfig):
            raise ValueError(f"config must be a VOConfig or None (the default), got a {type(config).__name__}")
        self.calibration = calibration
        self.config = VOConfig() if config is None else config
        self.threads = None if threads is None else thread_count(threads, "threads")
        self.params = usac_params(self.config)
        self.restart_params = [usac_params(dataclasses.replace(self.config, seed=self.config.seed + i))
                               for i in range(1, self.config.prior_free_restarts + 1)]
        self.reset()

    def reset(self) -> None:
        """Forget every frame seen: the next :meth:`step` is the first frame of a new sequence
        (features, motion priors, the three-view structure, the scale filter).  :meth:`run` and
        :meth:`run_stream` call it first."""
        self.tracker = make_tracker(self.config)
        self._shape: tuple[int, ...] | None = None
        self._last_rotvec = np.zeros(3)
        self._last_direction = np.zeros(3)
        # check 7's reference: the last measured increment (None before the first) and the
        # frames since it (each repeats the previous increment)
        self._last_measured: NDArray[np.float64] | None = None
        self._unmeasured = 0
        self._prior_confirmed = False
        # the last pair as structure for the three-view check: (inlier pixels in its frames k-2 and
        # k-1, R_rel, direction), None when it is no trusted structure
        self._last_pair: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64],
                               NDArray[np.float64]] | None = None
        self._three_view_ran = self._standstill = False
        self.n_frames = 0
        self.scale_filter = (CameraHeightScale(self.calibration.K, self.config.camera_height)
                             if self.config.scale == "camera-height" else None)

    def step(self, image: NDArray[np.uint8]) -> FrameResult | None:
        """Process the next frame of the sequence.

        Parameters
        ----------
        image : (H, W) uint8 grayscale, or (H, W, 3) uint8 BGR (converted here), not empty; every frame of
            a sequence has the first frame's size, which holds the calibration's principal point.  A wrong image raises ValueError before any
            state changes, so the VO goes on with the next right one.  The VO keeps its own copy
            of what it needs from the frame, so the caller may reuse its buffer for the next one.

        Returns
        -------
        None for the very first frame; then the motion from the previous frame to this one.
        """
        image = self._checked(image)
        with opencv_threads(self.threads):
            result = self._step(image)
        self._shape = image.shape  # a frame that raised does not fix the sequence's size
        return result

    def _checked(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The image as a new (H, W) uint8 array (the VO keeps it as the previous frame: the caller's
        buffer may be reused), or ValueError naming what is wrong with it."""
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or not (
                image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
            what = (f"{image.dtype} array of shape {image.shape}" if isinstance(image, np.ndarray)
                    else type(image).__name__)
            raise ValueError(f"the VO takes (H, W) uint8 grayscale or (H, W, 3) uint8 BGR images, got a {what}")
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image.copy()
        h, w = gray.shape
        if gray.size == 0:
            raise ValueError(f"the VO takes non-empty images, got one of {w}x{h} px")
        if self._shape is None and not principal_point_inside(self.calibration.K, w, h):
            cx, cy = self.calibration.K[:2, 2]
            raise ValueError(f"principal point ({cx:g}, {cy:g}) px of the calibration is outside the {w}x{h} px "
                             f"first frame (a calibration of another camera, or a cut or turned image)")
        if self._shape is not None and gray.shape != self._shape:
            raise ValueError(f"image of {w}x{h} px, but this sequence's frames are "
                             f"{self._shape[1]}x{self._shape[0]} px (reset() starts a new sequence)")
        return gray

    def _step(self, image: NDArray[np.uint8]) -> FrameResult | None:
        corr = self.tracker.process(image)
        self.n_frames += 1
        if self.n_frames == 1:
            if self.scale_filter is not None:
                self.scale_filter.start(image)
            return None
        t0 = time.perf_counter()
        status, rotvec, direction, inliers = self._motion(corr.prev, corr.cur)
        sel = slice(None) if inliers is None else inliers
        moments = motion_moments(corr.prev[sel], corr.cur[sel])
        # A direction is a prior for check 6 only when it was measured (a fallback's is not) and
        # agrees with the one before it: a single wrong pair (the very first one included) is
        # never the prior that the following right ones are refitted to (no lock-in).
        self._prior_confirmed = status == FrameStatus.OK and _angle_deg(
            direction, self._last_direction) <= self.config.max_direction_change_deg
        # structure for the next pair's three-view check: a pair that the check examined, or a
        # confirmed one (a pair that turned more than the gate and was not examined had no
        # structure to be checked against, e.g. after a fallback: as for check 6, its confirmation)
        trusted = status == FrameStatus.OK and (self._prior_confirmed or self._three_view_ran)
        self._last_pair = (corr.prev[inliers], corr.cur[inliers], rotvec_to_matrix(rotvec),
                           direction) if trusted else None
        self._last_rotvec, self._last_direction = rotvec, direction
        t1 = time.perf_counter()
        scale = {}
        if self.scale_filter is not None:
            sc = self.scale_filter.update(image, corr.prev, corr.cur, rotvec, direction, status == FrameStatus.OK,
                                          standstill=self._standstill)
            scale = {"scale": sc.scale, "scale_source": sc.source, "scale_confidence": sc.confidence}
        t2 = time.perf_counter()
        return FrameResult(
            rotvec=np.array(rotvec, dtype=np.float64), direction=np.array(direction, dtype=np.float64),
            moments=moments, n_keypoints=corr.n_keypoints, n_matches=len(corr),
            n_inliers=0 if inliers is None else int(inliers.sum()), status=status,
            time_ms={"detect": corr.detect_ms, "match": corr.match_ms, "motion": 1e3 * (t1 - t0),
                     "scale": 1e3 * (t2 - t1)}, **scale)

    def _motion(self, prev: NDArray[np.float32], cur: NDArray[np.float32]
                ) -> tuple[FrameStatus, NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_] | None]:
        """Status, rotation increment, direction and inlier mask (None unless OK) of one pair."""
        status, rotvec, direction, inliers = self._estimate(prev, cur)
        if rotvec is not None and self._last_measured is not None:
            # |xi_k - xi_j| approximates the angle between the two increments (both are small)
            change = np.degrees(np.linalg.norm(rotvec - self._last_measured))
            if change > self.config.max_rotation_change_deg * (self._unmeasured + 1):
                status, rotvec, direction, inliers = FrameStatus.FALLBACK, None, self._last_direction, None
        if rotvec is None:  # nothing measured: the previous increment is repeated
            self._unmeasured += 1
            return status, self._last_rotvec, direction, inliers
        self._last_measured, self._unmeasured = rotvec, 0
        return status, rotvec, direction, inliers

    def _estimate(self, prev: NDArray[np.float32], cur: NDArray[np.float32]
                  ) -> tuple[FrameStatus, NDArray[np.float64] | None, NDArray[np.float64], NDArray[np.bool_] | None]:
        """Checks 1-6 of the module docstring; the increment is None where none was measured."""
        c = self.config
        self._three_view_ran = self._standstill = False
        fallback = (None, self._last_direction, None)
        if len(prev) < c.min_matches:
            return FrameStatus.TOO_FEW_MATCHES, *fallback
        est = estimate_motion(prev, cur, self.calibration.K, self.params)
        if est is not None and not self._prior_confirmed and self.restart_params:
            runs = [est, *(estimate_motion(prev, cur, self.calibration.K, p) for p in self.restart_params)]
            est = min((e for e in runs if e is not None),
                      key=lambda e: msac_cost(prev, cur, self.calibration.K, e, c.ransac_threshold))
        sel = slice(None) if est is None else est.inliers
        R_rot, parallax = rotation_only(prev[sel], cur[sel], self.calibration.K)
        if parallax < c.min_parallax:  # no translation seen: standing still (or turning on the spot)
            self._standstill = True
            return FrameStatus.DEGENERATE, matrix_to_rotvec(R_rot), self._last_direction, None
        if est is None or est.n_inliers < c.min_inliers:
            if parallax < c.low_parallax:  # a near pure rotation, which no essential matrix fits
                return FrameStatus.DEGENERATE, matrix_to_rotvec(R_rot), self._last_direction, None
            return FrameStatus.DEGENERATE, *fallback
        if np.degrees(rotation_angle(est.R_rel)) > c.max_rotation_deg:
            return FrameStatus.FALLBACK, *fallback
        if parallax < c.low_parallax:
            disagreement = np.degrees(rotation_angle(R_rot.T @ est.R_rel))
            if disagreement > c.max_rotation_disagreement_deg and rotation_explains_better(
                    prev, cur, self.calibration.K, est, R_rot):
                return FrameStatus.DEGENERATE, matrix_to_rotvec(R_rot), self._last_direction, None
        if self._last_pair is not None and _angle_deg(est.direction, self._last_direction) > c.three_view_gate_deg:
            est = self._three_view(prev, cur, est)
        turn = _angle_deg(est.direction, self._last_direction)
        # A turn of nearly 180 deg is a sign flip, which the epipolar residuals cannot see and the
        # cheirality test of the new pair decides: refitting it to the prior would lock a wrong
        # first sign (a slow start) in for good.
        if self._prior_confirmed and c.max_direction_change_deg < turn < 180.0 - c.max_direction_change_deg:
            est = refine_from_prior(prev, cur, self.calibration.K, rotvec_to_matrix(self._last_rotvec),
                                    self._last_direction, c.ransac_threshold)
            if _angle_deg(est.direction, self._last_direction) > c.max_direction_change_deg:
                return FrameStatus.FALLBACK, *fallback
        return FrameStatus.OK, matrix_to_rotvec(est.R_rel), est.direction, est.inliers

    def _three_view(self, prev: NDArray[np.float32], cur: NDArray[np.float32], est: MotionEstimate
                    ) -> MotionEstimate:
        """Check 6a: the two-view estimate against frame k posed on the last pair's structure.

        The last pair's inliers, triangulated with its reported motion, are found among the
        new pair's matches (:func:`~vodrnn.vo.threeview.associate`), frame k is posed against
        them (PnP); of that answer and ``est``, the one of lower :func:`~vodrnn.vo.threeview.three_view_cost`
        is returned.  ``est`` is returned unchanged when fewer than ``min_inliers`` points are
        found again or PnP fails (and the check counts as not run).
        """
        c, K = self.config, self.calibration.K
        pair_prev, pair_cur, R_rel, direction = self._last_pair
        structure = triangulate(pair_prev, pair_cur, K, R_rel, direction)
        keep, pixels = associate(structure, prev, cur, THREE_VIEW_RADIUS_PX)
        if len(keep) < c.min_inliers:
            return est
        points = structure.points[keep]
        posed = pose_from_structure(points, pixels, K, 2.0 * c.ransac_threshold)
        if posed is None:
            return est
        self._three_view_ran = True
        posed = with_pair_inliers(posed[0], prev, cur, K, c.ransac_threshold)
        costs = [three_view_cost(e, prev, cur, points, pixels, K, c.ransac_threshold) for e in (est, posed)]
        return posed if costs[1] < costs[0] else est

    def run(self, sequence: Sequence, progress: ProgressCallback | None = None,
            frames: range | None = None, scale: ScaleProvider | None = None) -> VOLog:
        """Run over frames of a sequence and return the VO log.

        Parameters
        ----------
        sequence : the KITTI-layout sequence (images decoded one at a time).
        progress : called as ``progress(done, total)`` after each frame.
        frames : dataset frame indices (consecutive, step 1); default all.
        scale : step lengths with ``config.scale == "gt"``; default ground truth
            when the sequence has poses, else 1 m a step.  Not allowed with
            ``"camera-height"``, where the VO measures them.

        Returns
        -------
        VOLog whose header holds the configuration, versions, calibration and
        ``start_pose`` (the ground-truth pose of the first frame, identity without GT).
        """
        frames = range(len(sequence)) if frames is None else frames
        if len(frames) < 2 or frames.step != 1 or frames.start < 0 or frames.stop > len(sequence):
            raise ValueError(f"frames {frames} must be >= 2 consecutive frames of the {len(sequence)} available")
        source = {"root": str(sequence.root.resolve()), "frames": [frames.start, frames.stop]}
        return self.run_stream(_read_ahead(sequence.image, frames), frames, sequence.name, source,
                               sequence.poses, progress, scale)

    def run_stream(self, images: Iterable[NDArray[np.uint8]], frames: range, name: str,
                   source: dict[str, Any], poses: NDArray[np.float64] | None = None,
                   progress: ProgressCallback | None = None,
                   scale: ScaleProvider | None = None) -> VOLog:
        """Run over a stream of images (e.g. rendered on the fly) and return the VO log.

        Parameters
        ----------
        images : grayscale images of ``frames``, in order; the time spent producing
            each one (decoding, rendering) is logged as the "read" stage.
        frames : their dataset frame indices (consecutive).
        name : sequence name for the log header.
        source : where the images come from, recorded in the header (the cache key).
        poses : ground-truth T_wc indexed by dataset frame, or None.
        progress, scale : as in :meth:`run`.
        """
        if self.config.scale == "camera-height" and scale is not None:
            raise ValueError("a scale provider cannot be given when the VO measures the scale (camera-height)")
        self.reset()
        if scale is None and self.scale_filter is None:
            scale = GroundTruthScale(poses) if poses is not None else ConstantScale()
        m = len(frames) - 1
        rotvec, direction, moments = np.zeros((m, 3)), np.zeros((m, 3)), np.zeros((m, 8))
        steps, step_confidence = np.zeros(m), np.zeros(m)
        step_source = np.zeros(m, dtype=np.int64)
        counts = np.zeros((m, 4), dtype=np.int64)
        time_ms = np.zeros((m, len(STAGES)))
        stream = iter(images)
        image_size: list[int] = []
        for i in range(len(frames)):
            t0 = time.perf_counter()
            image = next(stream)
            read_ms = 1e3 * (time.perf_counter() - t0)
            image_size = [image.shape[1], image.shape[0]]
            result = self.step(image)
            if result is not None:
                row = i - 1
                rotvec[row], direction[row], moments[row] = result.rotvec, result.direction, result.moments
                counts[row] = (result.n_keypoints, result.n_matches, result.n_inliers, result.status)
                time_ms[row] = [read_ms] + [result.time_ms[s] for s in STAGES[1:]]
                if result.scale is not None:
                    steps[row], step_source[row] = result.scale, result.scale_source
                    step_confidence[row] = result.scale_confidence
            if progress is not None:
                progress(i + 1, len(frames))
        frame_idx = np.asarray(frames, dtype=np.int64)
        if self.scale_filter is not None and not self.scale_filter.road_still_at_start:
            fill_start(steps, step_source, np.any(direction != 0, axis=1))
        if scale is not None:
            steps = scale.scales(frame_idx)
            known = isinstance(scale, GroundTruthScale)
            step_source[:] = ScaleSource.GROUND_TRUTH if known else ScaleSource.CONSTANT
            step_confidence[:] = 1.0 if known else 0.0
        provider = self.scale_filter if scale is None else scale
        start = poses[frames.start] if poses is not None else np.eye(4)
        header = {
            "sequence": name,
            "source": source,
            "config": self.config.to_dict(),
            "versions": {"vodrnn": __version__, "numpy": np.__version__, "opencv": cv2.__version__},
            "K": self.calibration.K.tolist(),
            "image_size": image_size,
            "start_pose": np.asarray(start).tolist(),
            "scale": getattr(provider, "name", type(provider).__name__),
            "stages": list(STAGES),
        }
        if self.scale_filter is not None:
            header["camera_height_m"] = self.scale_filter.height
        return VOLog(header=header, frames=frame_idx, rotvec=rotvec, direction=direction,
                     scale=steps, moments=moments, n_keypoints=counts[:, 0],
                     n_matches=counts[:, 1], n_inliers=counts[:, 2], status=counts[:, 3], time_ms=time_ms,
                     scale_source=step_source, scale_confidence=step_confidence)


def _read_ahead(read: Callable[[int], NDArray[np.uint8]], indices: range) -> Iterator[NDArray[np.uint8]]:
    """``read(i)`` for each index in order, the next image decoded in a background thread meanwhile.

    OpenCV releases the GIL while it decodes, so decoding overlaps with the VO work
    on the previous frame; a read error is raised when its image is reached.
    """
    with ThreadPoolExecutor(max_workers=1) as pool:
        ahead = None
        for i in indices:
            current, ahead = ahead, pool.submit(read, i)
            if current is not None:
                yield current.result()
        if ahead is not None:
            yield ahead.result()
