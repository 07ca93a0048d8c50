"""The VO log: everything the VO measured on one sequence, saved once and reused.

A :class:`VOLog` holds one row per frame pair (k-1, k), k = 1 .. N-1 of the N
frames the VO ran on, plus a JSON header.  On disk it is one file of the
npz+JSON store (:mod:`vodrnn.store`, format ``LOG_FORMAT``): safe to load from strangers.

Per-pair arrays (M = N - 1 rows):

``rotvec`` (M, 3)
    VO rotation increment xi_vo [rad], rotation of camera k in camera k-1 (DESIGN.md).
``direction`` (M, 3)
    Unit translation direction of the camera displacement, in camera k (``-t/|t|``
    of ``cv2.recoverPose``); zero where unknown.
``scale`` (M,)
    Step length [m] given by the scale provider (ground truth in the paper protocol).
``moments`` (M, 8)
    Pixel motion (du, dv) = f_k - f_{k-1} of the inlier matches [px]:
    mean_u, mean_v, var_u, var_v, skew_u, skew_v, rms_u, rms_v (see MOMENT_NAMES).
``n_keypoints``, ``n_matches``, ``n_inliers`` (M,) int
    Keypoints in frame k, matches k-1 <-> k, essential-matrix inliers.
``status`` (M,) int
    A :class:`FrameStatus` code.
``time_ms`` (M, len(header["stages"]))
    Wall time per pipeline stage [ms]: the one array that differs between two runs on the same
    frames (every other array and the header are identical), so compare logs without it.
``scale_source`` (M,) int
    Where ``scale`` came from: a :class:`vodrnn.vo.scale.ScaleSource` code (0 ground
    truth, 1 constant, 2 the road and the camera height, 3 the camera-height
    filter's prediction: no usable road, the last speed kept; 4 a standstill: no
    parallax, a step of 0).
``scale_confidence`` (M,)
    Confidence in [0, 1] of ``scale`` (1 for ground truth; see
    :class:`vodrnn.vo.scale.ScaleStep`).  Both are absent from logs written before
    they existed: they are then filled in from the header's ``scale``.

Per-frame array: ``frames`` (N,) int, the dataset frame indices.
Header keys: ``format`` (= LOG_FORMAT), ``sequence``, ``source`` (where the images
came from: the source's identity, see :mod:`vodrnn.run.sources`), ``config``,
``versions``, ``K`` (3x3 nominal intrinsics), ``image_size``, ``start_pose``
(4x4 T_wc of the first frame used when integrating), ``stages``, ``scale`` (the
scale provider: ``ground_truth``, ``constant`` or ``camera_height``) and, with
``camera_height``, ``camera_height_m``; and
``fingerprint`` when the run layer wrote it (its cache key, :mod:`vodrnn.run.cache`).
"""

from __future__ import annotations

import enum
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vodrnn.errors import InputError
from vodrnn.geometry import integrate
from vodrnn.store import load_npz, save_npz

LOG_FORMAT = "vodrnn.volog/1"
MOMENT_NAMES = ("mean_u", "mean_v", "var_u", "var_v", "skew_u", "skew_v", "rms_u", "rms_v")
PAIR_ARRAYS = {
    "rotvec": (3,), "direction": (3,), "scale": (), "moments": (8,),
    "n_keypoints": (), "n_matches": (), "n_inliers": (), "status": (),
    "scale_source": (), "scale_confidence": (),
}
#: Per-pair arrays that logs written before them lack (filled in from the header on loading).
ADDED_ARRAYS = ("scale_source", "scale_confidence")


class FrameStatus(enum.IntEnum):
    """Outcome of the VO on one frame pair.

    The checks that give each status are those of :mod:`vodrnn.vo.pipeline` (its module
    docstring numbers them; thresholds are :class:`~vodrnn.vo.config.VOConfig` fields, defaults
    in brackets).  "Previous increment repeated" is the constant-velocity fallback: the last
    reported increment with the previous direction.

    OK: motion estimated from the essential matrix (or the three-view check, 6a) and accepted.
    TOO_FEW_MATCHES: fewer than ``min_matches`` [20] matches (check 1): the previous
        increment is repeated.
    DEGENERATE: the translation is unobservable or no essential matrix fits:

        * the parallax left after removing the best pure rotation is below ``min_parallax``
          [0.5 px] (duplicate frame, standstill, turning on the spot; check 2): the rotation
          of the pure-rotation fit (zero for a still camera) with the previous direction;
        * no essential matrix, or fewer than ``min_inliers`` [12] inliers (check 3): the
          pure-rotation fit where the parallax is below ``low_parallax`` [3 px], else the
          previous increment repeated;
        * a parallax below ``low_parallax`` and a rotation more than
          ``max_rotation_disagreement_deg`` [0.5 deg] from the pure-rotation fit, when GRIC
          prefers the pure rotation (check 5): the pure-rotation fit, the previous direction;
        * in the logs of another VO's trajectories (:mod:`vodrnn.run.trajectory_source`): the
          VO did not update (identity relative pose); the frame keeps its own increment.
    FALLBACK: the estimate was rejected by a sanity check; the previous increment is repeated:

        * a rotation above ``max_rotation_deg`` [10 deg] (check 4);
        * a translation direction that still turns by more than ``max_direction_change_deg``
          [15 deg] from a confirmed previous one after the refit to it (check 6);
        * an increment (of any check but the first, a DEGENERATE pure-rotation fit included)
          that differs from the last measured one by more than ``max_rotation_change_deg``
          [3 deg] per frame since that one was measured (check 7).
    """

    OK = 0
    TOO_FEW_MATCHES = 1
    DEGENERATE = 2
    FALLBACK = 3


@dataclass
class VOLog:
    """VO measurements of one sequence (see the module docstring for every field)."""

    header: dict[str, Any]
    frames: NDArray[np.int64]
    rotvec: NDArray[np.float64]
    direction: NDArray[np.float64]
    scale: NDArray[np.float64]
    moments: NDArray[np.float64]
    n_keypoints: NDArray[np.int64]
    n_matches: NDArray[np.int64]
    n_inliers: NDArray[np.int64]
    status: NDArray[np.int64]
    time_ms: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    scale_source: NDArray[np.int64] | None = None
    scale_confidence: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        m = len(self.frames) - 1
        ground_truth = self.header.get("scale", "ground_truth") == "ground_truth"
        if self.scale_source is None:  # source codes of vodrnn.vo.scale.ScaleSource
            self.scale_source = np.full(m, 0 if ground_truth else 1, dtype=np.int64)
        if self.scale_confidence is None:
            self.scale_confidence = np.full(m, 1.0 if ground_truth else 0.0)
        for name, tail in PAIR_ARRAYS.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape != (m, *tail):
                raise ValueError(f"VOLog.{name} has shape {arr.shape}, expected {(m, *tail)}")
        if self.time_ms.size == 0:
            self.time_ms = np.zeros((m, len(self.header.get("stages", []))))

    def __len__(self) -> int:
        """Number of frame pairs."""
        return len(self.frames) - 1

    @property
    def ok(self) -> NDArray[np.bool_]:
        """(M,) True where the VO estimate is its own (status OK)."""
        return self.status == FrameStatus.OK

    def trajectory(self, rotvec: NDArray[np.float64] | None = None,
                   start_pose: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Integrate the log into poses (N, 4, 4) T_wc.

        Parameters
        ----------
        rotvec : (M, 3), optional
            Rotation increments to use instead of the VO's (e.g. corrected ones) [rad].
        start_pose : (4, 4), optional
            First pose; defaults to ``header["start_pose"]`` (identity if absent).
        """
        xi = self.rotvec if rotvec is None else np.asarray(rotvec, dtype=np.float64)
        start = start_pose if start_pose is not None else self.header.get("start_pose")
        return integrate(xi, self.direction, self.scale,
                         None if start is None else np.asarray(start, dtype=np.float64))

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the log to ``path`` (``.npz``) atomically."""
        arrays = {name: np.asarray(getattr(self, name)) for name in (*PAIR_ARRAYS, "frames", "time_ms")}
        save_npz(path, LOG_FORMAT, self.header, arrays, compress=True)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "VOLog":
        """Read a log written by :meth:`save`; anything else is an :class:`InputError`."""
        header, arrays = load_npz(path, LOG_FORMAT, "VO log")
        missing = [name for name in (*PAIR_ARRAYS, "frames", "time_ms") if name not in arrays
                   and name not in ADDED_ARRAYS]
        if missing:
            raise InputError(f"{path}: not a complete VO log (no {', '.join(missing)})")
        try:
            return cls(header=header, **{name: arrays[name] for name in (*PAIR_ARRAYS, "frames", "time_ms")
                                         if name in arrays})
        except ValueError as exc:
            raise InputError(f"{path}: inconsistent VO log ({exc})") from None
