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
