"""The three-view check of the rotation (check 6a of the VO pipeline) and its geometry."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import load_nuisances, require_renderer
from vodrnn.geometry import make_pose, matrix_to_rotvec, relative_poses, rotation_angle, rotvec_to_matrix
from vodrnn.run.sources import SyntheticSource
from vodrnn.vo import pipeline
from vodrnn.vo.config import VOConfig, detector_preset
from vodrnn.vo.features import Correspondences
from vodrnn.vo.log import FrameStatus
from vodrnn.vo.motion import MotionEstimate, _sampson_signed, msac_cost
from vodrnn.vo.pipeline import MonocularVO
from vodrnn.vo.threeview import associate, pose_from_structure, three_view_cost, triangulate

CAL, _ = kitti_camera("00")
K = CAL.K
YAW = np.radians(-2.5)  # turn rate [rad/frame] about the camera y axis
STEP = 0.54             # step length [m/frame]


def scene(n_frames: int, depth: tuple[float, float], noise_px: float, seed: int):
    """Poses T_wc (camera 0 = world) of a car turning at a constant rate, and the points (world) in view
    of every frame with their noisy pixels in each."""
    rng = np.random.default_rng(seed)
    X = np.c_[rng.uniform(-30, 30, 1000), rng.uniform(-7, 1.5, 1000), rng.uniform(*depth, 1000)]
    poses, centre = [], np.zeros(3)
    for k in range(n_frames):
        poses.append(make_pose(rotvec_to_matrix(np.array([0.0, YAW * k, 0.0])), centre))
        centre = centre + rotvec_to_matrix(np.array([0.0, YAW * (k + 0.5), 0.0])) @ [0.0, 0.0, STEP]
    pixels = []
    for T in poses:
        T_cw = np.linalg.inv(T)
        uv = (X @ T_cw[:3, :3].T + T_cw[:3, 3]) @ K.T
        pixels.append(uv[:, :2] / uv[:, 2:] + rng.normal(0.0, noise_px, (len(X), 2)))
    seen = np.all([(p[:, 0] >= 0) & (p[:, 0] < 1241) & (p[:, 1] >= 0) & (p[:, 1] < 376) for p in pixels], axis=0)
    return np.array(poses), X[seen], [p[seen] for p in pixels]


def true_estimate(rel: np.ndarray, n: int) -> MotionEstimate:
    direction = rel[:3, :3].T @ rel[:3, 3]
    return MotionEstimate(R_rel=rel[:3, :3], direction=direction / np.linalg.norm(direction),
                          inliers=np.ones(n, dtype=bool))


def best_rotation_for(p0, p1, direction: np.ndarray, R_rel0: np.ndarray) -> MotionEstimate:
    """The two-view motion with its direction held at ``direction``: the rotation fitted to the matches."""
    fit = least_squares(lambda w: _sampson_signed(p0, p1, K, rotvec_to_matrix(w), -direction),
                        matrix_to_rotvec(R_rel0.T), loss="cauchy", f_scale=0.5, x_scale=1e-2)
    return MotionEstimate(R_rel=rotvec_to_matrix(fit.x).T, direction=direction, inliers=np.ones(len(p0), bool))


def angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    return float(np.degrees(rotation_angle(R_a.T @ R_b)))


def test_triangulated_structure_poses_the_third_frame():
    poses, X, pixels = scene(3, (5.0, 60.0), 0.0, seed=1)
    rel = relative_poses(poses)
    structure = triangulate(pixels[0], pixels[1], K, rel[0][:3, :3], true_estimate(rel[0], 1).direction)
    assert len(structure) == len(X)
    # the points in camera 1, in units of the first step
    T_cw1 = np.linalg.inv(poses[1])
    np.testing.assert_allclose(structure.points * STEP, X @ T_cw1[:3, :3].T + T_cw1[:3, 3], atol=1e-6)
    index, seen = associate(structure, pixels[1] + 0.3, pixels[2] + 0.3, radius_px=1.0)
    assert len(index) == len(X)
    # each point's motion is its own (float32 pixels), but for a chance neighbour within the radius
    assert np.mean(np.all(np.abs(seen - pixels[2][index]) < 1e-4, axis=1)) > 0.99
    posed, step = pose_from_structure(structure.points[index], seen, K, threshold_px=1.0)
    assert angle_deg(posed.R_rel, rel[1][:3, :3]) < 1e-6
    assert abs(step - 1.0) < 1e-6  # the steps are equal
    assert np.degrees(np.arccos(posed.direction @ true_estimate(rel[1], 1).direction)) < 1e-4
    far = associate(structure, pixels[1] + 1.5, pixels[2], radius_px=1.0)[0]
    assert len(far) < 0.02 * len(X)  # 1.5 px away: another feature, but for a chance neighbour


def ambiguous_turn():
    """A turn past a band of points 25-35 m away, 0.3 px of matching noise: the pair (2, 3) fits a motion
    whose direction is 10 deg off and whose rotation is 0.18 deg off better than it fits the true motion."""
    poses, X, pixels = scene(4, (25.0, 35.0), 0.3, seed=2)
    rel = relative_poses(poses)
    truth = true_estimate(rel[2], len(X))
    wrong = best_rotation_for(pixels[2], pixels[3], rotvec_to_matrix(np.radians([0.0, 10.0, 0.0])) @ truth.direction,
                              truth.R_rel)
    return rel, pixels, truth, wrong


def run_pairs(pixels, estimates, config: VOConfig, monkeypatch) -> list:
    """The VO on the pairs of ``pixels`` (tracked points of every frame), its two-view estimator giving
    ``estimates[k - 1]`` for the pair (k-1, k)."""
    vo = MonocularVO(CAL, config)
    frames = iter(range(len(pixels)))

    def process(image):
        k = next(frames)
        if k == 0:
            empty = np.zeros((0, 2), np.float32)
            return Correspondences(empty, empty, len(pixels[0]), 0.0, 0.0)
        return Correspondences(pixels[k - 1].astype(np.float32), pixels[k].astype(np.float32), len(pixels[k]),
                               0.0, 0.0)

    vo.tracker.process = process
    monkeypatch.setattr(pipeline, "estimate_motion", lambda *args: estimates[vo.n_frames - 2])
    blank = np.zeros((376, 1241), np.uint8)
    return [vo.step(blank) for _ in pixels][1:]


def test_the_three_view_check_corrects_a_pair_on_the_wrong_side_of_the_ambiguity(monkeypatch):
    rel, pixels, truth, wrong = ambiguous_turn()
    n = len(pixels[0])
    # the pair alone favours the wrong motion: a two-view estimator that minimises its cost picks it
    assert msac_cost(pixels[2], pixels[3], K, wrong, 0.5) < msac_cost(pixels[2], pixels[3], K, truth, 0.5)
    assert angle_deg(wrong.R_rel, truth.R_rel) > 0.15
    # the two pairs before it are measured right; check 6 stays silent (10 deg < 15 deg)
    estimates = [true_estimate(rel[0], n), true_estimate(rel[1], n), wrong]
    two_view = run_pairs(pixels, estimates, VOConfig(three_view_gate_deg=180.0), monkeypatch)
    three_view = run_pairs(pixels, estimates, VOConfig(), monkeypatch)
    assert [r.status for r in three_view] == [FrameStatus.OK] * 3
    assert angle_deg(rotvec_to_matrix(two_view[2].rotvec), truth.R_rel) > 0.15
    # (the depths of a 25-35 m band seen with 0.3 px of noise leave the three-view answer ~0.06 deg off)
    assert angle_deg(rotvec_to_matrix(three_view[2].rotvec), truth.R_rel) < 0.08
    # by the evidence of all three views, not by a prior
    structure = triangulate(pixels[1], pixels[2], K, rel[1][:3, :3], estimates[1].direction)
    index, seen = associate(structure, pixels[2], pixels[3], 1.0)
    cost = [three_view_cost(e, pixels[2], pixels[3], structure.points[index], seen, K, 0.5) for e in (truth, wrong)]
    assert cost[0] < cost[1]


def test_the_end_of_a_left_turn_in_synthetic_00_keeps_its_rotation():
    require_renderer()
    # Synthetic 00 (world seed 0) frames 1244-1247, the end of a left turn: two views favoured a
    # direction that drifted 6, 15, then 25 deg off, each step under check 6's 15 deg (0.18, 0.45,
    # 0.79 deg of rotation error; then a 0.47 deg fallback).
    source = SyntheticSource({"00": range(1238, 1250)}, 0, load_nuisances("default"))
    log = source.vo_job("00", range(0, 12), detector_preset("klt").to_dict()).run(None)
    rel = relative_poses(source.ground_truth("00"))
    error_deg = [angle_deg(g[:3, :3], rotvec_to_matrix(xi)) for g, xi in zip(rel, log.rotvec)]
    assert max(error_deg) < 0.2, np.round(error_deg, 3)
    assert np.all(log.status == FrameStatus.OK)
