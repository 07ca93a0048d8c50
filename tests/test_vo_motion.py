"""Motion estimation: conventions against synthetic ground truth, MSAC really in use, moments."""

import cv2
import numpy as np
import pytest

from vodrnn.geometry import make_pose, matrix_to_rotvec, rotvec_to_matrix
from vodrnn.vo.config import VOConfig
from vodrnn.vo.motion import (estimate_motion, motion_moments, refine_from_prior, rotation_explains_better,
                              rotation_only, sampson_px, usac_params)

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


def test_rotation_only_recovers_a_pure_rotation_and_measures_parallax():
    p0, p1, _ = synthetic_pair(np.array([0.01, -0.03, 0.005]), np.zeros(3))
    R_rel, parallax = rotation_only(p0, p1, K)
    assert np.allclose(matrix_to_rotvec(R_rel), [0.01, -0.03, 0.005], atol=1e-9)
    assert parallax < 1e-6
    p0, p1, _ = synthetic_pair(np.array([0.01, -0.03, 0.005]), np.array([0.0, 0.0, 1.0]))
    assert rotation_only(p0, p1, K)[1] > 3.0  # driving 1 m leaves parallax


def test_sampson_distance_is_zero_for_the_true_motion_and_grows_with_noise():
    p0, p1, T = synthetic_pair(np.array([0.0, 0.02, 0.0]), np.array([0.1, 0.0, 1.0]))
    est = estimate_motion(p0, p1, K, usac_params(VOConfig()))
    assert np.median(sampson_px(p0, p1, K, est)) < 1e-3
    q0, q1, _ = synthetic_pair(np.array([0.0, 0.02, 0.0]), np.array([0.1, 0.0, 1.0]), noise=0.5)
    assert 0.1 < np.median(sampson_px(q0, q1, K, est)) < 1.0


def test_model_selection_prefers_rotation_only_when_nothing_moves_the_points_but_the_turn():
    cfg = usac_params(VOConfig())
    # Turning on the spot (1 cm of translation): the rotation explains the matches at noise level.
    p0, p1, _ = synthetic_pair(np.array([0.0, 0.03, 0.0]), np.array([0.0, 0.0, 0.01]), noise=0.3)
    est = estimate_motion(p0, p1, K, cfg)
    assert rotation_explains_better(p0, p1, K, est, rotation_only(p0, p1, K)[0])
    # Driving 1 m with distant points (20-200 m): a few px of parallax, far above the 0.3 px noise;
    # the rotation-only fit absorbs part of the translation, the essential matrix is the model.
    rng = np.random.default_rng(3)
    X = np.c_[rng.uniform(-40, 40, 600), rng.uniform(-8, 1.5, 600), rng.uniform(20, 200, 600)]
    T_rel = make_pose(rotvec_to_matrix([0.0, 0.045, 0.0]), [0.15, 0.0, 1.0])
    T_inv = np.linalg.inv(T_rel)
    q0 = project(X) + rng.normal(0, 0.3, (600, 2))
    q1 = project(X @ T_inv[:3, :3].T + T_inv[:3, 3]) + rng.normal(0, 0.3, (600, 2))
    est = estimate_motion(q0, q1, K, cfg)
    assert not rotation_explains_better(q0, q1, K, est, rotation_only(q0, q1, K)[0])


def test_refit_from_a_prior_recovers_the_motion_from_a_wrong_start():
    xi, t = np.array([0.002, 0.05, 0.001]), np.array([0.1, 0.0, 0.5])
    p0, p1, T = synthetic_pair(xi, t, noise=0.3)
    wrong_dir = np.array([0.6, 0.0, 0.8])  # 37 deg off the true direction
    est = refine_from_prior(p0, p1, K, rotvec_to_matrix(xi + [0.0, 0.01, 0.0]), wrong_dir, 0.5)
    assert np.degrees(np.linalg.norm(matrix_to_rotvec(est.R_rel.T @ T[:3, :3]))) < 0.05
    true_dir = T[:3, :3].T @ t / np.linalg.norm(t)  # displacement seen in camera k
    assert np.degrees(np.arccos(est.direction @ true_dir)) < 2.0
    assert est.inliers.mean() > 0.9
