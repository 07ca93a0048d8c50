"""The real KITTI odometry ground-truth trajectories 00-10, shipped with the package.

The poses are KITTI's (Geiger et al., IJRR 2013, CC BY-NC-SA 3.0); see
``vodrnn/data/README.md``.  They drive the synthetic camera: the rendered frames
follow the real motion, including KITTI's stops, turns and GPS/IMU jitter.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
from numpy.typing import NDArray

from vodrnn.errors import InputError

#: Names of the shipped trajectories.
KITTI_TRAJECTORIES: tuple[str, ...] = tuple(f"{s:02d}" for s in range(11))

_DATA_FILE = "kitti_poses.npz"


def _orthonormalise(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Nearest rotation matrices (N, 3, 3) to ``R`` in the Frobenius norm (SVD)."""
    U, _, Vt = np.linalg.svd(R)
    D = np.ones((len(R), 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    return (U * D[:, None, :]) @ Vt


def load_kitti_trajectory(name: str) -> NDArray[np.float64]:
    """Ground-truth poses of KITTI odometry sequence ``name`` ("00" .. "10").

    Returns
    -------
    (N, 4, 4) float64 T_wc [m], world = KITTI's first camera frame of the sequence.
    """
    if name not in KITTI_TRAJECTORIES:
        raise InputError(f"no shipped KITTI trajectory {name!r} (known: 00-10)")
    with resources.files("vodrnn.data").joinpath(_DATA_FILE).open("rb") as fh:
        with np.load(fh, allow_pickle=False) as data:
            rows = data[name].astype(np.float64)
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :] = rows.reshape(-1, 3, 4)
    T[:, :3, :3] = _orthonormalise(T[:, :3, :3])
    return T


#: Range of the angle [deg] between a KITTI camera's displacement and its x-z plane (positive:
#: down, camera y): p1-p99 of 00-10 is -3.2..+2.2 (the camera looks ~1 deg down from the
#: direction of travel); GPS altitude glitches reach 49 deg (08 frames 0-90: +16 m in 90 m).
VERTICAL_TRAVEL_DEG = (-4.5, 2.5)


def drivable_poses(poses: NDArray[np.float64], vertical_deg: tuple[float, float] = VERTICAL_TRAVEL_DEG
                   ) -> NDArray[np.float64]:
    """The camera path a car could have driven under ground truth ``poses`` (N, 4, 4) T_wc [m].

    A car moves along its body, so its camera's displacement stays within a few degrees
    of the camera's x-z plane.  Where KITTI's ground truth climbs or falls steeper than
    ``vertical_deg`` relative to the camera (GPS altitude glitches, e.g. the first 90
    frames of 08, while the camera stays level), the vertical part of each step is
    clipped to that range and the positions re-integrated; orientations and step
    lengths along the camera's x-z plane are kept.  Rendering from these poses shows the
    level street a real camera saw, not a ramp rising into the view; the ground truth
    handed out stays the measured one.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if len(poses) < 2:
        return poses.copy()
    R = poses[:-1, :3, :3]
    step = np.einsum("kji,kj->ki", R, np.diff(poses[:, :3, 3], axis=0))  # in camera k-1
    flat = np.linalg.norm(step[:, [0, 2]], axis=1)
    lo, hi = np.tan(np.radians(vertical_deg))
    step[:, 1] = np.clip(step[:, 1], lo * flat, hi * flat)
    out = poses.copy()
    out[1:, :3, 3] = poses[0, :3, 3] + np.cumsum(np.einsum("kij,kj->ki", R, step), axis=0)
    return out
