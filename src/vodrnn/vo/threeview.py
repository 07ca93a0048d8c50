"""Three-view consistency check of a pair's motion: frame k against the structure of pair (k-2, k-1).

Two views of a scene whose depth range is small against its distance leave the
rotation-translation (bas-relief) ambiguity: a turn traded for a sideways translation
moves the matches almost as well as the true motion, and the epipolar residuals of the
pair alone may favour the wrong side (at the end of a turn, the direction drifting
further off frame after frame).  A third view breaks the tie: the points of the
previous pair, triangulated with its accepted motion, fix the depths, and a
translation then moves a near point more than a far one, which a rotation cannot.

:func:`triangulate` builds that :class:`Structure` (in camera k-1, the previous step
being the unit of length), :func:`pose_from_structure` poses frame k against it
(PnP), and :func:`three_view_cost` scores a motion on the observations of all three
views, so that the pipeline keeps whichever of the two-view and the three-view answer
models them better.

Conventions (DESIGN.md): x_k = R x_{k-1} + t with R = R_rel^T and t = -s * direction
(direction: unit camera displacement in camera k, s the step length).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar
from scipy.spatial import cKDTree

from vodrnn.vo.motion import MotionEstimate, msac_cost, sampson_px

#: The reprojection error of a track in frame k is divided by this before it is scored beside the
#: pair's Sampson distances: besides the matching noise it carries the triangulation error of
#: the previous pair [1].
TRACK_NOISE = 2.0


@dataclass(frozen=True)
class Structure:
    """Points triangulated from the pair (k-2, k-1).

    Attributes
    ----------
    points : (N, 3) positions in camera k-1, in units of the step length of (k-2, k-1).
    pixels : (N, 2) float32 their positions in frame k-1 [px].
    """

    points: NDArray[np.float64]
    pixels: NDArray[np.float32]

    def __len__(self) -> int:
        return len(self.points)


def triangulate(prev: NDArray, cur: NDArray, K: NDArray[np.float64], R_rel: NDArray[np.float64],
                direction: NDArray[np.float64]) -> Structure:
    """Triangulate matches of frames k-2 (``prev``) and k-1 (``cur``) with their motion.

    Parameters
    ----------
    prev, cur : (M, 2) matched pixels [px].
    K : (3, 3) intrinsics [px].
    R_rel, direction : the pair's rotation (camera k-1 in camera k-2) and unit
        displacement direction (in camera k-1), as in :class:`~vodrnn.vo.motion.MotionEstimate`.

    Returns
    -------
    The points in front of both cameras (DLT, ``cv2.triangulatePoints``).
    """
    R, t = R_rel.T, -np.asarray(direction, dtype=np.float64)
    p0, p1 = np.asarray(prev, np.float64), np.asarray(cur, np.float64)
    X = cv2.triangulatePoints(K @ np.eye(3, 4), K @ np.c_[R, t], p0.T, p1.T)
    with np.errstate(divide="ignore", invalid="ignore"):
        X0 = (X[:3] / X[3]).T
    X1 = X0 @ R.T + t
    front = np.all(np.isfinite(X1), axis=1) & (X0[:, 2] > 0) & (X1[:, 2] > 0)
    return Structure(points=X1[front], pixels=np.ascontiguousarray(cur, dtype=np.float32)[front])


def associate(structure: Structure, prev: NDArray, cur: NDArray, radius_px: float
              ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The structure's points in frame k, through the matches of the pair (k-1, k).

    Features are detected afresh in every frame, so a point of the structure (tracked
    into frame k-1) and a match of the new pair (a corner detected in frame k-1) are the
    same image feature when they lie within ``radius_px`` of each other.  The point's
    position in frame k is that match's position moved by their offset in frame k-1: the
    image motion is the same across a pixel or so (a window of the tracker), so this
    costs no tracking of its own.

    Returns
    -------
    index : (P,) indices of the associated structure points;
    pixels : (P, 2) their positions in frame k [px].
    """
    p0 = np.asarray(prev, np.float64).reshape(-1, 2)
    if len(p0) == 0 or len(structure) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros((0, 2))
    dist, nearest = cKDTree(p0).query(structure.pixels, distance_upper_bound=radius_px)
    index = np.flatnonzero(np.isfinite(dist))
    j = nearest[index]
    return index, np.asarray(cur, np.float64)[j] + (structure.pixels[index] - p0[j])


def pose_from_structure(points: NDArray[np.float64], pixels: NDArray, K: NDArray[np.float64],
                        threshold_px: float) -> tuple[MotionEstimate, float] | None:
    """Relative motion of frame k from points of camera k-1 seen at ``pixels`` in frame k.

    RANSAC PnP (EPnP, OpenCV's fixed seed: deterministic) with reprojection threshold
    ``threshold_px``, then Levenberg-Marquardt on its inliers.

    Returns
    -------
    The estimate (its ``inliers`` refer to ``points``) and the step length in the unit
    of ``points``; None when PnP fails (fewer than 6 points, no consensus).
    """
    X = np.ascontiguousarray(points, dtype=np.float64)
    x = np.ascontiguousarray(pixels, dtype=np.float64)
    if len(X) < 6:
        return None
    ok, rvec, tvec, inl = cv2.solvePnPRansac(X, x, K, None, iterationsCount=200, reprojectionError=threshold_px,
                                             confidence=0.999, flags=cv2.SOLVEPNP_EPNP)
    if not ok or inl is None or len(inl) < 6:
        return None
    inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(X[inl], x[inl], K, None, rvec, tvec)
    t = tvec.ravel()
    step = float(np.linalg.norm(t))
    if not np.isfinite(step) or step == 0:
        return None
    inliers = np.zeros(len(X), dtype=bool)
    inliers[inl] = True
    return MotionEstimate(R_rel=cv2.Rodrigues(rvec)[0].T.copy(), direction=-t / step, inliers=inliers), step


def reprojection_px(points: NDArray[np.float64], pixels: NDArray, K: NDArray[np.float64],
                    R: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Image residuals (N, 2) [px] in frame k of ``points`` (camera k-1) moved by x_k = R x_k-1 + t.

    ``t`` is in the unit of ``points``; a point that lands behind camera k has residuals of 1e3 px.
    """
    Xk = points @ R.T + t
    uv = Xk @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        r = uv[:, :2] / uv[:, 2:] - np.asarray(pixels, np.float64)
    return np.where(Xk[:, 2:] > 0, r, 1e3)


def fit_step(points: NDArray[np.float64], pixels: NDArray, K: NDArray[np.float64], estimate: MotionEstimate,
             threshold_px: float) -> float:
    """The step length (unit of ``points``) that best moves the points onto ``pixels`` under the estimate.

    Minimises the Cauchy-robust sum of the squared reprojection errors (scale
    ``TRACK_NOISE * threshold_px``) over log(step) in [-3, 3] (Brent, bounded): a step
    between 1/20 and 20 times the previous one.
    """
    R = estimate.R_rel.T
    scale = TRACK_NOISE * threshold_px

    def cost(u):
        r = reprojection_px(points, pixels, K, R, -np.exp(u) * estimate.direction) / scale
        return float(np.sum(np.log1p(np.sum(r * r, axis=1))))

    return float(np.exp(minimize_scalar(cost, bounds=(-3.0, 3.0), method="bounded",
                                        options={"xatol": 1e-3}).x))


def three_view_cost(estimate: MotionEstimate, prev: NDArray, cur: NDArray, points: NDArray[np.float64],
                    pixels: NDArray, K: NDArray[np.float64], threshold_px: float) -> float:
    """MSAC cost [px^2] of a motion of pair (k-1, k) on the observations of the three views.

    The sum of the pair's MSAC cost (:func:`~vodrnn.vo.motion.msac_cost`, all
    matches ``prev`` -> ``cur``) and that of the tracks of the structure (``points`` in
    camera k-1, seen at ``pixels`` in frame k): their squared reprojection errors in frame
    k divided by ``TRACK_NOISE`` squared, each capped at ``threshold_px`` squared, at the
    step length that fits them best (:func:`fit_step`).
    """
    step = fit_step(points, pixels, K, estimate, threshold_px)
    r = reprojection_px(points, pixels, K, estimate.R_rel.T, -step * estimate.direction) / TRACK_NOISE
    tracks = np.minimum(np.sum(r * r, axis=1), threshold_px * threshold_px)
    return msac_cost(prev, cur, K, estimate, threshold_px) + float(np.sum(tracks))


def with_pair_inliers(estimate: MotionEstimate, prev: NDArray, cur: NDArray, K: NDArray[np.float64],
                      threshold_px: float) -> MotionEstimate:
    """The estimate with its inliers set to the pair's matches within ``threshold_px`` (Sampson) of it."""
    return MotionEstimate(R_rel=estimate.R_rel, direction=estimate.direction,
                          inliers=sampson_px(prev, cur, K, estimate) < threshold_px)
