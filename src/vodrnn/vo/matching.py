"""Descriptor matching: mutual nearest neighbours (the paper's forward-backward matching).

A pair (i, j) is kept when descriptor j of frame k is the nearest neighbour of
descriptor i of frame k-1 *and* i is the nearest neighbour of j.  The distance
matrix is one matrix product (``|a|^2 + |b|^2 - 2 a.b``) and both nearest-neighbour
searches are vectorised reductions over it; on 2000 SIFT descriptors this is
several times faster than OpenCV's brute-force cross-check (benchmarks/vo_speed.py).
Binary descriptors (ORB, AKAZE) are unpacked to 0/1 vectors, for which the
same formula gives the Hamming distance exactly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def descriptor_matrix(descriptors: NDArray, binary: bool) -> NDArray[np.float32]:
    """Descriptors as float32 rows; binary ones (uint8 bytes) unpacked to bits."""
    d = np.asarray(descriptors)
    if binary:
        return np.unpackbits(d.astype(np.uint8), axis=1).astype(np.float32)
    return d.astype(np.float32, copy=False)


def neg_sq_distances(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    """(Na, Nb) minus squared Euclidean distances (= minus Hamming for unpacked bits), in place of ``a @ b.T``."""
    s = a @ b.T
    s *= 2.0
    s -= (a * a).sum(1)[:, None]
    s -= (b * b).sum(1)[None, :]
    return s


def mutual_nearest(
    desc_a: NDArray,
    desc_b: NDArray,
    binary: bool,
    ratio: float = 0.0,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Mutual nearest-neighbour matches between two descriptor sets.

    Parameters
    ----------
    desc_a, desc_b : (Na, D), (Nb, D)
        Descriptors of frame k-1 and frame k (float, or uint8 bytes when ``binary``).
    binary : bool
        True for binary descriptors compared by Hamming distance.
    ratio : float
        Lowe ratio test: keep a match only if its distance is below ``ratio`` times
        the second-nearest distance of its row (Euclidean, or Hamming); 0 disables it.

    Returns
    -------
    (ia, ib) : index arrays of equal length into ``desc_a`` and ``desc_b``.
    """
    empty = np.zeros(0, dtype=np.intp)
    if len(desc_a) == 0 or len(desc_b) == 0:
        return empty, empty
    score = neg_sq_distances(descriptor_matrix(desc_a, binary), descriptor_matrix(desc_b, binary))
    ia = np.arange(len(desc_a))
    ib = score.argmax(axis=1)
    best = score[ia, ib]
    # max along axis 0 is vectorised in numpy, argmax along it is not: compare values instead.
    keep = best >= score.max(axis=0)[ib]
    ia, ib, best = ia[keep], ib[keep], best[keep]
    if ratio > 0 and score.shape[1] >= 2:
        second = -np.partition(-score[ia], 1, axis=1)[:, 1]
        d1, d2 = np.maximum(-best, 0.0), np.maximum(-second, 0.0)
        ok = d1 < (ratio * ratio * d2 if not binary else ratio * d2)
        ia, ib = ia[ok], ib[ok]
    return ia, ib
