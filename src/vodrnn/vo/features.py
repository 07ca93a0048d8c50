"""Feature front ends: from each new image to point correspondences with the previous one.

One interface, :class:`FeatureTracker`, with two families of back ends:

* descriptor back ends (:class:`DescriptorTracker`): SIFT, ORB or AKAZE keypoints
  and descriptors, matched between consecutive frames by mutual nearest neighbours
  (:mod:`vodrnn.vo.matching`);
* :class:`KLTTracker`: FAST or Shi-Tomasi corners tracked into the next frame by
  pyramidal Lucas-Kanade, with a forward-backward check.

The paper used SURF.  SURF is patented and is not part of the OpenCV wheels on
PyPI (it lives in the non-free contrib build), so SIFT stands in as the closest
available detector/descriptor.  AKAZE is in the main module of OpenCV 4.x.

Every back end spreads its features over the image by bucketing (:func:`bucket`):
the image is cut into a grid and each cell keeps its share of the strongest
responses, so that a textured corner of the image cannot take all the features.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from vodrnn.vo.config import VOConfig
from vodrnn.vo.matching import mutual_nearest


@dataclass(frozen=True)
class Correspondences:
    """Matched points between frame k-1 and frame k.

    Attributes
    ----------
    prev, cur : (M, 2) float32 pixel positions in frame k-1 and frame k [px].
    n_keypoints : features found in frame k (KLT: corners detected in frame k).
    detect_ms, match_ms : wall time of detection and of matching/tracking [ms].
    """

    prev: NDArray[np.float32]
    cur: NDArray[np.float32]
    n_keypoints: int
    detect_ms: float
    match_ms: float

    def __len__(self) -> int:
        return len(self.prev)


def bucket(points: NDArray, scores: NDArray, image_size: tuple[int, int],
           grid: tuple[int, int], n: int) -> NDArray[np.intp]:
    """Pick at most ``n`` features spread over a grid, strongest first in each cell.

    Features are ranked inside their cell by score; the selection takes every
    cell's best, then every cell's second best, and so on, so cells that run out
    leave their quota to the others.

    Parameters
    ----------
    points : (N, 2) pixel positions [px]; scores : (N,) larger is better.
    image_size : (width, height) [px]; grid : (columns, rows).

    Returns
    -------
    Indices into ``points``, at most ``n``.
    """
    if len(points) <= n:
        return np.arange(len(points))
    w, h = image_size
    cols, rows = grid
    cx = np.clip((points[:, 0] * cols / w).astype(np.intp), 0, cols - 1)
    cy = np.clip((points[:, 1] * rows / h).astype(np.intp), 0, rows - 1)
    cell = cy * cols + cx
    order = np.lexsort((-scores, cell))
    sorted_cell = cell[order]
    first = np.searchsorted(sorted_cell, sorted_cell, side="left")
    rank = np.empty(len(points), dtype=np.intp)
    rank[order] = np.arange(len(points)) - first
    return np.lexsort((-scores, rank))[:n]


class FeatureTracker(abc.ABC):
    """Turns a stream of images into correspondences between consecutive frames."""

    def __init__(self, config: VOConfig) -> None:
        self.config = config

    @abc.abstractmethod
    def process(self, image: NDArray[np.uint8]) -> Correspondences:
        """Take frame k (8-bit grayscale) and return its matches with frame k-1.

        The first image gives empty correspondences.
        """


class DescriptorTracker(FeatureTracker):
    """SIFT, ORB or AKAZE keypoints, bucketed, matched by mutual nearest neighbours."""

    def __init__(self, config: VOConfig) -> None:
        super().__init__(config)
        n = config.n_features
        if config.detector == "sift":
            self.detector = cv2.SIFT_create()
            self.binary = False
        elif config.detector == "orb":
            self.detector = cv2.ORB_create(nfeatures=3 * n, fastThreshold=10)
            self.binary = True
        elif config.detector == "akaze":
            self.detector = cv2.AKAZE_create(threshold=1e-4)
            self.binary = True
        else:
            raise ValueError(f"{config.detector!r} is not a descriptor back end")
        self._prev: tuple[NDArray[np.float32], NDArray] | None = None

    def detect(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.float32], NDArray]:
        """Bucketed keypoint positions (N, 2) [px] and their descriptors (N, D).

        Detection and description run together: for SIFT and AKAZE, describing a
        subset afterwards would build the scale space a second time.  With
        ``detect_scale`` < 1 they run on a reduced image (positions are mapped
        back to full resolution); OpenCV's SIFT always doubles its input first,
        so 0.5 makes it start at the original resolution, at a quarter of the cost.
        """
        f = self.config.detect_scale
        small = image if f == 1.0 else cv2.resize(image, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        keypoints, desc = self.detector.detectAndCompute(small, None)
        if desc is None or not keypoints:
            return np.zeros((0, 2), np.float32), np.zeros((0, 0), np.uint8)
        # pixel centres: x_full + 0.5 = (x_small + 0.5) / f
        pts = (np.array([kp.pt for kp in keypoints], dtype=np.float32) + 0.5) / f - 0.5
        resp = np.array([kp.response for kp in keypoints], dtype=np.float32)
        h, w = image.shape
        keep = bucket(pts, resp, (w, h), self.config.grid, self.config.n_features)
        return pts[keep], desc[keep]

    def process(self, image: NDArray[np.uint8]) -> Correspondences:
        """See :meth:`FeatureTracker.process`: the bucketed keypoints of frame k (:meth:`detect`)
        matched to frame k-1's by mutual nearest neighbours (Lowe ratio ``config.ratio``); positions [px].
        ``n_keypoints`` counts frame k's bucketed keypoints."""
        t0 = time.perf_counter()
        pts, desc = self.detect(image)
        t1 = time.perf_counter()
        prev, self._prev = self._prev, (pts, desc)
        if prev is None:
            ia = ib = np.zeros(0, dtype=np.intp)
            prev_pts = pts
        else:
            prev_pts, prev_desc = prev
            ia, ib = mutual_nearest(prev_desc, desc, self.binary, self.config.ratio)
        t2 = time.perf_counter()
        return Correspondences(prev_pts[ia], pts[ib], len(pts), 1e3 * (t1 - t0), 1e3 * (t2 - t1))


class KLTTracker(FeatureTracker):
    """Corners of frame k-1 tracked into frame k by pyramidal Lucas-Kanade.

    Fresh corners are detected in every frame (bucketed) and tracked into the
    next one; a track is kept when tracking it back lands within
    ``fb_threshold`` pixels of its start (forward-backward check).  Only the
    tracks that the forward pass found inside the image are tracked back (each
    point is tracked independently, so this only saves the work on lost ones).
    (OpenCV's Python binding does not take prebuilt pyramids, so each call builds its own.)
    """

    def __init__(self, config: VOConfig) -> None:
        super().__init__(config)
        self.fast = cv2.FastFeatureDetector_create(threshold=config.fast_threshold, nonmaxSuppression=True)
        self.lk = dict(winSize=(config.klt_window, config.klt_window), maxLevel=config.klt_levels,
                       criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        self._prev: tuple[NDArray[np.uint8], NDArray[np.float32]] | None = None

    def detect(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Bucketed corner positions (N, 2) [px]."""
        c = self.config
        h, w = image.shape
        if c.corner == "fast":
            # low-contrast frames (dusk, shadow): lower the threshold until there are enough corners
            for threshold in (c.fast_threshold, c.fast_threshold // 2, max(c.fast_threshold // 4, 1)):
                self.fast.setThreshold(threshold)
                keypoints = self.fast.detect(image, None)
                if len(keypoints) >= c.n_features:
                    break
            pts = np.asarray(cv2.KeyPoint_convert(keypoints), dtype=np.float32).reshape(-1, 2)  # () when empty
            scores = np.array([kp.response for kp in keypoints], dtype=np.float32)
        else:
            found = cv2.goodFeaturesToTrack(image, maxCorners=3 * c.n_features, qualityLevel=0.01,
                                            minDistance=c.min_corner_distance)
            pts = np.zeros((0, 2), np.float32) if found is None else found.reshape(-1, 2)
            scores = -np.arange(len(pts), dtype=np.float32)  # returned strongest first
        return pts[bucket(pts, scores, (w, h), c.grid, c.n_features)]

    def process(self, image: NDArray[np.uint8]) -> Correspondences:
        """See :meth:`FeatureTracker.process`: frame k-1's corners tracked into frame k, kept when they
        land inside the image and track back within ``config.fb_threshold`` [px] of their start;
        positions [px].  ``n_keypoints`` counts the corners detected in frame k (tracked from it
        into frame k+1 at the next call)."""
        t0 = time.perf_counter()
        pts = self.detect(image)
        t1 = time.perf_counter()
        prev, self._prev = self._prev, (image, pts)
        empty = np.zeros((0, 2), np.float32)
        if prev is None or len(prev[1]) == 0:
            return Correspondences(empty, empty, len(pts), 1e3 * (t1 - t0), 1e3 * (time.perf_counter() - t1))
        prev_image, p0 = prev
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev_image, image, p0, None, **self.lk)
        h, w = image.shape
        tracked = np.flatnonzero((st1.ravel() == 1) & (p1[:, 0] >= 0) & (p1[:, 0] < w)
                                 & (p1[:, 1] >= 0) & (p1[:, 1] < h))
        keep = tracked[:0]
        if len(tracked):
            p0b, st2, _ = cv2.calcOpticalFlowPyrLK(image, prev_image, p1[tracked], None, **self.lk)
            fb = np.linalg.norm(p0[tracked] - p0b, axis=1)
            keep = tracked[(st2.ravel() == 1) & (fb < self.config.fb_threshold)]
        t2 = time.perf_counter()
        return Correspondences(p0[keep], p1[keep], len(pts), 1e3 * (t1 - t0), 1e3 * (t2 - t1))


def make_tracker(config: VOConfig) -> FeatureTracker:
    """The feature back end named by ``config.detector``."""
    return KLTTracker(config) if config.detector == "klt" else DescriptorTracker(config)
