"""The monocular VO pipeline: online (:meth:`MonocularVO.step`) and over a sequence (:meth:`MonocularVO.run`).

For each new frame k: features and correspondences with frame k-1
(:mod:`~vodrnn.vo.features`), essential matrix and pose (:mod:`~vodrnn.vo.motion`),
the moments of the inlier pixel motion, and a :class:`~vodrnn.vo.log.FrameStatus`.

Hard frames never stop the pipeline.  Checks, in order:

1. fewer than ``min_matches`` matches (black or textureless image, lost track):
   TOO_FEW_MATCHES, the previous increment is repeated;
2. median match displacement below ``min_parallax`` px (duplicate frame,
   standstill): DEGENERATE with zero rotation and the previous direction, since
   the camera has not moved (repeating a turn here would accumulate it);
3. no essential matrix or fewer than ``min_inliers`` inliers: DEGENERATE, the
   previous increment is repeated;
4. a rotation above ``max_rotation_deg``: FALLBACK, the previous increment is repeated.

"Previous increment" is the last one reported (constant-velocity model); before
any, it is zero rotation and a zero (unknown) direction.  Moments are taken on
the inlier matches when the estimate is accepted, else on all matches.
Memory stays flat: only the previous frame's features are kept.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from vodrnn import __version__
from vodrnn.datasets.kitti import Calibration, Sequence
from vodrnn.geometry import matrix_to_rotvec, rotation_angle
from vodrnn.vo.config import VOConfig
from vodrnn.vo.features import make_tracker
from vodrnn.vo.log import FrameStatus, VOLog
from vodrnn.vo.motion import estimate_motion, motion_moments, usac_params
from vodrnn.vo.scale import ConstantScale, GroundTruthScale, ScaleProvider

#: Pipeline stages timed per frame (columns of VOLog.time_ms); "read" is image decoding in run().
STAGES = ("read", "detect", "match", "motion")

ProgressCallback = Callable[[int, int], None]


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
    """

    rotvec: NDArray[np.float64]
    direction: NDArray[np.float64]
    moments: NDArray[np.float64]
    n_keypoints: int
    n_matches: int
    n_inliers: int
    status: FrameStatus
    time_ms: dict[str, float] = field(default_factory=dict)


class MonocularVO:
    """Feature-based monocular VO (the paper's pipeline), one frame at a time.

    Parameters
    ----------
    calibration : camera calibration (``K`` is used; images are assumed rectified).
    config : VO parameters; defaults to ``VOConfig()``.
    """

    def __init__(self, calibration: Calibration, config: VOConfig | None = None) -> None:
        self.calibration = calibration
        self.config = config or VOConfig()
        self.tracker = make_tracker(self.config)
        self.params = usac_params(self.config)
        self._last_rotvec = np.zeros(3)
        self._last_direction = np.zeros(3)
        self.n_frames = 0

    def step(self, image: NDArray[np.uint8]) -> FrameResult | None:
        """Process the next frame (8-bit grayscale, or BGR converted here); None for the very first frame."""
        c = self.config
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corr = self.tracker.process(image)
        self.n_frames += 1
        if self.n_frames == 1:
            return None
        t0 = time.perf_counter()
        n = len(corr)
        rotvec, direction = self._last_rotvec, self._last_direction
        inliers = None
        if n < c.min_matches:
            status = FrameStatus.TOO_FEW_MATCHES
        elif np.median(np.linalg.norm(corr.cur - corr.prev, axis=1)) < c.min_parallax:
            status = FrameStatus.DEGENERATE
            rotvec = np.zeros(3)
        else:
            est = estimate_motion(corr.prev, corr.cur, self.calibration.K, self.params)
            if est is None or est.n_inliers < c.min_inliers:
                status = FrameStatus.DEGENERATE
            elif np.degrees(rotation_angle(est.R_rel)) > c.max_rotation_deg:
                status = FrameStatus.FALLBACK
            else:
                status = FrameStatus.OK
                rotvec, direction, inliers = matrix_to_rotvec(est.R_rel), est.direction, est.inliers
        sel = slice(None) if inliers is None else inliers
        moments = motion_moments(corr.prev[sel], corr.cur[sel])
        self._last_rotvec, self._last_direction = rotvec, direction
        motion_ms = 1e3 * (time.perf_counter() - t0)
        return FrameResult(
            rotvec=np.array(rotvec, dtype=np.float64), direction=np.array(direction, dtype=np.float64),
            moments=moments, n_keypoints=corr.n_keypoints, n_matches=n,
            n_inliers=0 if inliers is None else int(inliers.sum()), status=status,
            time_ms={"detect": corr.detect_ms, "match": corr.match_ms, "motion": motion_ms})

    def run(self, sequence: Sequence, progress: ProgressCallback | None = None,
            frames: range | None = None, scale: ScaleProvider | None = None) -> VOLog:
        """Run over frames of a sequence and return the VO log.

        Parameters
        ----------
        sequence : the KITTI-layout sequence (images decoded one at a time).
        progress : called as ``progress(done, total)`` after each frame.
        frames : dataset frame indices (consecutive, step 1); default all.
        scale : step lengths; default ground truth when the sequence has poses,
            else 1 m a step.

        Returns
        -------
        VOLog whose header holds the configuration, versions, calibration and
        ``start_pose`` (the ground-truth pose of the first frame, identity without GT).
        """
        frames = range(len(sequence)) if frames is None else frames
        if len(frames) < 2 or frames.step != 1 or frames.start < 0 or frames.stop > len(sequence):
            raise ValueError(f"frames {frames} must be >= 2 consecutive frames of the {len(sequence)} available")
        if scale is None:
            scale = GroundTruthScale(sequence.poses) if sequence.poses is not None else ConstantScale()
        m = len(frames) - 1
        rotvec, direction, moments = np.zeros((m, 3)), np.zeros((m, 3)), np.zeros((m, 8))
        counts = np.zeros((m, 4), dtype=np.int64)
        time_ms = np.zeros((m, len(STAGES)))
        for i, index in enumerate(frames):
            t0 = time.perf_counter()
            image = sequence.image(index)
            read_ms = 1e3 * (time.perf_counter() - t0)
            result = self.step(image)
            if result is not None:
                row = i - 1
                rotvec[row], direction[row], moments[row] = result.rotvec, result.direction, result.moments
                counts[row] = (result.n_keypoints, result.n_matches, result.n_inliers, result.status)
                time_ms[row] = [read_ms] + [result.time_ms[s] for s in STAGES[1:]]
            if progress is not None:
                progress(i + 1, len(frames))
        frame_idx = np.asarray(frames, dtype=np.int64)
        start = sequence.poses[frames.start] if sequence.poses is not None else np.eye(4)
        header = {
            "sequence": sequence.name,
            "source": {"root": str(sequence.root.resolve()), "frames": [frames.start, frames.stop]},
            "config": self.config.to_dict(),
            "versions": {"vodrnn": __version__, "numpy": np.__version__, "opencv": cv2.__version__},
            "K": self.calibration.K.tolist(),
            "image_size": list(sequence.image_size),
            "start_pose": np.asarray(start).tolist(),
            "scale": getattr(scale, "name", type(scale).__name__),
            "stages": list(STAGES),
        }
        return VOLog(header=header, frames=frame_idx, rotvec=rotvec, direction=direction,
                     scale=scale.scales(frame_idx), moments=moments, n_keypoints=counts[:, 0],
                     n_matches=counts[:, 1], n_inliers=counts[:, 2], status=counts[:, 3], time_ms=time_ms)
