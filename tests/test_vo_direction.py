"""A slow start must not lock a wrong translation sign in (check 6 of the VO pipeline)."""

from __future__ import annotations

import numpy as np

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import load_nuisances, require_renderer
from vodrnn.geometry import relative_poses, rotation_angle, rotvec_to_matrix
from vodrnn.run.sources import SyntheticSource
from vodrnn.vo.config import detector_preset
from vodrnn.vo import pipeline
from vodrnn.vo.log import FrameStatus
from vodrnn.vo.pipeline import MonocularVO


def test_a_sign_flip_after_a_slow_start_is_left_to_cheirality():
    require_renderer()
    # KITTI 07 starts at walking pace: with world seed 1 the first pair's cheirality picks the
    # backward sign; a direction check that refits every later pair to that prior drove the
    # whole stretch backwards (178 deg median direction error before the fix).
    source = SyntheticSource({"07": range(0, 40)}, 1, load_nuisances("default"))
    log = source.vo_job("07", range(0, 40), detector_preset("klt").to_dict()).run(None)
    rel = relative_poses(source.ground_truth("07"))
    steps = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    truth = steps / np.linalg.norm(steps, axis=1, keepdims=True)
    error_deg = np.degrees(np.arccos(np.clip(np.sum(truth * log.direction, axis=1), -1.0, 1.0)))
    assert np.median(error_deg) < 5.0
    assert np.mean(error_deg > 20.0) < 0.1


def test_a_wrong_first_pair_is_neither_kept_nor_a_prior():
    require_renderer()
    # 07 with world seed 0 opens on bare ground, one pole and a distant building: MSAC with
    # the sampler's seed 0 put the first pair 60 deg sideways (854 inliers against ~890 for the
    # true motion), and check 6 refitted the next 18 pairs to that prior (1.0-1.7 deg each).
    # Restarts where no prior exists keep the lower MSAC cost; a prior must be confirmed.
    source = SyntheticSource({"07": range(0, 23)}, 0, load_nuisances("default"))
    log = source.vo_job("07", range(0, 23), detector_preset("klt").to_dict()).run(None)
    rel = relative_poses(source.ground_truth("07"))
    error_deg = [np.degrees(rotation_angle(g[:3, :3].T @ rotvec_to_matrix(xi)))
                 for g, xi in zip(rel, log.rotvec)]
    assert max(error_deg) < 0.2



def test_a_near_pure_rotation_without_an_essential_matrix_keeps_the_rotation_fit(monkeypatch):
    # Distant scenery in a turn: 0.9 deg of rotation and 1 m of travel leave about 1 px of
    # parallax, where MSAC may find no essential matrix with the points in front (synthetic 10,
    # first pair, before corner houses): the pair is DEGENERATE with the pure-rotation fit, not
    # the previous increment (zero for a first pair, a 0.9 deg error).
    calibration, _ = kitti_camera("10")
    K = calibration.K
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(-150, 150, 600), rng.uniform(-20, 5, 600), rng.uniform(60, 400, 600)])
    R = rotvec_to_matrix(np.radians([0.0, 0.9, 0.0]))  # camera k-1 -> camera k rotation (R_rel)
    Xk = (X - [0.0, 0.0, 1.0]) @ R  # points in camera k
    prev, cur = ((K @ (P / P[:, 2:]).T).T[:, :2].astype(np.float32) for P in (X, Xk))
    vo = MonocularVO(calibration)
    monkeypatch.setattr(pipeline, "estimate_motion", lambda *args: None)
    status, rotvec, _, _ = vo._estimate(prev, cur)
    assert status == FrameStatus.DEGENERATE
    assert np.degrees(rotation_angle(rotvec_to_matrix(rotvec).T @ R)) < 0.05
