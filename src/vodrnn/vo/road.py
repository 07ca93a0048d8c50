"""Road features: corners of the lane ahead tracked into the next frame, for the camera-height scale.

The VO's own features favour strong corners, which the asphalt of the lane rarely
has: on KITTI only a few dozen land in the lane ahead.  :class:`RoadTracker` adds
corners of that region alone, detected with a low FAST threshold in frame k-1 and
tracked into frame k by pyramidal Lucas-Kanade (with a forward-backward check:
without it, bad tracks on the weak asphalt texture threw off some road fits) on
image crops, so that its cost stays small.  When the caller predicts the road's
homography (from this pair's rotation and direction, the last speed and road
plane), the tracks start at the predicted positions and one pyramid level is
enough; otherwise (the first frames) the full pyramid finds the large road flow.  It runs only when the scale comes from
the camera height.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from vodrnn.vo.features import bucket
from vodrnn.vo.ground import DOWN, ROAD_DEPTH_M, ROAD_HALF_WIDTH_M, rays, road_corridor

#: FAST threshold on the road [grey levels] (asphalt has weak corners).
ROAD_FAST_THRESHOLD = 14
#: Corners kept per frame, spread over a (columns, rows) grid of the road region.
ROAD_FEATURES, ROAD_GRID = 100, (8, 3)
#: Lucas-Kanade window [px] and pyramid levels without and with a predicted flow
#: (road flow near the bottom reaches ~40 px; a prediction is off by a few px).
ROAD_WINDOW, ROAD_LEVELS, PREDICTED_LEVELS = 11, 3, 1
#: Forward-backward error above which a road track is dropped [px].
ROAD_FB_THRESHOLD = 1.0
#: Extra rows above the road region kept in the crops, and columns on each side [px].
CROP_MARGIN = 16


def road_region(K: NDArray[np.float64], image_size: tuple[int, int], height: float) -> tuple[int, int, int, int]:
    """Pixel box (x0, y0, x1, y1) of the lane corridor ahead for a level camera at ``height`` [m].

    Rows from the far end of the corridor (:data:`ROAD_DEPTH_M`) to the image bottom;
    columns of the corridor's width (:data:`ROAD_HALF_WIDTH_M`) at the bottom row.
    """
    w, h = image_size
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    y0 = int(np.clip(cy + fy * height / ROAD_DEPTH_M[1], 0, h - 2))
    near = max(min(fy * height / max(h - cy, 1.0), ROAD_DEPTH_M[1]), ROAD_DEPTH_M[0])  # depth at the bottom row
    half = fx * ROAD_HALF_WIDTH_M / near
    x0 = int(np.clip(cx - half, 0, w - 2))
    x1 = int(np.clip(cx + half, x0 + 2, w))
    return x0, y0, x1, h


def road_mask(K: NDArray[np.float64], box: tuple[int, int, int, int], height: float) -> NDArray[np.uint8]:
    """uint8 mask (255 inside) of the box's pixels whose ray meets the level road inside the corridor."""
    x0, y0, x1, y1 = box
    u, v = np.meshgrid(np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
    inside = road_corridor(rays(np.c_[u.ravel(), v.ravel()], K), DOWN, height)
    return np.where(inside, 255, 0).astype(np.uint8).reshape(u.shape)


class RoadTracker:
    """Corners of the road corridor of frame k-1 (as seen by a level camera) tracked into frame k.

    Parameters
    ----------
    K : (3, 3) intrinsics [px]; height : camera height above the road [m].
    """

    def __init__(self, K: NDArray[np.float64], height: float) -> None:
        self.K, self.height = np.asarray(K, dtype=np.float64), float(height)
        self.fast = cv2.FastFeatureDetector_create(threshold=ROAD_FAST_THRESHOLD, nonmaxSuppression=True)
        self.lk = dict(winSize=(ROAD_WINDOW, ROAD_WINDOW),
                       criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 0.03))
        self._prev: NDArray[np.uint8] | None = None
        self._box: tuple[int, int, int, int] | None = None
        self._mask: NDArray[np.uint8] | None = None

    def process(self, image: NDArray[np.uint8], homography: NDArray[np.float64] | None = None,
                ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Take frame k (8-bit grayscale); return matched road pixels (M, 2) in frame k-1 and frame k [px].

        ``homography`` : (3, 3) predicted map of road pixels from frame k-1 to frame k, or None.
        """
        prev, self._prev = self._prev, image
        empty = np.zeros((0, 2), np.float32)
        if prev is None or prev.shape != image.shape:
            return empty, empty
        h, w = image.shape
        if self._box is None:
            self._box = road_region(self.K, (w, h), self.height)
            self._mask = road_mask(self.K, self._box, self.height)
        x0, y0, x1, y1 = self._box
        # crops with a margin: the pyramids are built on them only
        cx0, cy0, cx1 = max(x0 - CROP_MARGIN, 0), max(y0 - CROP_MARGIN, 0), min(x1 + CROP_MARGIN, w)
        a, b = np.ascontiguousarray(prev[cy0:y1, cx0:cx1]), np.ascontiguousarray(image[cy0:y1, cx0:cx1])
        keypoints = self.fast.detect(prev[y0:y1, x0:x1], self._mask)
        if len(keypoints) < 8:
            return empty, empty
        pts = cv2.KeyPoint_convert(keypoints)
        scores = np.array([kp.response for kp in keypoints], dtype=np.float32)
        p0 = pts[bucket(pts, scores, (x1 - x0, y1 - y0), ROAD_GRID, ROAD_FEATURES)] + np.float32([x0 - cx0, y0 - cy0])
        offset = np.float32([cx0, cy0])
        if homography is None:
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, None, maxLevel=ROAD_LEVELS, **self.lk)
            levels = ROAD_LEVELS
        else:
            guess = cv2.perspectiveTransform((p0 + offset)[None], homography)[0] - offset
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, guess.astype(np.float32), maxLevel=PREDICTED_LEVELS,
                                                  flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **self.lk)
            levels = PREDICTED_LEVELS
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, p1, p0.copy(), maxLevel=levels,
                                               flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **self.lk)
        ch, cw = b.shape
        inside = (p1[:, 0] >= 0) & (p1[:, 0] < cw - 1) & (p1[:, 1] >= 0) & (p1[:, 1] < ch - 1)
        keep = ((st1.ravel() == 1) & (st2.ravel() == 1) & inside
                & (np.linalg.norm(p0 - p0b, axis=1) < ROAD_FB_THRESHOLD))
        return p0[keep] + offset, p1[keep] + offset
