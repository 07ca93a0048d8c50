"""Motion estimation: conventions against synthetic ground truth, MSAC really in use, moments."""

import cv2
import numpy as np
import pytest

from vodrnn.geometry import make_pose, matrix_to_rotvec, rotvec_to_matrix
from vodrnn.vo.config import VOConfig
from vodrnn.vo.motion import estimate_motion, motion_moments, usac_params

K = np.array([[707.0912, 0.0, 601.8873], [0.0, 707.0912, 183.1104], [0.0, 0.0, 1.0]])


def project(points_cam: np.ndarray) -> np.ndarray:
    uv = points_cam @ K.T
    return uv[:, :2] / uv[:, 2:]


def synthetic_pair(xi_rel, t_rel, n=400, noise=0.0, seed=0):
    """Pixels of random 3-D points seen from camera k-1 (at the origin) and camera k.

    Camera k has pose T_rel = [R(xi_rel) | t_rel] in camera k-1 (DESIGN.md convention).
    """
    rng = np.random.default_rng(seed)
    X = np.c_[rng.uniform(-15, 15, n), rng.uniform(-3, 2, n), rng.uniform(5, 60, n)]
    T_rel = make_pose(rotvec_to_matrix(xi_rel), t_rel)
    T_inv = np.linalg.inv(T_rel)
    Xk = X @ T_inv[:3, :3].T + T_inv[:3, 3]
    p0, p1 = project(X), project(Xk)
    keep = (Xk[:, 2] > 1)
    p0 = p0[keep] + rng.normal(0, noise, p0[keep].shape)
    p1 = p1[keep] + rng.normal(0, noise, p1[keep].shape)
    return p0, p1, T_rel


@pytest.mark.parametrize("xi, t", [
    ([0.0, 0.02, 0.0], [0.1, 0.0, 1.0]),      # yaw left, driving forward
    ([0.01, -0.03, 0.005], [-0.3, 0.05, 0.9]),
    ([0.0, 0.0, 0.0], [0.0, 0.0, -1.0]),      # reversing
])
def test_rotation_and_direction_follow_design_convention(xi, t):
    p0, p1, T_rel = synthetic_pair(np.array(xi), np.array(t), noise=0.1)
    est = estimate_motion(p0, p1, K, usac_params(VOConfig()))
    assert est is not None
    assert np.allclose(matrix_to_rotvec(est.R_rel), xi, atol=5e-4)
    # displacement of camera k expressed in camera k: R_rel^T t_rel
    d_true = T_rel[:3, :3].T @ T_rel[:3, 3]
    d_true /= np.linalg.norm(d_true)
    assert np.degrees(np.arccos(np.clip(est.direction @ d_true, -1, 1))) < 1.0
    assert est.n_inliers > 0.9 * len(p0)


def test_outliers_are_rejected():
    p0, p1, _ = synthetic_pair(np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.0, 1.0]), noise=0.1)
    rng = np.random.default_rng(1)
    bad = rng.choice(len(p1), size=len(p1) // 4, replace=False)
    p1 = p1.copy()
    p1[bad] += rng.uniform(-40, 40, (len(bad), 2))
    est = estimate_motion(p0, p1, K, usac_params(VOConfig()))
    assert np.allclose(matrix_to_rotvec(est.R_rel), [0.0, 0.02, 0.0], atol=5e-4)
    assert est.inliers[bad].mean() < 0.05


def test_usac_params_select_msac_and_are_honoured():
    params = usac_params(VOConfig(ransac_threshold=0.7, seed=3))
    assert params.score == cv2.SCORE_METHOD_MSAC
    assert params.threshold == 0.7 and params.randomGeneratorState == 3
    # findEssentialMat must read the params object: an absurd threshold changes the inliers.
    p0, p1, _ = synthetic_pair(np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.0, 1.0]), noise=1.0)
    tight = usac_params(VOConfig(ransac_threshold=0.05))
    n_default = estimate_motion(p0, p1, K, params).n_inliers
    n_tight = estimate_motion(p0, p1, K, tight).n_inliers
    assert n_tight < 0.5 * n_default


def test_degenerate_input_gives_none():
    p = np.random.default_rng(0).uniform(0, 500, (3, 2))
    assert estimate_motion(p, p + 1, K, usac_params(VOConfig())) is None


def test_motion_moments_order_and_values():
    prev = np.zeros((4, 2))
    cur = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [10.0, -2.0]])
    m = motion_moments(prev, cur)
    du, dv = cur[:, 0], cur[:, 1]
    assert m[0] == pytest.approx(du.mean()) and m[1] == pytest.approx(dv.mean())
    assert m[2] == pytest.approx(du.var()) and m[3] == pytest.approx(dv.var())
    assert m[4] > 0 and m[5] < 0  # one large positive du, one negative dv
    assert m[6] == pytest.approx(np.sqrt((du ** 2).mean())) and m[7] == pytest.approx(np.sqrt((dv ** 2).mean()))
    assert np.array_equal(motion_moments(np.zeros((0, 2)), np.zeros((0, 2))), np.zeros(8))
    assert motion_moments(prev, prev + 1.0)[4] == 0.0  # zero variance: skewness 0


def test_score_method_is_read_by_find_essential_mat():
    p0, p1, _ = synthetic_pair(np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.0, 1.0]), noise=1.0)
    p1 = p1.copy()
    p1[::5] += 30.0  # outliers
    msac = usac_params(VOConfig())
    ransac = usac_params(VOConfig())
    ransac.score = cv2.SCORE_METHOD_RANSAC
    a, b = estimate_motion(p0, p1, K, msac), estimate_motion(p0, p1, K, ransac)
    again = estimate_motion(p0, p1, K, usac_params(VOConfig()))
    assert np.array_equal(a.R_rel, again.R_rel)          # deterministic given the seed
    assert not np.array_equal(a.R_rel, b.R_rel)          # the score changes the result
