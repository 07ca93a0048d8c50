"""DRNN inputs and targets from a VO log and ground truth.

Per frame pair k (rows of a :class:`~vodrnn.vo.log.VOLog`):

* input X_k (11) = [xi_vo,k (3) [rad], moments_k (8) [px, px^2, 1, px]] in the
  order of :data:`~vodrnn.vo.log.MOMENT_NAMES` (mean, variance, skewness, RMS of
  du and dv of the inlier matches);
* target Y_k (3) = xi_gt,k = log(R_gt,k-1^T R_gt,k) [rad], the same convention as
  xi_vo (rotation of camera k in camera k-1, DESIGN.md).

A frame is usable for training when the VO status is OK and its inputs and target
are finite.  Frames whose VO failed are left out of training and are not
corrected either: they keep the VO's own fallback increment (the repeated previous
increment, or the pure-rotation fit of a DEGENERATE frame, see :class:`~vodrnn.vo.log.FrameStatus`),
since their moments describe a failed match that the network never saw.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vodrnn.geometry import matrix_to_rotvec, relative_poses
from vodrnn.vo.log import VOLog

FloatArray = NDArray[np.float64]
N_INPUTS = 11


def features(log: VOLog) -> FloatArray:
    """DRNN inputs (M, 11) of every frame pair of ``log``: [xi_vo (3) [rad], moments (8)].

    xi_vo is ``log.rotvec``, the rotation of camera k in camera k-1; the moments are
    ``log.moments`` in :data:`~vodrnn.vo.log.MOMENT_NAMES` order: mean_u, mean_v [px],
    var_u, var_v [px^2], skew_u, skew_v [1], rms_u, rms_v [px] of the inlier pixel motion.
    """
    return np.hstack([np.asarray(log.rotvec, dtype=np.float64),
                      np.asarray(log.moments, dtype=np.float64)])


def gt_increments(gt_poses: FloatArray) -> FloatArray:
    """Ground-truth rotation increments (N-1, 3) [rad] of poses (N, 4, 4) T_wc."""
    return matrix_to_rotvec(relative_poses(gt_poses)[:, :3, :3])


def correctable(log: VOLog) -> NDArray[np.bool_]:
    """(M,) frames whose increment a corrector may change: VO status OK and finite inputs."""
    return log.ok & np.all(np.isfinite(features(log)), axis=1)


def segment_labels(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """(M,) labels that change at every gap (False) in ``mask``: rows of one label are gap-free."""
    return np.cumsum(~np.asarray(mask, dtype=bool))


@dataclass
class TrainingSet:
    """Stacked training rows: X (M, D), Y (M, 3), groups (M,) gap-free segment ids.

    D is 11 for VO logs and 3 (the rotation increment alone) for trajectories
    (:mod:`vodrnn.trajectories`).  ``folds`` (M,) numbers the training part each row
    comes from (set by :func:`stack`): the folds of leave-one-sequence-out validation.
    """

    X: FloatArray
    Y: FloatArray
    groups: NDArray[np.int64]
    folds: NDArray[np.int64] | None = None

    def __len__(self) -> int:
        return len(self.X)


def training_rows(log: VOLog, gt_poses: FloatArray,
                  select: NDArray[np.bool_] | None = None) -> TrainingSet:
    """Usable training rows of one log.

    Parameters
    ----------
    log : the VO log (M frame pairs).
    gt_poses : (M+1, 4, 4) ground-truth poses T_wc [m] of the log's frames ``log.frames``
        (only their rotations are used).
    select : (M,) optional, the frame pairs to consider (e.g. a split part).

    Returns
    -------
    TrainingSet
        The K <= M usable rows (status OK, inputs and target finite, in ``select``), in frame
        order: X (K, 11) as :func:`features` [rad; moments px, px^2, 1, px], Y (K, 3) the
        ground-truth increments xi_gt [rad] (rotation of camera k in camera k-1), groups (K,)
        labels that change at every left-out row; ``folds`` None (set by :func:`stack`).
    """
    gt_poses = np.asarray(gt_poses, dtype=np.float64)
    if gt_poses.shape != (len(log) + 1, 4, 4):
        raise ValueError(f"{len(log) + 1} log frames but ground truth of shape {gt_poses.shape}")
    X, Y = features(log), gt_increments(gt_poses)
    mask = correctable(log) & np.all(np.isfinite(Y), axis=1)
    if select is not None:
        mask &= select
    return TrainingSet(X[mask], Y[mask], segment_labels(mask)[mask])


def stack(sets: Sequence[TrainingSet]) -> TrainingSet:
    """Concatenate training sets, keeping segments of different sets apart; set i is fold i."""
    groups, offset = [], 0
    for s in sets:
        groups.append(s.groups + offset)
        offset += int(s.groups.max()) + 1 if len(s) else 0
    if not sets:
        return TrainingSet(np.zeros((0, N_INPUTS)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64))
    return TrainingSet(np.vstack([s.X for s in sets]), np.vstack([s.Y for s in sets]),
                       np.concatenate(groups),
                       np.concatenate([np.full(len(s), i, dtype=np.int64) for i, s in enumerate(sets)]))
