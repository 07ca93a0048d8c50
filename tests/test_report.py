import json

import numpy as np
import pytest

from vodrnn.datasets.kitti import read_poses
from vodrnn.evaluation.report import PartResult, format_table, increment_errors_deg, write_report
from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses


def drifting(gt, gain):
    """A VO-like trajectory: true directions and lengths, rotation increments times ``gain``."""
    rel = relative_poses(gt)
    d = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    return integrate(gain * matrix_to_rotvec(rel[:, :3, :3]), d, np.linalg.norm(rel[:, :3, 3], axis=1), gt[0])


@pytest.fixture
def parts(shipped_poses_dir):
    out = []
    for seq in ("07", "10"):
        gt = read_poses(shipped_poses_dir / f"{seq}.txt")[-200:]
        out.append(PartResult(seq, np.arange(len(gt)), gt,
                              {"vo": drifting(gt, 1.03), "good": drifting(gt, 1.005), "bad": drifting(gt, 1.06)}))
    return out


def test_increment_errors_measure_the_gain(parts):
    p = parts[0]
    err = increment_errors_deg(p.gt, p.trajectories["vo"])
    true = np.degrees(np.linalg.norm(matrix_to_rotvec(relative_poses(p.gt)[:, :3, :3]), axis=1))
    assert np.allclose(err, 0.03 * true, atol=1e-6)


def test_report_files_and_verdicts(tmp_path, parts):
    results = write_report(tmp_path, parts, training={"epochs": 3}, config={"x": 1}, title="t")
    data = json.loads((tmp_path / "results.json").read_text())
    assert set(data["test_parts"]) == {"07", "10"}
    p07 = data["test_parts"]["07"]
    assert set(p07) == {"vo", "good", "bad", "distance_m", "frames"}
    assert p07["frames"] == 200
    assert p07["good"]["rmse_rot_deg"] < p07["vo"]["rmse_rot_deg"] < p07["bad"]["rmse_rot_deg"]
    assert data["summary"]["good"]["parts_rot_improved"] == 2
    assert data["summary"]["bad"]["mean_rot_reduction_percent"] < 0
    md = (tmp_path / "report.md").read_text()
    html = (tmp_path / "index.html").read_text()
    for name in ("07_trajectory.png", "10_increment_error.png", "07_translation_error.png"):
        assert (tmp_path / "figures" / name).stat().st_size > 1000
        assert f"figures/{name}" in md and f"figures/{name}" in html
    assert str(tmp_path) not in md + html  # relative paths only
    assert 'class="better"' in html and 'class="worse"' in html
    assert "good" in format_table(results)
