"""SO(3) and SE(3) on numpy arrays, built on :mod:`scipy.spatial.transform`.

Conventions (DESIGN.md): a pose is a 4x4 float64 matrix ``T_wc`` (camera to
world); the camera frame is x right, y down, z forward; the relative motion of
frame k is ``T_{k-1}^-1 T_k``.  A rotation increment is a rotation vector
``xi = theta * u`` in radians (the so(3) logarithm, scipy's ``as_rotvec``), not
the quaternion logarithm, which would be ``xi / 2``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
FloatArray = NDArray[np.float64]


def rotvec_to_matrix(xi: ArrayLike) -> FloatArray:
    """Rotation vectors (..., 3) [rad] to rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation  # here: scipy.spatial costs 0.5 s to import

    xi = np.asarray(xi, dtype=np.float64)
    flat = Rotation.from_rotvec(xi.reshape(-1, 3)).as_matrix()
    return flat.reshape(xi.shape[:-1] + (3, 3))


def matrix_to_rotvec(R: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) to rotation vectors (..., 3) [rad], angle in [0, pi]."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=np.float64)
    flat = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec()
    return flat.reshape(R.shape[:-2] + (3,))


def rotation_angle(R: ArrayLike) -> FloatArray:
    """Angle [rad] of rotation matrices (..., 3, 3), from the trace, clipped to [0, pi].

    This is the formula of the KITTI devkit (``acos((trace - 1) / 2)`` with the
    argument clipped to [-1, 1]), so that segment errors match it exactly.  Near zero
    it is ill-conditioned (an error of 1e-7 in the trace gives 0.03 deg); use the norm
    of :func:`matrix_to_rotvec` where accuracy for small angles matters.
    """
    R = np.asarray(R, dtype=np.float64)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arccos(np.clip(c, -1.0, 1.0))


#: Tolerance on the entries of R^T R - I of a pose's rotation block (KITTI files hold about 1e-6).
ROTATION_TOLERANCE = 1e-3


def check_poses(T: ArrayLike, what: str = "poses") -> FloatArray:
    """``T`` as (N, 4, 4) float64 poses, or ValueError naming ``what`` and the first bad pose.

    Checked: the shape, finite entries, rotation blocks with ``|R^T R - I| <``
    :data:`ROTATION_TOLERANCE` and ``det R > 0``, and the last row (0, 0, 0, 1).
    """
    T = np.asarray(T, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"{what}: expected (N, 4, 4) poses, got shape {T.shape}")
    finite = np.all(np.isfinite(T), axis=(1, 2))
    R = np.where(finite[:, None, None], T[:, :3, :3], np.eye(3))
    err = np.max(np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)), axis=(1, 2))
    bad = ~finite | (err > ROTATION_TOLERANCE) | (np.linalg.det(R) <= 0) | np.any(T[:, 3] != [0, 0, 0, 1], axis=1)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        why = ("a non-finite value" if not finite[k] else "a last row other than (0, 0, 0, 1)"
               if np.any(T[k, 3] != [0, 0, 0, 1]) else f"a rotation block that is not a rotation "
               f"(|R^T R - I| = {err[k]:.2g}, det = {np.linalg.det(R[k]):.3f})")
        raise ValueError(f"{what}: pose {k} has {why}")
    return T


def make_pose(R: ArrayLike, t: ArrayLike) -> FloatArray:
    """Stack rotations (..., 3, 3) and translations (..., 3) into poses (..., 4, 4)."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def inverse_pose(T: ArrayLike) -> FloatArray:
    """Inverse of rigid poses (..., 4, 4), using R^T rather than a general inverse."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def relative_poses(T: ArrayLike) -> FloatArray:
    """Relative motions ``T_{k-1}^-1 T_k`` (N-1, 4, 4) of a trajectory (N, 4, 4).

    Entry k-1 is camera k expressed in camera k-1.
    """
    T = np.asarray(T, dtype=np.float64)
    return inverse_pose(T[:-1]) @ T[1:]


def rebase(T: ArrayLike, origin: ArrayLike | None = None) -> FloatArray:
    """Express poses (N, 4, 4) relative to ``origin`` (default: the first pose)."""
    T = np.asarray(T, dtype=np.float64)
    origin = T[0] if origin is None else np.asarray(origin, dtype=np.float64)
    return inverse_pose(origin) @ T


def integrate(
    rot_increments: ArrayLike,
    directions: ArrayLike,
    scales: ArrayLike,
    start: ArrayLike | None = None,
) -> FloatArray:
    """Integrate relative motions into a trajectory of N+1 poses.

    As in the paper and DESIGN.md: ``R_k = R_{k-1} R_rel,k`` and
    ``p_k = p_{k-1} + R_k (s_k d_k)``, where ``d_k`` is the unit translation
    direction of the camera displacement expressed in camera k (for OpenCV's
    ``recoverPose`` output that is ``-t_k / |t_k|``) and ``s_k`` the scale.

    Parameters
    ----------
    rot_increments : array (N, 3) rotation vectors [rad] or (N, 3, 3) matrices
        ``R_rel,k``, the rotation of camera k in camera k-1.
    directions : array (N, 3)
        Translation directions ``d_k``, normalised here (a zero vector stays zero).
    scales : array (N,)
        Step lengths ``s_k`` [m].
    start : array (4, 4), optional
        The first pose ``T_0`` (camera to world), rigid (:func:`check_poses`; (3, 4): its top
        rows); identity by default.

    A wrong shape, a non-finite value or a start that is not a rigid pose raises ValueError naming it.

    Returns
    -------
    array (N+1, 4, 4)
        Poses ``T_wc`` of frames 0..N.
    """
    inc = np.asarray(rot_increments, dtype=np.float64)
    if inc.shape[1:] not in ((3,), (3, 3)):
        raise ValueError(f"integrate: rot_increments must be (N, 3) rotation vectors or (N, 3, 3) matrices, "
                         f"got shape {inc.shape}")
    n = inc.shape[0]
    d = np.asarray(directions, dtype=np.float64)
    s = np.asarray(scales, dtype=np.float64).reshape(-1)
    if d.shape != (n, 3) or s.shape != (n,):
        raise ValueError(f"integrate: {n} rotations need directions of shape ({n}, 3) and scales of shape ({n},), "
                         f"got {d.shape} and {s.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(d)) and np.all(np.isfinite(inc))):
        raise ValueError("integrate: rotations, directions and step lengths must be finite numbers "
                         "(a VO run with scale='gt' leaves the step length, None, to the caller)")
    if start is not None and np.shape(start) not in ((4, 4), (3, 4)):
        raise ValueError(f"integrate: start must be a 4x4 (or 3x4) pose, got shape {np.shape(start)}")
    T0 = np.eye(4)
    if start is not None:  # a 3x4 one is a KITTI pose-file row, reshaped
        T0[:len(start)] = np.asarray(start, dtype=np.float64)
        T0 = check_poses(T0[None], "integrate: start")[0]
    R_rel = rotvec_to_matrix(inc) if inc.ndim == 2 else inc
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.divide(d, norm, out=np.zeros_like(d), where=norm > 0)
    R = np.empty((n + 1, 3, 3))
    R[0] = T0[:3, :3]
    for k in range(n):  # sequential by nature: each rotation depends on the previous
        R[k + 1] = R[k] @ R_rel[k]
    steps = np.einsum("kij,kj->ki", R[1:], d * s[:, None])
    p = T0[:3, 3] + np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    return make_pose(R, p)


def umeyama(
    src: ArrayLike, dst: ArrayLike, with_scale: bool
) -> tuple[FloatArray, FloatArray, float]:
    """Least-squares similarity that maps points ``src`` onto ``dst`` (Umeyama 1991).

    Finds ``R, t, s`` minimising ``sum |dst_i - (s R src_i + t)|^2``.

    Parameters
    ----------
    src, dst : arrays (N, 3)
        Corresponding points (e.g. estimated and ground-truth positions) [m].
    with_scale : bool
        Estimate ``s`` (Sim(3)); otherwise ``s = 1`` (SE(3)).

    Returns
    -------
    R : (3, 3), t : (3,), s : float
    """
    x = np.asarray(src, dtype=np.float64)
    y = np.asarray(dst, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 2:
        raise ValueError(f"umeyama needs two (N>=2, 3) arrays, got {x.shape} and {y.shape}")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    cov = yc.T @ xc / x.shape[0]
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    var_x = np.mean(np.sum(xc**2, axis=1))
    s = float(np.trace(np.diag(D) @ S) / var_x) if with_scale else 1.0
    t = my - s * R @ mx
    return R, t, s
