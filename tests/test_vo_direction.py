"""A slow start must not lock a wrong translation sign in (check 6 of the VO pipeline)."""

from __future__ import annotations

import numpy as np

from vodrnn.datasets.synthetic import load_nuisances, require_renderer
from vodrnn.geometry import relative_poses
from vodrnn.run.sources import SyntheticSource
from vodrnn.vo.config import detector_preset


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
