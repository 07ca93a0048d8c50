"""The experiment end to end on a tiny synthetic KITTI, its caching, and its input checks."""

import json

import numpy as np
import pytest

from vodrnn.cli import main
from vodrnn.errors import InputError
from vodrnn.experiment import load_config, split_sequences
from vodrnn.run.sources import KittiSource
from vodrnn.splits import PAPER_SPLIT

TINY = """
name = "tiny"
split = "tiny_split.toml"
correctors = ["drnn", "affine"]
[training]
epochs = 5
[vo]
detector = "klt"
[demo]
seed = 3
nuisance = "default"
[[demo.stretch]]
trajectory = "07"
frames = [0, 40]
[[demo.stretch]]
trajectory = "10"
frames = [500, 530]
"""
TINY_SPLIT = """
[[train]]
sequence = "07"
stop = 0.6
[[test]]
sequence = "07"
start = 0.6
[[test]]
sequence = "10"
"""


def test_shipped_configurations_load():
    paper = load_config("paper")
    assert paper.split == PAPER_SPLIT
    assert paper.correctors[0] == "drnn" and paper.training.epochs == 1500
    assert split_sequences(paper.split) == ["00", "02", "04", "05", "06", "07", "08", "09", "10"]
    demo = load_config("demo")
    assert {s.trajectory for s in demo.demo.stretches} >= set(split_sequences(demo.split))


def test_bad_configurations(tmp_path):
    with pytest.raises(InputError, match="configuration not found"):
        load_config(tmp_path / "nope.toml")
    (tmp_path / "c.toml").write_text('correctors = ["drnn", "magic"]\n')
    with pytest.raises(InputError, match="unknown corrector"):
        load_config(tmp_path / "c.toml")


def test_missing_sequences_fail_before_any_work(tmp_path):
    (tmp_path / "sequences").mkdir()
    with pytest.raises(InputError) as info:
        KittiSource(tmp_path, split_sequences(PAPER_SPLIT))
    message = str(info.value)
    for seq in ("00", "04", "10"):
        assert f"sequences/{seq}" in message
    assert main(["experiment", "--dataset", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_demo_end_to_end_and_resume(tmp_path, capsys):
    (tmp_path / "tiny.toml").write_text(TINY)
    (tmp_path / "tiny_split.toml").write_text(TINY_SPLIT)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--config", str(tmp_path / "tiny.toml"), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "index.html" in printed and "drnn" in printed
    results = json.loads((out / "results.json").read_text())
    assert set(results["test_parts"]) == {"07", "10"}
    part = results["test_parts"]["10"]
    assert part["frames"] == 30 and set(part) >= {"vo", "drnn", "affine"}
    assert 0 < part["vo"]["rmse_rot_deg"] < 1 and 0 < part["vo"]["rmse_trans_m"] < 2  # 30 good frames
    for name in ("drnn", "affine"):  # trained on a handful of frames: any figure, but a real one
        assert 0 < part[name]["rmse_rot_deg"] < 180 and np.isfinite(part[name]["rmse_trans_m"])
    assert results["training"]["drnn"]["samples"] > 15
    assert (out / "figures" / "07_trajectory.png").is_file()
    assert "synthetic, along KITTI 10 frames 500-529" in (out / "report.md").read_text()  # what each part is
    html = (out / "index.html").read_text()
    assert "src='figures/10_errors.png'" in html and "src='/" not in html  # relative links

    stamp = (out / "logs" / "07.npz").stat().st_mtime_ns
    assert main(["demo", "--out", str(out), "--config", str(tmp_path / "tiny.toml"), "--workers", "1"]) == 0
    assert (out / "logs" / "07.npz").stat().st_mtime_ns == stamp  # the VO log was reused
    again = json.loads((out / "results.json").read_text())
    assert again["training"]["drnn"]["reused"] is True
    assert again["test_parts"] == results["test_parts"]
    assert not (out / "dataset").exists()  # streamed: no PNG written

    # the same frames written as PNGs and read back give the same VO logs and the same tables
    kept = tmp_path / "kept"
    assert main(["demo", "--out", str(kept), "--config", str(tmp_path / "tiny.toml"), "--workers", "1",
                 "--keep-dataset"]) == 0
    assert len(list((kept / "dataset" / "sequences" / "07" / "image_0").glob("*.png"))) == 40
    from vodrnn.vo.log import VOLog
    streamed, read_back = VOLog.load(out / "logs" / "07.npz"), VOLog.load(kept / "logs" / "07.npz")
    np.testing.assert_array_equal(streamed.rotvec, read_back.rotvec)
    np.testing.assert_array_equal(streamed.moments, read_back.moments)
    kept_parts = json.loads((kept / "results.json").read_text())["test_parts"]
    # The PNG dataset's ground truth went through text (1e-10 relative): the VO and the affine map
    # depend on it continuously; a 5-epoch LM fit does not (one accepted step more or less), so the
    # networks are not compared here.
    for name, part in results["test_parts"].items():
        for method in ("vo", "affine"):
            for key, value in part[method].items():
                if value is None:  # no value (NaN, e.g. t_rel of a part under 100 m): null in JSON
                    assert kept_parts[name][method][key] is None, key
                else:
                    assert kept_parts[name][method][key] == pytest.approx(value, rel=1e-5, abs=1e-9), key


def test_the_demo_renders_into_an_absolute_folder(tmp_path, monkeypatch):
    """A Ray worker on another node runs in its own working directory: a relative --out sent as it
    was made it write the dataset there (and the run then missed it)."""
    from pathlib import Path

    import vodrnn.demo as demo

    pytest.importorskip("moderngl")
    sent = {}
    monkeypatch.setattr(demo, "run_jobs", lambda worker, jobs, *args, **kwargs: sent.update(jobs))
    monkeypatch.chdir(tmp_path)
    assert demo.render_demo_dataset("kd", load_config("demo")) == tmp_path / "kd"
    assert sent and all(Path(job[0]) == tmp_path / "kd" for job in sent.values())


def test_a_source_without_follows_kitti_is_not_known_to_be_kittis():
    """A source written before follows_kitti joined the protocol: the run still reports (it crashed
    after all its work), without KITTI's attribution."""
    from types import SimpleNamespace

    from vodrnn.run.sources import follows_kitti

    assert follows_kitti(SimpleNamespace()) is False
    assert follows_kitti(SimpleNamespace(follows_kitti=lambda: True)) is True


def test_a_stretch_of_kittis_ground_truth_is_known_as_kittis():
    """The real snippet's poses are KITTI 06's first 51 frames: its report owes KITTI's attribution."""
    from vodrnn.datasets.synthetic.trajectories import is_kitti_ground_truth, load_kitti_trajectory

    T = load_kitti_trajectory("07")
    assert is_kitti_ground_truth("07", T) and is_kitti_ground_truth("07", T[:51])
    assert is_kitti_ground_truth("07", T[100:300])  # was: the whole sequence only
    moved = T[100:300].copy()
    moved[:, 0, 3] += 0.01
    assert not is_kitti_ground_truth("07", moved) and not is_kitti_ground_truth("06", T[:51])
