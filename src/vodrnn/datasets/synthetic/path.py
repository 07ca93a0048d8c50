"""The road under a trajectory: a centreline sampled every metre of arc length.

The road surface is put ``camera_height`` below the camera along the camera's own
(smoothed) down axis, so it follows the trajectory's height and banking.  Stations
are spaced 1 m along the driven path; the path is extended straight beyond both
ends so that the world exists ahead of the last frame and behind the first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from vodrnn.datasets import CAMERA_HEIGHT_M

#: Height of the synthetic camera above the road [m]: KITTI's camera 0.
CAMERA_HEIGHT = CAMERA_HEIGHT_M
#: Station spacing along the path [m].
STATION_SPACING = 1.0
#: Straight extension of the path before the first and after the last frame [m].
EXTENSION = (60.0, 250.0)


@dataclass(frozen=True)
class RoadPath:
    """Stations along the road, in world coordinates.

    Attributes
    ----------
    s : (M,) arc length of each station [m]; 0 at the first frame.
    centre : (M, 3) road-surface point below the camera path [m].
    forward, right, up : (M, 3) unit vectors of the local road frame.
    curvature : (M,) signed horizontal curvature [1/m], positive turning right.
    frame_s : (N,) arc length of each trajectory frame [m].
    """

    s: NDArray[np.float64]
    centre: NDArray[np.float64]
    forward: NDArray[np.float64]
    right: NDArray[np.float64]
    up: NDArray[np.float64]
    curvature: NDArray[np.float64]
    frame_s: NDArray[np.float64]

    def index(self, s: float) -> int:
        """Index of the station nearest to arc length ``s`` [m], clipped to the path."""
        return int(np.clip(np.rint((s - self.s[0]) / STATION_SPACING), 0, len(self.s) - 1))

    def point(self, s: float, lateral: float, height: float = 0.0) -> NDArray[np.float64]:
        """World point at arc length ``s``, ``lateral`` metres right and ``height`` up [m] (interpolated)."""
        x = (s - self.s[0]) / STATION_SPACING
        i = int(np.clip(np.floor(x), 0, len(self.s) - 2))
        a = float(np.clip(x - i, 0.0, 1.0))
        c = (1 - a) * self.centre[i] + a * self.centre[i + 1]
        r = (1 - a) * self.right[i] + a * self.right[i + 1]
        u = (1 - a) * self.up[i] + a * self.up[i + 1]
        return c + lateral * r + height * u

    def heading(self, s: float) -> NDArray[np.float64]:
        """Forward unit vector at arc length ``s`` (nearest station)."""
        return self.forward[self.index(s)]


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def road_path(poses: NDArray[np.float64], camera_height: float = CAMERA_HEIGHT) -> RoadPath:
    """Build the road stations under trajectory ``poses`` (N, 4, 4) T_wc [m]."""
    pos = poses[:, :3, 3]
    down = poses[:, :3, 1]
    # The heading is the camera's optical axis (KITTI's camera 0 looks along the car): robust at
    # stops, where the GPS/IMU positions jitter and their differences point anywhere.
    axis = poses[:, :3, 2]
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    frame_s = np.concatenate([[0.0], np.cumsum(steps)])
    keep = np.concatenate([[True], np.diff(frame_s) > 1e-6])
    ks, kpos, kdown, kaxis = frame_s[keep], pos[keep], down[keep], axis[keep]
    length = ks[-1]
    s_in = np.arange(0.0, length + STATION_SPACING, STATION_SPACING) if length > 0 else np.zeros(1)
    if len(ks) > 1:
        centre = np.stack([np.interp(s_in, ks, kpos[:, d]) for d in range(3)], axis=1)
        dn = np.stack([np.interp(s_in, ks, kdown[:, d]) for d in range(3)], axis=1)
        fwd = np.stack([np.interp(s_in, ks, kaxis[:, d]) for d in range(3)], axis=1)
    else:
        centre, dn, fwd = kpos[:1].copy(), kdown[:1].copy(), kaxis[:1].copy()
    if len(s_in) > 4:
        centre = gaussian_filter1d(centre, 2.0, axis=0, mode="nearest")
        dn = gaussian_filter1d(dn, 3.0, axis=0, mode="nearest")
        fwd = gaussian_filter1d(fwd, 1.0, axis=0, mode="nearest")
    fwd = _unit(fwd)
    dn = _unit(dn - np.sum(dn * fwd, axis=1, keepdims=True) * fwd)
    # Straight extensions at both ends, holding the end frames.
    back = np.arange(-EXTENSION[0], 0.0, STATION_SPACING)
    ahead = np.arange(STATION_SPACING, EXTENSION[1] + STATION_SPACING, STATION_SPACING)
    s = np.concatenate([back, s_in, s_in[-1] + ahead])
    centre = np.concatenate([centre[0] + back[:, None] * fwd[0], centre,
                             centre[-1] + ahead[:, None] * fwd[-1]])
    fwd = np.concatenate([np.repeat(fwd[:1], len(back), 0), fwd, np.repeat(fwd[-1:], len(ahead), 0)])
    dn = np.concatenate([np.repeat(dn[:1], len(back), 0), dn, np.repeat(dn[-1:], len(ahead), 0)])
    right = _unit(np.cross(dn, fwd))
    up = -dn
    dheading = np.sum(np.cross(fwd[:-1], fwd[1:]) * up[:-1], axis=1) / STATION_SPACING
    curvature = -np.concatenate([dheading, dheading[-1:]])
    curvature = gaussian_filter1d(curvature, 2.0, mode="nearest")
    return RoadPath(s=s, centre=centre + camera_height * dn, forward=fwd, right=right, up=up,
                    curvature=curvature, frame_s=frame_s)


def centreline_tree(path: RoadPath, lateral: float) -> cKDTree:
    """KD-tree of the road-centre points (``lateral`` metres right of the camera track)."""
    return cKDTree(path.centre + lateral * path.right)
