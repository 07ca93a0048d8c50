"""Corrected trajectories: the corrector's rotation increments, the VO's translation.

As in the paper and DESIGN.md, ``R_k = R_{k-1} exp(xi_corr,k)`` and
``p_k = p_{k-1} + R_k (s_k d_k)`` with the VO's unit direction d_k and the log's
scale s_k, so a corrected trajectory differs from the VO one only through the
rotations.  Frames the corrector may not change (failed VO, non-finite inputs,
see :mod:`vodrnn.drnn.inputs`) keep the VO increment.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vodrnn.drnn.correctors import Corrector
from vodrnn.drnn.inputs import correctable, features, segment_labels
from vodrnn.geometry import integrate
from vodrnn.splits import Part
from vodrnn.vo.log import VOLog

FloatArray = NDArray[np.float64]


def predict_runs(corrector: Corrector, X: FloatArray, xi: FloatArray, ok: NDArray[np.bool_]) -> FloatArray:
    """Increments (M, 3) [rad]: ``xi`` with the rows ``ok`` replaced by the corrector's prediction.

    The prediction is made once per gap-free run of ``ok`` rows, in time order, so that a
    corrector with a causal context sees each run as one stream, as in training (where
    the context restarts at every gap).
    """
    out = np.array(xi, dtype=np.float64)
    labels = segment_labels(ok)
    for label in np.unique(labels[ok]):
        rows = ok & (labels == label)
        out[rows] = corrector.predict(X[rows])
    return out


def corrected_increments(log: VOLog, corrector: Corrector) -> FloatArray:
    """Rotation increments (M, 3) [rad]: the corrector's where allowed, the VO's elsewhere."""
    return predict_runs(corrector, features(log), log.rotvec, correctable(log))


def part_pairs(log: VOLog, part: Part, n_frames: int) -> slice:
    """The frame pairs of ``log`` inside ``part`` of a sequence of ``n_frames``, as a slice.

    Raises ValueError when the log covers none of the part or the pairs are not contiguous.
    """
    idx = np.flatnonzero(part.pair_mask(log.frames, n_frames))
    if idx.size == 0 or idx[-1] - idx[0] + 1 != idx.size:
        raise ValueError(f"log of {log.header.get('sequence')} has no contiguous frames in {part}")
    return slice(int(idx[0]), int(idx[-1]) + 1)


def part_trajectory(log: VOLog, pairs: slice, start_pose: FloatArray,
                    rotvec: FloatArray | None = None) -> FloatArray:
    """Poses (n+1, 4, 4) T_wc of the frames ``log.frames[pairs.start : pairs.stop + 1]``.

    Integrates the pairs ``pairs`` from ``start_pose`` (e.g. the ground-truth pose of the
    part's first frame) with ``rotvec`` (M, 3) increments of the whole log (default: the VO's).
    """
    xi = log.rotvec if rotvec is None else rotvec
    return integrate(np.asarray(xi, dtype=np.float64)[pairs], log.direction[pairs],
                     log.scale[pairs], start_pose)
