"""Relative camera motion from correspondences: five-point essential matrix with MSAC.

The essential matrix comes from OpenCV's USAC framework with MSAC scoring
(:func:`usac_params`; note that OpenCV has no ``cv2.USAC_MSAC`` flag: MSAC is
selected through ``UsacParams.score = cv2.SCORE_METHOD_MSAC``), then
``cv2.recoverPose`` picks the decomposition that puts the points in front of
both cameras (cheirality check).

Conventions (DESIGN.md): ``recoverPose`` gives (R, t) with x_k = R x_{k-1} + t.
The rotation increment is R_rel = R^T (camera k in camera k-1) and the
translation direction of the camera displacement, in camera k, is -t / |t|.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from vodrnn.vo.config import VOConfig
from vodrnn.vo.log import MOMENT_NAMES


@dataclass(frozen=True)
class MotionEstimate:
    """Relative motion of frame k with respect to frame k-1.

    Attributes
    ----------
    R_rel : (3, 3) rotation of camera k in camera k-1.
    direction : (3,) unit direction of the camera displacement, in camera k.
    inliers : (M,) bool, the MSAC inliers.  (The cheirality check of ``recoverPose``
        only chooses among the four decompositions of E: it also drops distant
        points, whose triangulated depth is unreliable, and those are good matches.)
    """

    R_rel: NDArray[np.float64]
    direction: NDArray[np.float64]
    inliers: NDArray[np.bool_]

    @property
    def n_inliers(self) -> int:
        """Number of MSAC inliers."""
        return int(self.inliers.sum())


def usac_params(config: VOConfig) -> cv2.UsacParams:
    """USAC parameters: uniform sampling, MSAC score, inner local optimisation, seeded."""
    params = cv2.UsacParams()
    params.sampler = cv2.SAMPLING_UNIFORM
    params.score = cv2.SCORE_METHOD_MSAC
    params.loMethod = cv2.LOCAL_OPTIM_INNER_LO
    params.loIterations = 10
    params.loSampleSize = 14
    params.final_polisher = cv2.LSQ_POLISHER
    params.final_polisher_iterations = 3
    params.threshold = config.ransac_threshold
    params.confidence = config.ransac_confidence
    params.maxIterations = config.ransac_max_iters
    params.isParallel = False
    params.randomGeneratorState = config.seed
    return params


def estimate_motion(prev: NDArray, cur: NDArray, K: NDArray[np.float64],
                    params: cv2.UsacParams) -> MotionEstimate | None:
    """Estimate the relative motion from matched pixels of frames k-1 and k.

    Parameters
    ----------
    prev, cur : (M, 2) matched pixel positions in frame k-1 and frame k [px], M >= 5.
    K : (3, 3) camera intrinsics [px].
    params : from :func:`usac_params`.

    Returns
    -------
    The estimate, or None when no essential matrix is found (degenerate input).
    """
    p0 = np.ascontiguousarray(prev, dtype=np.float64).reshape(-1, 2)
    p1 = np.ascontiguousarray(cur, dtype=np.float64).reshape(-1, 2)
    if len(p0) < 5:
        return None
    try:
        E, mask = cv2.findEssentialMat(p0, p1, K, K, None, None, params)
    except cv2.error:
        return None
    if E is None or E.shape != (3, 3) or mask is None or not np.all(np.isfinite(E)):
        return None
    n_front, R, t, _ = cv2.recoverPose(E, p0, p1, K, mask=mask.copy())
    t = t.ravel()
    norm = np.linalg.norm(t)
    if n_front == 0 or norm == 0 or not np.isfinite(norm):
        return None
    return MotionEstimate(R_rel=R.T.copy(), direction=-t / norm, inliers=mask.ravel() > 0)


def bearings(points: NDArray, K: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit viewing rays (M, 3) in the camera frame of pixels (M, 2)."""
    rays = np.c_[np.asarray(points, dtype=np.float64), np.ones(len(points))] @ np.linalg.inv(K).T
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def rotation_only(prev: NDArray, cur: NDArray, K: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Best pure rotation between two views and the parallax it leaves unexplained.

    Fits the rotation that maps the rays of frame k-1 onto those of frame k
    (least squares, Kabsch) and measures the median distance [px] between the
    matches in frame k and the frame k-1 pixels moved by that rotation alone.
    That residual is the translation parallax: near zero for a camera that
    stands still or only turns, when the essential matrix is undetermined.

    Returns
    -------
    R_rel : (3, 3) rotation of camera k in camera k-1; parallax : median residual [px].
    """
    f0, f1 = bearings(prev, K), bearings(cur, K)
    R, _ = Rotation.align_vectors(f1, f0)  # f1 ~ R f0, i.e. x_k = R x_{k-1}
    R = R.as_matrix()
    moved = (f0 @ R.T) @ K.T
    residual = np.linalg.norm(moved[:, :2] / moved[:, 2:] - np.asarray(cur, dtype=np.float64), axis=1)
    return R.T, float(np.median(residual))


def _sampson_signed(p0: NDArray[np.float64], p1: NDArray[np.float64], K: NDArray[np.float64],
                    R: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed Sampson distance [px] of matches to F = K^-T [t]x R K^-1 (x_k = R x_{k-1} + t)."""
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    Kinv = np.linalg.inv(K)
    F = Kinv.T @ tx @ R @ Kinv
    x0, x1 = np.c_[p0, np.ones(len(p0))], np.c_[p1, np.ones(len(p1))]
    Fx0, Ftx1 = x0 @ F.T, x1 @ F
    den = Fx0[:, 0] ** 2 + Fx0[:, 1] ** 2 + Ftx1[:, 0] ** 2 + Ftx1[:, 1] ** 2
    return np.sum(x1 * Fx0, axis=1) / np.sqrt(np.maximum(den, 1e-300))


def sampson_px(prev: NDArray, cur: NDArray, K: NDArray[np.float64], estimate: MotionEstimate
               ) -> NDArray[np.float64]:
    """Sampson distance [px] of each match (M,) to the epipolar geometry of ``estimate``.

    The first-order distance of the match (in the joint 4-D space of both images) to
    the variety x_k^T F x_{k-1} = 0, F = K^-T [t]x R K^-1 with x_k = R x_{k-1} + t.
    """
    return np.abs(_sampson_signed(np.asarray(prev, np.float64), np.asarray(cur, np.float64), K,
                                  estimate.R_rel.T, -estimate.direction))


def msac_cost(prev: NDArray, cur: NDArray, K: NDArray[np.float64], estimate: MotionEstimate,
              threshold_px: float) -> float:
    """MSAC cost of ``estimate`` on all matches: the sum of min(d^2, threshold^2), d the Sampson distance [px^2]."""
    d = sampson_px(prev, cur, K, estimate)
    return float(np.sum(np.minimum(d * d, threshold_px * threshold_px)))


def refine_from_prior(prev: NDArray, cur: NDArray, K: NDArray[np.float64], R_rel0: NDArray[np.float64],
                      direction0: NDArray[np.float64], threshold_px: float) -> MotionEstimate:
    """Relative motion fitted to all matches by local optimisation from a motion prior.

    Where distant features dominate, MSAC can settle on the wrong side of the
    rotation-translation (bas-relief) ambiguity: a turn traded for a sideways
    translation that fits the distant cluster within the threshold and rejects the
    near features, which carry the translation.  Started from the prior (the
    previous increment ``R_rel0`` and direction ``direction0``, camera k), a robust
    least-squares fit of the Sampson distances (Cauchy loss, scale ``threshold_px``)
    of every match stays in the basin of the true motion.

    Returns
    -------
    The refined estimate; inliers are the matches within 2 ``threshold_px``.
    """
    p0, p1 = np.asarray(prev, np.float64), np.asarray(cur, np.float64)
    t0 = -np.asarray(direction0, dtype=np.float64)
    t0 = t0 / np.linalg.norm(t0)
    e1 = np.cross(t0, [0.0, 1.0, 0.0] if abs(t0[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(t0, e1)
    w0 = Rotation.from_matrix(R_rel0.T).as_rotvec()

    def unpack(x):
        t = t0 + x[3] * e1 + x[4] * e2
        return Rotation.from_rotvec(x[:3]).as_matrix(), t / np.linalg.norm(t)

    def residuals(x):
        return _sampson_signed(p0, p1, K, *unpack(x))

    fit = least_squares(residuals, np.r_[w0, 0.0, 0.0], loss="cauchy", f_scale=threshold_px, x_scale=1e-2)
    R, t = unpack(fit.x)
    return MotionEstimate(R_rel=R.T.copy(), direction=-t, inliers=np.abs(fit.fun) < 2 * threshold_px)


def rotation_explains_better(prev: NDArray, cur: NDArray, K: NDArray[np.float64], estimate: MotionEstimate,
                             R_rot: NDArray[np.float64]) -> bool:
    """Model selection (Torr's GRIC) between a pure rotation and the essential matrix.

    Both models are scored on the same matches (the estimate's inliers): the
    essential matrix (a 3-D variety in the 4-D space of a match, 5 parameters)
    by the Sampson distance, the pure rotation ``R_rot`` (the infinite homography,
    a 2-D variety, 3 parameters) by half the squared transfer error (noise in
    both images).  GRIC = sum of robust squared residuals / sigma^2 (capped at
    2 (4 - d)) + ln(4) d n + ln(4 n) k; the lower wins.  Sigma is the matching
    noise, estimated robustly from the essential matrix's residuals.  A short
    baseline whose parallax is still far above the noise keeps the essential
    matrix: a rotation fitted to it absorbs the translation and is biased.

    Returns
    -------
    True when the pure rotation is the better model of these matches.
    """
    p0, p1 = np.asarray(prev, np.float64)[estimate.inliers], np.asarray(cur, np.float64)[estimate.inliers]
    n = len(p0)
    e_E = sampson_px(p0, p1, K, estimate)
    moved = (bearings(p0, K) @ R_rot) @ K.T  # R_rot = R_rel is camera k in k-1: x_k = R_rel^T x_k-1
    e_R2 = 0.5 * np.sum((moved[:, :2] / moved[:, 2:] - p1) ** 2, axis=1)
    sigma2 = max(1.4826 * float(np.median(e_E)), 0.05) ** 2
    gric_E = np.sum(np.minimum(e_E ** 2 / sigma2, 2.0)) + np.log(4.0) * 3 * n + np.log(4.0 * n) * 5
    gric_R = np.sum(np.minimum(e_R2 / sigma2, 4.0)) + np.log(4.0) * 2 * n + np.log(4.0 * n) * 3
    return bool(gric_R < gric_E)


def motion_moments(prev: NDArray, cur: NDArray) -> NDArray[np.float64]:
    """The 8 moments of the pixel motion (du, dv) = cur - prev, in MOMENT_NAMES order.

    mean, variance (population), skewness (population, 0 when the variance is 0)
    and RMS of du and dv [px, px^2, 1, px]; all zero for no matches.
    """
    d = np.asarray(cur, dtype=np.float64) - np.asarray(prev, dtype=np.float64)
    out = np.zeros(len(MOMENT_NAMES))
    if len(d) == 0:
        return out
    mean = d.mean(axis=0)
    var = d.var(axis=0)
    m3 = ((d - mean) ** 3).mean(axis=0)
    skew = np.divide(m3, var ** 1.5, out=np.zeros(2), where=var > 1e-12)
    rms = np.sqrt((d ** 2).mean(axis=0))
    out[:] = [mean[0], mean[1], var[0], var[1], skew[0], skew[1], rms[0], rms[1]]
    return out
