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
