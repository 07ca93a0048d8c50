"""Feature bucketing and mutual nearest-neighbour matching."""

import cv2
import numpy as np

from vodrnn.vo.features import bucket
from vodrnn.vo.matching import mutual_nearest


def test_mutual_nearest_agrees_with_opencv_cross_check():
    rng = np.random.default_rng(0)
    a = rng.random((300, 128), dtype=np.float32)
    b = np.vstack([a[:200] + rng.normal(0, 0.02, (200, 128)).astype(np.float32),
                   rng.random((150, 128), dtype=np.float32)])
    ia, ib = mutual_nearest(a, b, binary=False)
    ref = {(m.queryIdx, m.trainIdx) for m in cv2.BFMatcher(cv2.NORM_L2, crossCheck=True).match(a, b)}
    assert set(zip(ia.tolist(), ib.tolist())) == ref
    assert {(i, i) for i in range(200)} <= ref


def test_binary_descriptors_use_hamming_distance():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (200, 32), dtype=np.uint8)
    flip = np.zeros_like(a)
    flip[:, 0] = 1  # one bit differs
    b = np.vstack([a ^ flip, rng.integers(0, 256, (50, 32), dtype=np.uint8)])
    ia, ib = mutual_nearest(a, b, binary=True)
    ref = {(m.queryIdx, m.trainIdx) for m in cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(a, b)}
    assert set(zip(ia.tolist(), ib.tolist())) == ref
    assert np.array_equal(ia, ib)


def test_ratio_test_drops_ambiguous_matches():
    a = np.array([[0.0, 0.0], [10.0, 0.0]], dtype=np.float32)
    b = np.array([[0.0, 0.1], [10.0, 1.0], [10.0, -1.1]], dtype=np.float32)
    ia, ib = mutual_nearest(a, b, binary=False)
    assert list(zip(ia, ib)) == [(0, 0), (1, 1)]
    ia, ib = mutual_nearest(a, b, binary=False, ratio=0.8)
    assert list(zip(ia, ib)) == [(0, 0)]  # 1.0 vs 1.1: ambiguous
    assert all(len(x) == 0 for x in mutual_nearest(a[:0], b, binary=False))


def test_bucket_spreads_features_over_the_grid():
    rng = np.random.default_rng(2)
    crowd = np.c_[rng.uniform(0, 50, 500), rng.uniform(0, 50, 500)]   # strong, in one corner
    spread = np.c_[rng.uniform(0, 400, 100), rng.uniform(0, 200, 100)]
    pts = np.vstack([crowd, spread])
    scores = np.r_[np.full(500, 10.0), np.ones(100)]
    keep = bucket(pts, scores, (400, 200), (4, 2), 80)
    assert len(keep) == 80 and len(set(keep.tolist())) == 80
    cells = (pts[keep, 0] // 100).astype(int) + 4 * (pts[keep, 1] // 100).astype(int)
    assert len(np.unique(cells)) == 8
    assert np.array_equal(bucket(pts[:10], scores[:10], (400, 200), (4, 2), 80), np.arange(10))
