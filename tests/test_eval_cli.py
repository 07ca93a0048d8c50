"""``vodrnn eval``: bad output paths fail with one line before any work; the table has units."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vodrnn.cli import main
from vodrnn.datasets.kitti import read_poses, write_poses


@pytest.fixture
def pair(tmp_path, shipped_poses_dir):
    gt_dir, est_dir = tmp_path / "gt", tmp_path / "est"
    gt = read_poses(shipped_poses_dir / "04.txt")
    write_poses(gt_dir / "04.txt", gt)
    est = gt.copy()
    est[:, :3, 3] *= 1.02
    write_poses(est_dir / "04.txt", est)
    return ["eval", "--gt", str(gt_dir), "--est", str(est_dir)]


def test_table_has_units(pair, capsys):
    assert main(pair) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "alignment: none"
    for heading in ("t_rel [%]", "r_rel [deg/100m]", "ATE [m]", "RMSE_rot [deg]", "distance [m]"):
        assert heading in out[1]
    assert out[2].startswith("04") and out[3].startswith("mean") and out[3].split()[-1] == "271"


def test_an_estimate_up_to_scale_is_pointed_out_unless_aligned(tmp_path, pair, capsys):
    gt_dir = pair[2]
    est = read_poses(f"{gt_dir}/04.txt")
    small = tmp_path / "small"
    write_poses(small / "04.txt", est * np.array([1, 1, 1, 0.3, 1, 1, 1, 0.3, 1, 1, 1, 0.3, 1, 1, 1, 1]).reshape(4, 4))
    assert main(["eval", "--gt", gt_dir, "--est", str(small)]) == 0
    out = capsys.readouterr().out
    assert "warning: 04: the estimate's path is 0.30 times the ground truth's" in out and "--align scale" in out
    assert main(["eval", "--gt", gt_dir, "--est", str(small), "--align", "scale"]) == 0
    assert "warning" not in capsys.readouterr().out
    assert main(pair) == 0  # 2 % long: a metric VO's error, no warning
    assert "warning" not in capsys.readouterr().out
    from vodrnn.evaluation.metrics import scale_mismatch

    xyz = est[:, :3, 3]
    assert scale_mismatch(xyz, 0.3 * xyz) == pytest.approx(0.3)
    assert scale_mismatch(xyz[:5], 0.3 * xyz[:5]) is None  # 5 frames, a few metres: the ratio says nothing


def test_a_closed_stdout_is_no_crash(pair, tmp_path):
    """``vodrnn eval ... --json FILE >&-``: nothing to print to, the JSON file is still written."""
    out = tmp_path / "e.json"
    proc = subprocess.run(["bash", "-c", '"$0" -m vodrnn "$@" >&-', sys.executable, *pair, "--json", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr and json.loads(out.read_text())["sequences"]


def test_misnamed_trajectories_are_named_in_the_error(tmp_path, pair, capsys):
    est = tmp_path / "pred"
    for seq in ("00", "01", "02", "03"):
        write_poses(est / f"{seq}_pred.txt", read_poses(f"{pair[2]}/04.txt"))
    assert main(["eval", "--gt", pair[2], "--est", str(est)]) == 2
    _one_line_error(capsys, "pred: no trajectories (NN.txt or NN.tum); it holds 00_pred.txt, 01_pred.txt, "
                    "02_pred.txt and 1 more: name each trajectory after its sequence (00.txt or 00.tum)")
    write_poses(est / "04.txt", read_poses(f"{pair[2]}/04.txt"))  # beside them, one that is read
    assert main(["eval", "--gt", pair[2], "--est", str(est)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[2].startswith("04 ") and "note: not read from the estimate folder: 00_pred.txt, " \
        "01_pred.txt, 02_pred.txt, 03_pred.txt (a folder's trajectories are NN.txt or NN.tum" in out
    other = tmp_path / "short"  # 4.txt for 04.txt: was "GT/4.txt: not found", as if the ground truth lacked it
    write_poses(other / "4.txt", read_poses(f"{pair[2]}/04.txt"))
    assert main(["eval", "--gt", pair[2], "--est", str(other)]) == 2
    _one_line_error(capsys, f"4.txt: not found (the ground truth of {other / '4.txt'}); the estimate's name must be "
                    "the ground truth's (04.txt)")


def _one_line_error(capsys, *needles):
    captured = capsys.readouterr()
    assert captured.out == ""  # no table before the error
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    for needle in needles:
        assert needle in captured.err


def test_json_folder_is_an_error_before_the_table(pair, tmp_path, capsys):
    assert main(pair + ["--json", str(tmp_path)]) == 2
    _one_line_error(capsys, "vodrnn eval: error: --json", "is a folder")


def test_plots_file_is_an_error_before_the_table(pair, tmp_path, capsys):
    some_file = tmp_path / "gt" / "04.txt"
    assert main(pair + ["--plots", str(some_file)]) == 2
    _one_line_error(capsys, "--plots", "is a file")


@pytest.mark.parametrize("where", ["under_a_file", "proc"])
def test_unwritable_json_path_is_an_error_before_the_table(pair, tmp_path, capsys, where):
    # a file's "sub-folder" and /proc cannot be written to, even by root (chmod would not stop it)
    target = tmp_path / "gt" / "04.txt" / "r.json" if where == "under_a_file" else "/proc/vodrnn_r.json"
    assert main(pair + ["--json", str(target)]) == 2
    _one_line_error(capsys, "--json", "cannot be written")


def test_json_and_plots_in_new_folders(pair, tmp_path):
    json_path, plots = tmp_path / "new" / "r.json", tmp_path / "new" / "plots"
    assert main(pair + ["--json", str(json_path), "--plots", str(plots)]) == 0
    data = json.loads(json_path.read_text())
    assert data["alignment"] == "none" and set(data["sequences"]) == {"04"}
    assert data["sequences"]["04"]["t_rel_percent"] == pytest.approx(2.0, abs=0.05)
    assert data["mean"]["frames"] == 271 and isinstance(data["sequences"]["04"]["frames"], int)
    assert (plots / "04_trajectory.png").stat().st_size > 1000 and (plots / "04_segments.png").exists()


def test_bad_estimates_are_one_line_errors(pair, tmp_path, capsys):
    (tmp_path / "est" / "04.txt").write_text("1 2 3\n")
    assert main(pair) == 2
    _one_line_error(capsys, "04.txt:1: 3 columns")
    assert main(pair[:-1] + [str(tmp_path / "missing")]) == 2
    _one_line_error(capsys, "missing: not found")


def test_long_names_keep_the_columns_and_a_short_estimate_is_noted(tmp_path, shipped_poses_dir, capsys):
    gt = read_poses(shipped_poses_dir / "04.txt")
    write_poses(tmp_path / "gt.txt", gt)
    write_poses(tmp_path / "orb_slam2_04.txt", gt[:100])  # the first 100 of 271 frames
    assert main(["eval", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "orb_slam2_04.txt")]) == 0
    out = capsys.readouterr().out.splitlines()
    header, row, mean = out[1], out[2], out[3]
    assert row.startswith("orb_slam2_04 ") and len(row) == len(header) == len(mean)
    assert out[4].startswith("warning: orb_slam2_04: the estimate stops at frame 99 of the 271 ground-truth frames")


def test_json_and_plots_at_one_path_is_an_error_before_the_table(pair, tmp_path, capsys):
    same = str(tmp_path / "out.json")
    assert main(pair + ["--json", same, "--plots", same]) == 2
    _one_line_error(capsys, "--plots", "is the --json file")


def test_ground_truth_that_skips_frames_is_refused(tmp_path, shipped_poses_dir, capsys):
    gt = read_poses(shipped_poses_dir / "04.txt")
    write_poses(tmp_path / "gt.txt", gt[::5], frames=np.arange(0, len(gt), 5))  # frames 0, 5, 10, ...
    write_poses(tmp_path / "est.txt", gt[:50])
    assert main(["eval", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt")]) == 2
    _one_line_error(capsys, "gt.txt: needs a pose for every frame from 0", "jump to 5 where frame 1")


@pytest.mark.parametrize("align", ["scale", "scale_7dof", "7dof"])
def test_an_estimate_that_does_not_move_cannot_be_scaled(tmp_path, shipped_poses_dir, capsys, align):
    gt = read_poses(shipped_poses_dir / "04.txt")
    write_poses(tmp_path / "gt.txt", gt)
    write_poses(tmp_path / "est.txt", np.tile(np.eye(4), (100, 1, 1)))
    args = ["eval", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt")]
    assert main(args + ["--align", align]) == 2
    _one_line_error(capsys, f"{tmp_path / 'est.txt'}: alignment {align}: the estimate does not move")
    assert main(args + ["--align", "6dof"]) == 0  # a rotation and translation can still be fitted
    capsys.readouterr()
    assert main(args) == 0  # unaligned, the warning no longer suggests the scaling it would then refuse
    out = capsys.readouterr().out
    assert "the estimate does not move" in out and "--align scale" not in out


def test_pooled_row_and_notes_for_figures_a_sequence_lacks(tmp_path, shipped_poses_dir, capsys):
    gt = read_poses(shipped_poses_dir / "04.txt")
    for name, rows in (("04", slice(None)), ("05", slice(0, 40))):  # 05: 40 frames, under 100 m of path
        write_poses(tmp_path / "gt" / f"{name}.txt", gt)
        write_poses(tmp_path / "est" / f"{name}.txt", gt[rows])
    assert main(["eval", "--gt", str(tmp_path / "gt"), "--est", str(tmp_path / "est")]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[4].startswith("mean") and lines[5].startswith("all segs")
    assert lines[6].startswith("(mean: of the sequences' figures")
    assert "warning: 05: the estimate stops at frame 39 of the 271 ground-truth frames" in out
    assert "note: 05: no devkit segment" in out and "t_rel, r_rel undefined" in out
    assert "note: the mean of t_rel, r_rel is over 1 of the 2 sequences (without 05)" in out


def test_two_files_take_one_label(tmp_path, shipped_poses_dir, capsys):
    gt = read_poses(shipped_poses_dir / "04.txt")
    write_poses(tmp_path / "gt.txt", gt)
    write_poses(tmp_path / "est.txt", gt)
    args = ["eval", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt"), "--seqs"]
    assert main(args + ["04"]) == 0
    assert capsys.readouterr().out.splitlines()[2].startswith("04 ")
    assert main(args + ["04", "05"]) == 2
    _one_line_error(capsys, "--seqs 04 05: two pose files are one sequence")


def test_tum_estimates_are_dated_by_times_txt(tmp_path, shipped_poses_dir, capsys):
    """A TUM trajectory (every 3rd frame, as a keyframe file) gives the figures of the same poses
    in a 13-column file; without --times it is one clear line."""
    from scipy.spatial.transform import Rotation

    gt = read_poses(shipped_poses_dir / "04.txt")
    write_poses(tmp_path / "gt" / "04.txt", gt)
    stamps = 0.1037 * np.arange(len(gt))
    (tmp_path / "root" / "sequences" / "04").mkdir(parents=True)
    np.savetxt(tmp_path / "root" / "sequences" / "04" / "times.txt", stamps, fmt="%.6e")
    keep = np.arange(0, len(gt), 3)
    est = gt[keep].copy()
    est[:, :3, 3] *= 1.03
    q = Rotation.from_matrix(est[:, :3, :3]).as_quat()
    (tmp_path / "tum").mkdir()
    np.savetxt(tmp_path / "tum" / "04.tum", np.column_stack([stamps[keep], est[:, :3, 3], q]), fmt="%.9f")
    write_poses(tmp_path / "kitti" / "04.txt", est, frames=keep)
    outs = []
    for folder, extra in (("tum", ["--times", str(tmp_path / "root")]), ("kitti", [])):
        assert main(["eval", "--gt", str(tmp_path / "gt"), "--est", str(tmp_path / folder), *extra]) == 0
        outs.append(capsys.readouterr().out.splitlines()[2])
    assert outs[0] == outs[1] and outs[0].startswith("04 ")
    assert main(["eval", "--gt", str(tmp_path / "gt"), "--est", str(tmp_path / "tum")]) == 2
    _one_line_error(capsys, "04.tum: a TUM trajectory needs the sequence's times.txt", "--times ROOT")
    # one TUM file under another name: the error says how to name its sequence, and --seqs works
    (tmp_path / "tum" / "04.tum").rename(tmp_path / "kf.tum")
    one = ["eval", "--gt", str(tmp_path / "gt" / "04.txt"), "--est", str(tmp_path / "kf.tum"),
           "--times", str(tmp_path / "root")]
    assert main(one) == 2
    _one_line_error(capsys, "sequences/kf/times.txt: not found", "--seqs NN")
    assert main(one + ["--seqs", "04"]) == 0
    assert capsys.readouterr().out.splitlines()[2].split()[1:] == outs[0].split()[1:]
    # the same for TUM lines in a .txt file (ORB-SLAM's KeyFrameTrajectory.txt): was a bare "file not found"
    (tmp_path / "kf.tum").rename(tmp_path / "KeyFrameTrajectory.txt")
    assert main([*one[:4], str(tmp_path / "KeyFrameTrajectory.txt"), *one[5:]]) == 2
    _one_line_error(capsys, "sequences/KeyFrameTrajectory/times.txt: not found", "--seqs NN")
    (tmp_path / "root" / "sequences" / "KeyFrameTrajectory" / "times.txt").mkdir(parents=True)
    assert main([*one[:4], str(tmp_path / "KeyFrameTrajectory.txt"), *one[5:]]) == 2
    _one_line_error(capsys, "KeyFrameTrajectory/times.txt: a folder, not the sequence's times.txt")


@pytest.mark.parametrize("unbuffered", ["", "1"])
def test_a_reader_that_leaves_early_ends_the_table_quietly(pair, unbuffered):
    """``vodrnn eval ... | head -1``: the pipe closes before the table is written; no traceback,
    whether stdout is buffered (the table then fails at the last flush) or not."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if unbuffered:
        env["PYTHONUNBUFFERED"] = unbuffered
    proc = subprocess.Popen([sys.executable, "-m", "vodrnn", *pair], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    proc.stdout.close()  # the reader is gone before the child writes anything
    err = proc.stderr.read().decode()
    assert proc.wait() == 141 and err == ""


def test_trajectory_plot_breaks_its_curves_where_the_estimate_skips_a_stretch(tmp_path, shipped_poses_dir,
                                                                             monkeypatch):
    import matplotlib.axes

    gt = read_poses(shipped_poses_dir / "05.txt")[:300]
    kept = np.r_[0:100, 250:300]  # lost tracking for 150 frames: no chord across them
    write_poses(tmp_path / "05.txt", gt[kept], frames=kept)
    drawn = []
    plot = matplotlib.axes.Axes.plot
    monkeypatch.setattr(matplotlib.axes.Axes, "plot", lambda self, *a, **k: drawn.append(a) or plot(self, *a, **k))
    assert main(["eval", "--gt", str(shipped_poses_dir), "--est", str(tmp_path), "--plots", str(tmp_path / "p")]) == 0
    # the first four long curves: top view and height, of the ground truth and of the estimate
    curves = [a for a in drawn if len(a) >= 2 and np.ndim(a[0]) == 1 and len(a[0]) > 100][:4]
    assert len(curves) == 4
    for x, y, *_ in curves:
        assert np.count_nonzero(np.isnan(x)) == 1 and len(x) == len(kept) + 1  # one break, after frame 99
