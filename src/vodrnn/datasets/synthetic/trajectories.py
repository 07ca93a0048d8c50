"""The real KITTI odometry ground-truth trajectories 00-10, shipped with the package.

The poses are KITTI's (Geiger et al., IJRR 2013, CC BY-NC-SA 3.0); see
``vodrnn/data/README.md``.  They drive the synthetic camera: the rendered frames
follow the real motion, including KITTI's stops, turns and GPS/IMU jitter.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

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
        alike = f"{int(name):02d}" if name.isdigit() and f"{int(name):02d}" in KITTI_TRAJECTORIES else None
        hint = f"; did you mean {alike!r}?" if alike else ""
        raise InputError(f"no shipped KITTI trajectory {name!r} (known: 00-10){hint}")
    with resources.files("vodrnn.data").joinpath(_DATA_FILE).open("rb") as fh:
        with np.load(fh, allow_pickle=False) as data:
            rows = data[name].astype(np.float64)
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :] = rows.reshape(-1, 3, 4)
    T[:, :3, :3] = _orthonormalise(T[:, :3, :3])
    return T


#: What KITTI's licence asks for wherever its data is shown or shipped.
KITTI_ATTRIBUTION = ('KITTI odometry ground truth: A. Geiger, P. Lenz, C. Stiller, R. Urtasun, "Vision meets '
                     'Robotics: The KITTI Dataset", IJRR 2013; licensed CC BY-NC-SA 3.0')


def is_kitti_ground_truth(name: str, poses: NDArray[np.float64]) -> bool:
    """Whether ``poses`` (N, 4, 4) T_wc [m] are (a stretch of) KITTI's ground truth of sequence
    ``name`` (00-10): consecutive frames of it at the same positions, to 1 mm (the shipped copy is
    float32), e.g. the first 51 frames of 06."""
    if name not in KITTI_TRAJECTORIES or len(poses) == 0:
        return False
    kitti = load_kitti_trajectory(name)[:, :3, 3]
    here = poses[:, :3, 3]
    starts = np.flatnonzero(np.all(np.abs(kitti[:len(kitti) - len(here) + 1] - here[0]) <= 1e-3, axis=1))
    return any(np.allclose(kitti[k:k + len(here)], here, rtol=0, atol=1e-3) for k in starts)


#: Range of the angle [deg] between a KITTI camera's displacement and its x-z plane (positive:
#: down, camera y): p1-p99 of 00-10 is -3.2..+2.2 (the camera looks ~1 deg down from the
#: direction of travel); GPS altitude glitches reach 49 deg (08 frames 0-90: +16 m in 90 m).
VERTICAL_TRAVEL_DEG = (-4.5, 2.5)
#: Distance [m] behind camera 0 of the point of the car that moves along the car's axis (near
#: the rear axle): of the points 0-2.5 m behind the camera, the one whose KITTI displacement
#: (00-10, steps > 0.2 m, against the mean heading of the step) keeps closest to the camera's
#: axis, p1-p99 -3.8..+3.5 deg (the camera itself: -8.7..+7.6 deg, it swings out in turns).
AXLE_BEHIND_CAMERA_M = 1.0
#: Largest sideways angle [deg] of that point's displacement from the car's axis, p1-p99 of
#: 00-10 widened by the margin of ``VERTICAL_TRAVEL_DEG``: 0.7 % of the steps exceed it, mostly
#: GPS position jumps (02 frames 1998-2007: +-0.2 m sideways every few frames) and the straight
#: chords KITTI's ground truth interpolates across GPS gaps while the camera turns (00 frames
#: 2687-2700: 20-30 deg of crabbing, ended by a jump).
LATERAL_SLIP_DEG = 6.0


def drivable_poses(poses: NDArray[np.float64], vertical_deg: tuple[float, float] = VERTICAL_TRAVEL_DEG,
                   lateral_deg: float = LATERAL_SLIP_DEG, axle_m: float = AXLE_BEHIND_CAMERA_M,
                   ) -> NDArray[np.float64]:
    """The camera path a car could have driven under ground truth ``poses`` (N, 4, 4) T_wc [m].

    A car moves along its body: its rear axle along the car's axis, its camera within a
    few degrees of the camera's x-z plane.  Each step heads for the next ground-truth
    position and is clipped to what the car can drive:

    - vertically, where KITTI's ground truth climbs or falls steeper than ``vertical_deg``
      relative to the camera k-1 (GPS altitude glitches, e.g. the first 90 frames of 08,
      while the camera stays level): the vertical part of the step is clipped to that
      range and the height removed is not caught up (the street stayed level);
    - sideways, where the point ``axle_m`` behind the camera would slip by more than
      ``lateral_deg`` from the car's mean heading over the step (GPS position jumps, and
      the straight chords the ground truth interpolates across GPS gaps while the camera
      turns): the sideways part is clipped, and caught up by the following steps within
      the same limit (the positions after a gap or a jump are measured again).

    Orientations are kept.  Rendering from these poses shows the street a real camera
    saw, not a ramp rising into the view or a camera jumping sideways; the ground truth
    handed out stays the measured one.  Where no step is clipped the poses are returned
    unchanged.
    """
    poses = np.asarray(poses, dtype=np.float64)
    out = poses.copy()
    if len(poses) < 2:
        return out
    R, pos, axis = poses[:, :3, :3], poses[:, :3, 3], poses[:, :3, 2]
    half = Rotation.from_matrix(np.swapaxes(R[:-1], 1, 2) @ R[1:]).as_rotvec() / 2
    R_mid = R[:-1] @ Rotation.from_rotvec(half).as_matrix()  # the car's mean heading over each step
    lo, hi = np.tan(np.radians(vertical_deg))
    slip = np.tan(np.radians(lateral_deg))
    dropped = np.zeros(3)  # height clipped so far (world), not caught up
    for k in range(1, len(poses)):
        step = pos[k] - dropped - out[k - 1, :3, 3]
        swing = axle_m * (axis[k] - axis[k - 1])  # camera displacement - axle displacement
        a = R_mid[k - 1].T @ (step - swing)
        a[0] = np.clip(a[0], -slip * abs(a[2]), slip * abs(a[2]))
        step = R_mid[k - 1] @ a + swing
        c = R[k - 1].T @ step
        flat = np.hypot(c[0], c[2])
        y = np.clip(c[1], lo * flat, hi * flat)
        dropped += R[k - 1][:, 1] * (c[1] - y)
        c[1] = y
        out[k, :3, 3] = out[k - 1, :3, 3] + R[k - 1] @ c
    return out
