"""The road plane between two frames: the metric step length from the known camera height.

Monocular VO gives the rotation R and the translation direction of each frame pair,
not its length.  Road points seen in both frames fix it: a point X on a plane
n . X = H (unit normal n towards the road, in camera k-1; H the camera height [m])
moves by the plane-induced homography ``x_k ~ R x_{k-1} + t (n . x_{k-1}) / H``
(x are rays with z = 1; ``cv2.recoverPose``'s convention x_k = R x_{k-1} + t).  With
R and the unit direction t^ = t / |t| from the essential matrix, the one unknown
vector w = |t| n / H enters linearly:

    x_k ~ R x_{k-1} + t^ (w . x_{k-1})

so each road match gives two linear equations in w (cross-multiplied projection
equations, weighted to be pixel residuals in frame k).  A robust fit (iteratively
reweighted least squares with Tukey's biweight, started from the previous plane)
gives w; then the plane normal is w / |w| and the step length |t| = H |w| [m].
This is the same plane as a RANSAC fit to the triangulated (unit-baseline) road
points, whose height h would give |t| = H / h, but it is solved where the noise
lives (pixels in the image), not on 3D points whose depth noise grows with distance.

The road is selected, before the fit, as the matches whose ray meets the previous
plane in front of the camera inside a corridor (:data:`ROAD_HALF_WIDTH_M`, depths
:data:`ROAD_DEPTH_M`); moving cars, kerbs and parked cars are left to the robust fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: The camera's down axis (camera frame: x right, y down, z forward): the road normal of a level camera.
DOWN = np.array([0.0, 1.0, 0.0])
#: Half-width of the road corridor ahead of the camera, on the plane [m]: the own lane
#: (~3.5 m wide) with a margin, not beyond.  Raised kerbs, pavements and parked cars
#: beside the lane lie above the road and bias the height low and the step long (with
#: 3-4 m the step came out 2-7 % long on synthetic and real KITTI 06, ~0 % with 2 m).
ROAD_HALF_WIDTH_M = 2.0
#: Depth range of the road corridor, on the plane [m] (beyond, the road flow is too small to help).
ROAD_DEPTH_M = (3.0, 25.0)
#: Fewer road inliers than this: no estimate.
MIN_ROAD_POINTS = 12
#: A plane tilted more than this from the camera's down axis is not the road [deg].
MAX_TILT_DEG = 8.0
#: Floor of the robust residual scale [px] (keeps near-perfect fits from rejecting everything).
MIN_SIGMA_PX = 0.25
#: Tukey biweight constant (95 % efficiency for Gaussian residuals).
TUKEY_C = 4.685
#: Reweighting iterations.
IRLS_ITERATIONS = 4


@dataclass(frozen=True)
class RoadFit:
    """The road of one frame pair.

    Attributes
    ----------
    step : length of the camera displacement [m] (for the given camera height), on
        the prior normal.
    step_sd : its standard deviation from the fit [m].
    normal : (3,) unit road normal of the free (3-parameter) fit on the same inliers,
        in camera k-1; None when it tilts more than :data:`MAX_TILT_DEG` from the
        camera's down axis or is ill-determined (a near standstill).
    n_candidates : matches in the road corridor; n_inliers : those the fit kept.
    sigma_px : robust scale of the residuals in frame k [px].
    """

    step: float
    step_sd: float
    normal: NDArray[np.float64] | None
    n_candidates: int
    n_inliers: int
    sigma_px: float


def rays(points: NDArray, K: NDArray[np.float64]) -> NDArray[np.float64]:
    """Viewing rays (M, 3) with z = 1 in the camera frame of pixels (M, 2) [px]."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return np.c_[(p[:, 0] - K[0, 2]) / K[0, 0], (p[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(p))]


def within_tilt(normal: NDArray[np.float64]) -> bool:
    """Whether a unit plane ``normal`` (3,) lies within :data:`MAX_TILT_DEG` of the camera's down axis."""
    return bool(np.degrees(np.arccos(np.clip(normal @ DOWN, -1.0, 1.0))) <= MAX_TILT_DEG)


def road_corridor(ray: NDArray[np.float64], normal: NDArray[np.float64], height: float) -> NDArray[np.bool_]:
    """(M,) True where a ray (z = 1) meets the plane n . X = height inside the road corridor ahead."""
    nr = ray @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(nr > 1e-6, height / nr, np.inf)  # z of the ray's point on the plane [m]
    lateral = np.abs(ray[:, 0] * depth)
    return (depth >= ROAD_DEPTH_M[0]) & (depth <= ROAD_DEPTH_M[1]) & (lateral <= ROAD_HALF_WIDTH_M)


def road_homography(K: NDArray[np.float64], R: NDArray[np.float64], t: NDArray[np.float64],
                    normal: NDArray[np.float64], height: float) -> NDArray[np.float64]:
    """(3, 3) pixel homography of the road plane n . X = height from frame k-1 to frame k.

    ``R``, ``t`` [m]: x_k = R x_{k-1} + t (``recoverPose``'s convention, metric t).
    """
    return K @ (R + np.outer(t, normal) / height) @ np.linalg.inv(K)


def road_system(r0: NDArray[np.float64], r1: NDArray[np.float64], R: NDArray[np.float64],
                t_dir: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The linear equations A w = y of the plane-induced homography, two rows a match.

    Parameters
    ----------
    r0, r1 : (M, 3) rays (z = 1) of the matches in frame k-1 and frame k.
    R : (3, 3) rotation with x_k = R x_{k-1} + t (``recoverPose``'s R).
    t_dir : (3,) unit t of ``recoverPose`` (minus the camera displacement, in camera k).

    Returns
    -------
    A : (2M, 3), y : (2M,), a_z : (M,) the depth factor of R x_{k-1} (rows u then v interleaved).
    """
    a = r0 @ R.T
    b = t_dir
    u1, v1 = r1[:, 0], r1[:, 1]
    A = np.empty((2 * len(r0), 3))
    A[0::2] = (u1 * b[2] - b[0])[:, None] * r0
    A[1::2] = (v1 * b[2] - b[1])[:, None] * r0
    y = np.empty(2 * len(r0))
    y[0::2] = a[:, 0] - u1 * a[:, 2]
    y[1::2] = a[:, 1] - v1 * a[:, 2]
    return A, y, a[:, 2]


def fit_road(prev: NDArray, cur: NDArray, K: NDArray[np.float64], R: NDArray[np.float64],
             t_dir: NDArray[np.float64], height: float, normal: NDArray[np.float64] = DOWN,
             step: float | None = None) -> RoadFit | None:
    """Fit the road plane to the matches and return the metric step length.

    The step is fitted robustly on the prior normal (one parameter: the prior is
    the smoothed plane of the previous frames, far better determined than one
    frame's tilt); the free plane on the same inliers updates that prior.

    Parameters
    ----------
    prev, cur : (M, 2) matched pixels in frame k-1 and frame k [px] (all matches:
        the road corridor is selected here).
    K : (3, 3) intrinsics [px].
    R, t_dir : ``recoverPose``'s rotation and unit translation (x_k = R x_{k-1} + t).
    height : camera height above the road [m].
    normal : (3,) prior unit road normal in camera k-1.
    step : prior step length [m] to start from; None: the median of the per-match
        solutions.

    Returns
    -------
    The fit, or None when the corridor or the robust fit keeps fewer than
    :data:`MIN_ROAD_POINTS` matches.
    """
    normal = np.asarray(normal, dtype=np.float64)
    t_dir = np.asarray(t_dir, dtype=np.float64)
    r0, r1 = rays(prev, K), rays(cur, K)
    road = road_corridor(r0, normal, height)
    n_candidates = int(road.sum())
    if n_candidates < MIN_ROAD_POINTS:
        return None
    r0 = r0[road]
    A, y, a_z = road_system(r0, r1[road], R, t_dir)
    An = A @ normal  # the system on the prior normal: w = (step / height) normal
    if step is None:
        ok = np.abs(An[1::2]) > 1e-9  # v rows: they carry the forward motion
        if ok.sum() < MIN_ROAD_POINTS:
            return None
        step = height * float(np.median(y[1::2][ok] / An[1::2][ok]))
    f = 0.5 * (K[0, 0] + K[1, 1])
    lam = step / height
    rn = r0 @ normal
    weights = np.ones(n_candidates)
    for _ in range(IRLS_ITERATIONS):
        depth = np.repeat(a_z + lam * rn * t_dir[2], 2)  # z of the predicted point in frame k
        scale = f / np.where(np.abs(depth) > 1e-6, depth, 1e-6)  # algebraic -> pixel residuals
        res = ((An * lam - y) * scale).reshape(-1, 2)
        dist = np.hypot(res[:, 0], res[:, 1])
        sigma = max(1.4826 * float(np.median(dist)), MIN_SIGMA_PX)
        u = dist / (TUKEY_C * sigma)
        weights = np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)
        n_inliers = int(np.count_nonzero(weights))
        if n_inliers < MIN_ROAD_POINTS:
            return None
        sw = np.repeat(np.sqrt(weights), 2) * scale
        a = An * sw
        lam = float(a @ (y * sw)) / float(a @ a)
    step_sd = height * sigma / float(np.sqrt(a @ a))
    w, *_ = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)
    norm_w = float(np.linalg.norm(w))
    free = w / norm_w if norm_w > 0 and np.isfinite(norm_w) else None
    if free is not None and not within_tilt(free):
        free = None
    return RoadFit(step=height * lam, step_sd=step_sd, normal=free, n_candidates=n_candidates,
                   n_inliers=n_inliers, sigma_px=sigma)
