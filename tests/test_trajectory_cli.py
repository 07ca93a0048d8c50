"""Another VO's trajectories through the CLI: experiment --trajectories, train --est, correct --est."""

from __future__ import annotations

import calendar
import json
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vodrnn.cli import main
from vodrnn.datasets.kitti import read_pose_file, read_poses, write_poses
from vodrnn.datasets.trajectory_files import read_trajectory
from vodrnn.drnn.correctors import load_corrector
from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses
from vodrnn.run.train import progress_label
from vodrnn.trajectories import correct_trajectory

SPLIT = """name = "two"
[[train]]
sequence = "04"
[[train]]
sequence = "03"
stop = 0.6
[[test]]
sequence = "03"
start = 0.6
"""
#: a process that holds the run folder argv[1] until it is killed
HOLD_FOLDER = ("import sys, time\nfrom vodrnn.fileio import folder_lock\n"
               "with folder_lock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(120)\n")
YAW_BIAS = np.radians(0.02)  # rad a frame: the planted systematic error of the "other VO"


def _other_vo(gt: np.ndarray) -> np.ndarray:
    """A VO's trajectory of ground truth ``gt``: every rotation increment yawed by YAW_BIAS, exact steps."""
    rel = relative_poses(gt)
    xi = matrix_to_rotvec(rel[:, :3, :3]) + [0.0, YAW_BIAS, 0.0]
    steps = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    return integrate(xi, steps, np.linalg.norm(steps, axis=1), gt[0])


@pytest.fixture()
def run_inputs(tmp_path, shipped_poses_dir):
    gt_dir, est_dir = tmp_path / "gt", tmp_path / "est"
    for seq in ("03", "04"):
        gt = read_poses(shipped_poses_dir / f"{seq}.txt")
        write_poses(gt_dir / f"{seq}.txt", gt)
        write_poses(est_dir / f"{seq}.txt", _other_vo(gt))
    (tmp_path / "two.toml").write_text(SPLIT)
    (tmp_path / "cfg.toml").write_text('name = "traj"\nsplit = "two.toml"\ncorrectors = ["drnn", "affine"]\n'
                                       "[training]\nepochs = 3\n")
    return tmp_path, gt_dir, est_dir


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    return lines[0]


def test_experiment_on_trajectories_skips_moment_correctors_and_removes_a_planted_bias(run_inputs, capsys):
    tmp, gt_dir, est_dir = run_inputs
    out = tmp / "run"
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir),
                 "--config", str(tmp / "cfg.toml"), "--out", str(out), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert "corrector drnn reads the feature moments" in captured.err and "skipped" in captured.err
    results = json.loads((out / "results.json").read_text())
    part = results["test_parts"]["03"]
    assert "drnn" not in part
    assert part["affine"]["rmse_rot_deg"] < 0.1 * part["vo"]["rmse_rot_deg"]  # the bias is systematic
    assert (out / "index.html").is_file() and (out / "report.md").is_file()
    report = (out / "report.md").read_text()
    assert "drnn" in report  # the report lists it as skipped
    assert "VO detector" not in report and "VO scale: the step lengths of the input trajectories" in report  # none of ours ran
    # provenance: both inputs by path (relative to the report) and digest, the data's licence, the times
    assert "Source: the trajectories of another VO in ../est against the ground truth in ../gt (" in report
    inputs = results["config"]["run"]["inputs"]["03"]
    gt03 = np.ascontiguousarray(read_poses(gt_dir / "03.txt"))
    import hashlib
    assert inputs["ground_truth_sha256"] == hashlib.sha256(gt03.tobytes()).hexdigest()
    assert inputs["input"]["trajectory"] == hashlib.sha256((est_dir / "03.txt").read_bytes()).hexdigest()
    assert "Data: KITTI odometry ground truth: A. Geiger" in report and "CC BY-NC-SA 3.0" in report
    run = results["config"]["run"]
    assert f"run started {run['started']}, reported {run['reported']} (UTC)" in report
    assert (out / "results.json").stat().st_mtime >= calendar.timegm(time.strptime(run["reported"],
                                                                                   "%Y-%m-%dT%H:%M:%SZ"))
    training = report.split("## Training")[1].split("## ")[0]
    assert "Training parts: 04 0-100 %, 03 0-60 % of each sequence's frames." in training
    assert "| affine | " in training and "trained (" in training and "reused (" not in training
    # a rerun reuses the logs made from the trajectories
    stamp = (out / "logs" / "03.npz").stat().st_mtime_ns
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir),
                 "--config", str(tmp / "cfg.toml"), "--out", str(out), "--workers", "1"]) == 0
    assert (out / "logs" / "03.npz").stat().st_mtime_ns == stamp
    err = capsys.readouterr().err  # the rerun says what it reused
    assert f"vodrnn experiment: trajectory logs of 03, 04 reused from {out / 'logs'} (the same inputs" in err
    assert f"vodrnn experiment: model affine reused from {out / 'models'} (trained on the same rows" in err
    assert "| affine | " in (out / "report.md").read_text().split("## Training")[1].split("## ")[0]
    assert "reused (trained by an earlier run)" in (out / "report.md").read_text()
    # trajectories corrected by a model (vodrnn correct --runs) go when that model is trained again
    assert main(["correct", "--runs", str(out), "--model", str(out / "models" / "affine.npz")]) == 0
    assert (out / "affine_poses" / "03.txt").is_file()
    (out / "models" / "affine.npz").unlink()
    capsys.readouterr()
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir),
                 "--config", str(tmp / "cfg.toml"), "--out", str(out), "--workers", "1"]) == 0
    assert not (out / "affine_poses").exists()
    assert "affine_poses/ removed: corrected by the affine model that this training replaces" in capsys.readouterr().err
    # another VO's changed trajectory is read again, and the notice says only that (no VO option of ours)
    poses = read_poses(est_dir / "03.txt")
    poses[5:, :3, 3] += [0.0, 0.0, 0.01]
    write_poses(est_dir / "03.txt", poses)
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir),
                 "--config", str(tmp / "cfg.toml"), "--out", str(out), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    (line,) = [line for line in err.splitlines() if "03.npz" in line]
    assert "made with source.trajectory" in line and line.endswith("; reading the trajectory of 03 again")
    assert "vo." not in line and "running the VO" not in err and "read 03" in err and "vo 03" not in err


def test_a_trajectory_up_to_scale_is_pointed_out(run_inputs):
    from vodrnn.run.trajectory_source import TrajectorySource

    tmp, gt_dir, est_dir = run_inputs
    assert TrajectorySource(est_dir, gt_dir).warnings == ()
    poses = read_poses(est_dir / "03.txt")
    poses[:, :3, 3] *= 3.0
    write_poses(est_dir / "03.txt", poses)
    (line,) = TrajectorySource(est_dir, gt_dir).warnings
    assert line.startswith(f"warning: {est_dir.resolve() / '03.txt'}: its path is 3.00 times the ground truth's")
    poses = read_poses(est_dir / "04.txt")
    poses[:, :3, 3] *= 0.25
    write_poses(est_dir / "04.txt", poses)
    (line,) = TrajectorySource(est_dir, gt_dir).warnings  # one line for all of them (nine were nine)
    assert line.startswith(f"warning: {est_dir.resolve() / '03.txt'} (3.00), {est_dir.resolve() / '04.txt'} (0.25): "
                           "their paths are these times the ground truth's")


def test_train_and_correct_one_step_each(run_inputs, capsys):
    tmp, gt_dir, est_dir = run_inputs
    model = tmp / "affine.npz"
    assert main(["train", "--est", str(est_dir), "--gt", str(gt_dir), "--split", str(tmp / "two.toml"),
                 "--corrector", "affine", "--epochs", "7", "--seed", "3", "--model", str(model)]) == 2
    assert "--epochs and --seed: corrector 'affine' has no such option" in _error_line(capsys)
    assert not model.exists()
    assert main(["train", "--est", str(est_dir), "--gt", str(gt_dir), "--split", str(tmp / "two.toml"),
                 "--corrector", "affine", "--model", str(model)]) == 0
    corrector = load_corrector(model)
    assert corrector.coef_[-1, 1] == pytest.approx(-YAW_BIAS, rel=0.05)  # the learnt offset undoes the bias
    # a 13-column trajectory that starts late keeps its frame numbers
    est = read_poses(est_dir / "03.txt")
    late = tmp / "late"
    late.mkdir()
    (late / "03.txt").write_text("".join(f"{k} " + " ".join(f"{v:.9e}" for v in est[k, :3].ravel()) + "\n"
                                         for k in range(100, 400)))
    assert main(["correct", "--est", str(late), "--model", str(model), "--out", str(tmp / "fixed"),
                 "--gt", str(gt_dir)]) == 0
    written = read_pose_file(tmp / "fixed" / "03.txt")
    np.testing.assert_array_equal(written.frames, np.arange(100, 400))
    gt = read_poses(gt_dir / "03.txt")
    expected = correct_trajectory(est[100:400], corrector, gt[100])
    np.testing.assert_allclose(written.poses, expected, atol=1e-8)
    np.testing.assert_allclose(np.diff(written.poses[:, :3, 3], axis=0), np.diff(gt[100:400, :3, 3], axis=0),
                               atol=0.05)  # the bias removed, the trajectory follows the ground truth

    # keyframes (every third frame, as a TUM file dated by times.txt): corrected at their own frames
    keys = tmp / "keys"
    keys.mkdir()
    frames = np.arange(100, 400, 3)
    times_dir = tmp / "root" / "sequences" / "03"
    times_dir.mkdir(parents=True)
    (times_dir / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(len(gt))))
    q = Rotation.from_matrix(est[frames, :3, :3]).as_quat()
    (keys / "03.tum").write_text("".join(f"{0.1 * k:.6f} " + " ".join(f"{v:.9f}" for v in (*est[k, :3, 3], *qk)) + "\n"
                                         for k, qk in zip(frames, q)))
    assert main(["correct", "--est", str(keys), "--model", str(model), "--out", str(tmp / "fixed_keys"),
                 "--gt", str(gt_dir), "--times", str(tmp / "root")]) == 0
    assert sorted(p.name for p in (tmp / "fixed_keys").iterdir()) == ["03.tum", "vodrnn_correct.json"]
    written = read_trajectory(tmp / "fixed_keys" / "03.tum", times_dir / "times.txt")  # TUM in, TUM out
    np.testing.assert_array_equal(written.frames, frames)
    assert [float(line.split()[0]) for line in (tmp / "fixed_keys" / "03.tum").read_text().splitlines()] == \
        [float(line.split()[0]) for line in (keys / "03.tum").read_text().splitlines()]  # the input's own stamps
    assert main(["correct", "--est", str(keys), "--model", str(model), "--out", str(tmp / "fixed"),
                 "--gt", str(gt_dir), "--times", str(tmp / "root")]) == 0  # the same sequences again: fine
    assert not (tmp / "fixed" / "03.txt").exists() and (tmp / "fixed" / "03.tum").is_file()  # one of them
    assert json.loads((tmp / "fixed" / "vodrnn_correct.json").read_text())["sequences"] == ["03"]
    # the VO's own files are never replaced: not in place, nor in a folder vodrnn correct did not write
    before = (keys / "03.tum").read_text()
    assert main(["correct", "--est", str(keys), "--model", str(model), "--out", str(keys),
                 "--gt", str(gt_dir), "--times", str(tmp / "root")]) == 2
    assert "keys: is the --est folder" in _error_line(capsys)
    own = tmp / "own"
    own.mkdir()
    (own / "03.txt").write_text("my notes\n")
    assert main(["correct", "--est", str(keys), "--model", str(model), "--out", str(own),
                 "--gt", str(gt_dir), "--times", str(tmp / "root")]) == 2
    assert "own: holds 03.txt but no vodrnn_correct.json, the record vodrnn correct leaves" in _error_line(capsys)
    assert (keys / "03.tum").read_text() == before and (own / "03.txt").read_text() == "my notes\n"
    assert sorted(p.name for p in keys.iterdir()) == ["03.tum"] and sorted(p.name for p in own.iterdir()) == ["03.txt"]
    (tmp / "fixed" / "07.txt").write_text("")  # an earlier run's sequence this one does not write
    assert main(["correct", "--est", str(keys), "--model", str(model), "--out", str(tmp / "fixed"),
                 "--gt", str(gt_dir), "--times", str(tmp / "root")]) == 2
    assert "fixed: holds 07.txt of an earlier run" in _error_line(capsys)
    (tmp / "fixed" / "07.txt").rename(tmp / "fixed" / "07.tum")  # named as it is
    assert main(["correct", "--est", str(keys), "--model", str(model), "--out", str(tmp / "fixed"),
                 "--gt", str(gt_dir), "--times", str(tmp / "root")]) == 2
    assert "fixed: holds 07.tum of an earlier run" in _error_line(capsys)
    vo = gt[100] @ np.linalg.inv(est[100]) @ est[frames]  # the VO's keyframes from the same start
    drift_vo = np.linalg.norm(vo[:, :3, 3] - gt[frames, :3, 3], axis=1)
    drift = np.linalg.norm(written.poses[:, :3, 3] - gt[frames, :3, 3], axis=1)
    assert drift[-1] < 0.1 * drift_vo[-1]  # the planted bias is removed on the keyframes too


def test_a_full_disk_is_one_line_and_the_record_says_the_folder_is_incomplete(run_inputs, capsys, monkeypatch):
    import errno

    import vodrnn.trajectories

    tmp, gt_dir, est_dir = run_inputs
    model, out = tmp / "affine.npz", tmp / "fixed"
    assert main(["train", "--est", str(est_dir), "--gt", str(gt_dir), "--split", str(tmp / "two.toml"),
                 "--corrector", "affine", "--model", str(model)]) == 0
    write = vodrnn.trajectories.write_poses

    def full_after_one(path, *args):
        if path.name == "04.txt":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        write(path, *args)

    monkeypatch.setattr(vodrnn.trajectories, "write_poses", full_after_one)
    assert main(["correct", "--est", str(est_dir), "--model", str(model), "--out", str(out)]) == 1
    assert _error_line(capsys).startswith("vodrnn correct: error: [Errno 28] No space left on device: ")
    record = json.loads((out / "vodrnn_correct.json").read_text())
    assert record["complete"] is False and (out / "03.txt").is_file() and not (out / "04.txt").exists()
    monkeypatch.setattr(vodrnn.trajectories, "write_poses", write)
    assert main(["correct", "--est", str(est_dir), "--model", str(model), "--out", str(out)]) == 0  # finishes it
    assert json.loads((out / "vodrnn_correct.json").read_text())["complete"] is True
    assert (out / "04.txt").is_file()


def test_correct_refuses_a_moment_model_and_bad_trajectories(run_inputs, capsys, tmp_path):
    tmp, gt_dir, est_dir = run_inputs
    from vodrnn.drnn.correctors import make_corrector

    rng = np.random.default_rng(0)
    drnn = make_corrector("drnn", epochs=1).fit(rng.normal(size=(40, 11)), rng.normal(size=(40, 3)))
    drnn.save(tmp / "drnn.npz")
    assert main(["correct", "--est", str(est_dir), "--model", str(tmp / "drnn.npz"), "--out", str(tmp / "o")]) == 2
    line = _error_line(capsys)
    assert "drnn.npz: corrector 'drnn' needs the VO's feature-motion moments" in line
    assert not (tmp / "o").exists()  # nothing half-written

    bad = tmp / "bad"
    bad.mkdir()
    lines = (est_dir / "03.txt").read_text().splitlines()
    lines[7] = lines[7].replace(lines[7].split()[3], "nan", 1)
    (bad / "03.txt").write_text("\n".join(lines) + "\n")
    (bad / "04.txt").write_text((est_dir / "04.txt").read_text())
    assert main(["experiment", "--trajectories", str(bad), "--gt", str(gt_dir), "--config", str(tmp / "cfg.toml"),
                 "--out", str(tmp / "r2")]) == 2
    line = _error_line(capsys)
    assert "03.txt:8" in line and "finite" in line

    (bad / "03.txt").write_text("\n".join((est_dir / "03.txt").read_text().splitlines()[:500]) + "\n")
    assert main(["experiment", "--trajectories", str(bad), "--gt", str(gt_dir), "--config", str(tmp / "cfg.toml"),
                 "--out", str(tmp / "r2")]) == 2
    assert "03.txt: no pose for frame(s) 500" in _error_line(capsys)

    (bad / "03.txt").unlink()
    assert main(["experiment", "--trajectories", str(bad), "--gt", str(gt_dir), "--config", str(tmp / "cfg.toml"),
                 "--out", str(tmp / "r2")]) == 2
    assert "trajectory of sequence 03 not found" in _error_line(capsys)
    assert main(["experiment", "--dataset", str(tmp), "--gt", str(gt_dir), "--out", str(tmp / "r3")]) == 2
    assert "--gt goes with --trajectories" in _error_line(capsys)
    assert main(["experiment", "--trajectories", str(bad), "--out", str(tmp / "r4")]) == 2
    assert "--trajectories needs --gt GT_DIR" in _error_line(capsys)
    (tmp / "moments.toml").write_text('name = "m"\nsplit = "two.toml"\ncorrectors = ["drnn", "drnn_robust"]\n')
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir), "--config",
                 str(tmp / "moments.toml"), "--out", str(tmp / "r4")]) == 2
    assert "every corrector (drnn, drnn_robust) reads the feature moments" in _error_line(capsys)
    assert not any((tmp / r).exists() for r in ("r2", "r3", "r4"))


def test_tum_trajectories_dated_by_times_txt(run_inputs, capsys):
    tmp, gt_dir, est_dir = run_inputs
    times_root = tmp / "kitti"
    tum = tmp / "tum"
    tum.mkdir()
    for seq in ("03", "04"):
        poses = read_poses(est_dir / f"{seq}.txt")
        stamps = 0.1037 * np.arange(len(poses))
        (times_root / "sequences" / seq).mkdir(parents=True)
        (times_root / "sequences" / seq / "times.txt").write_text("".join(f"{t:.6e}\n" for t in stamps))
        q = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
        (tum / f"{seq}.tum").write_text("".join(
            f"{t + 0.003:.6f} {p[0, 3]:.9f} {p[1, 3]:.9f} {p[2, 3]:.9f} {a:.9f} {b:.9f} {c:.9f} {d:.9f}\n"
            for t, p, (a, b, c, d) in zip(stamps, poses, q)))
    model = tmp / "m.npz"
    assert main(["train", "--est", str(tum), "--times", str(times_root), "--gt", str(gt_dir),
                 "--split", str(tmp / "two.toml"), "--corrector", "affine", "--model", str(model)]) == 0
    assert load_corrector(model).coef_[-1, 1] == pytest.approx(-YAW_BIAS, rel=0.05)
    assert main(["train", "--est", str(tum), "--gt", str(gt_dir), "--split", str(tmp / "two.toml"),
                 "--corrector", "affine", "--model", str(model)]) == 2
    assert "times" in _error_line(capsys)


def test_a_run_folder_in_use_by_another_run_is_refused_untouched(run_inputs, capsys):
    tmp, gt_dir, est_dir = run_inputs
    out = tmp / "busy"
    holder = subprocess.Popen([sys.executable, "-c", HOLD_FOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir),
                     "--config", str(tmp / "cfg.toml"), "--out", str(out), "--workers", "1"]) == 2
        line = _error_line(capsys)
        assert f"in use by another vodrnn run (pid {holder.pid} on " in line
        assert sorted(p.name for p in out.iterdir()) == [".vodrnn.lock"]  # no log, model or report
        assert main(["train", "--runs", str(out), "--gt", str(gt_dir), "--split", str(tmp / "two.toml"),
                     "--corrector", "affine", "--model", str(tmp / "m.npz")]) == 2  # it would read the logs
        assert f"in use by another vodrnn run (pid {holder.pid} on " in _error_line(capsys)
        # a model, to get past its check: correct --runs is refused for the lock, not for the missing logs
        from vodrnn.drnn.correctors import make_corrector

        make_corrector("affine").fit(np.zeros((20, 3)), np.zeros((20, 3))).save(tmp / "a.npz")
        assert main(["correct", "--runs", str(out), "--model", str(tmp / "a.npz")]) == 2
        assert f"in use by another vodrnn run (pid {holder.pid} on " in _error_line(capsys)
    finally:
        holder.kill()
        holder.wait()
    # the system released the killed holder's lock: the same command now runs
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir),
                 "--config", str(tmp / "cfg.toml"), "--out", str(out), "--workers", "1"]) == 0
    assert (out / "results.json").is_file() and not (out / ".vodrnn.lock").exists()
    # a run refused under the lock (no cluster at that address) leaves no folder behind
    refused = tmp / "refused"
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir), "--config",
                 str(tmp / "cfg.toml"), "--out", str(refused), "--cluster", "ray=127.0.0.1:1"]) == 2
    assert "cannot reach the Ray cluster at 127.0.0.1:1" in _error_line(capsys)
    assert not refused.exists()


def test_a_model_trained_again_says_which_option_or_that_the_rows_changed(run_inputs, capsys):
    tmp, gt_dir, est_dir = run_inputs
    out = tmp / "run"

    def experiment(epochs, stop):
        (tmp / "two.toml").write_text(SPLIT.replace("stop = 0.6", f"stop = {stop}"))
        (tmp / "c.toml").write_text(f'name = "c"\nsplit = "two.toml"\ncorrectors = ["drnn3"]\n'
                                    f"[training]\nepochs = {epochs}\n")
        assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir), "--config",
                     str(tmp / "c.toml"), "--out", str(out), "--workers", "1"]) == 0
        return capsys.readouterr().err

    # a validated network's progress counts its folds' epochs (2 folds x 3) before the fit's, and says so
    assert "train drnn3 (validation folds, then the fit): started, 9 epochs" in experiment(3, 0.6)
    params = load_corrector(out / "models" / "drnn3.npz").get_params()
    assert progress_label("drnn3", params, np.zeros(5, dtype=np.int64)) == "drnn3"  # one part: no fold held out
    assert "drnn3.npz: trained with epochs 3 -> 4; training drnn3 again" in experiment(4, 0.6)
    assert "drnn3.npz: trained on other training rows; training drnn3 again" in experiment(4, 0.5)


def test_the_report_counts_the_frames_that_the_other_vo_did_not_update(run_inputs):
    tmp, gt_dir, est_dir = run_inputs
    est = read_poses(est_dir / "03.txt")
    held = [500, 510, 520, 530, 540]  # inside the test part (frames 480-800): the VO kept the previous pose
    for k in held:
        est[k] = est[k - 1]
    write_poses(est_dir / "03.txt", est)
    out = tmp / "run"
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir),
                 "--config", str(tmp / "cfg.toml"), "--out", str(out), "--workers", "1"]) == 0
    part = json.loads((out / "results.json").read_text())["test_parts"]["03"]
    assert part["uncorrected"] == len(held)
    assert "left to the VO" in (out / "report.md").read_text()


def test_outputs_never_overwrite_the_inputs(run_inputs, capsys):
    tmp, gt_dir, est_dir = run_inputs
    kept = (est_dir / "04.txt").read_bytes()
    # were: exit 0 with the trajectory replaced by the JSON figures, or by the model's zip archive
    assert main(["eval", "--gt", str(gt_dir / "04.txt"), "--est", str(est_dir / "04.txt"),
                 "--json", str(est_dir / "04.txt")]) == 2
    assert "--json" in _error_line(capsys) and (est_dir / "04.txt").read_bytes() == kept
    assert main(["eval", "--gt", str(gt_dir), "--est", str(est_dir), "--json", str(est_dir / "summary.txt")]) == 0
    capsys.readouterr()  # a file beside the trajectories that is not named like one is no input
    assert main(["train", "--est", str(est_dir), "--gt", str(gt_dir), "--split", str(tmp / "two.toml"),
                 "--corrector", "affine", "--model", str(est_dir / "04.txt")]) == 2
    assert "is the --est folder's trajectory name" in _error_line(capsys)
    assert (est_dir / "04.txt").read_bytes() == kept
    # an experiment on the trajectories a run wrote, into that run: it rewrote them on every rerun
    run = tmp / "run"
    assert main(["experiment", "--trajectories", str(est_dir), "--gt", str(gt_dir), "--config",
                 str(tmp / "cfg.toml"), "--out", str(run)]) == 0
    capsys.readouterr()
    assert main(["experiment", "--trajectories", str(run / "vo_poses"), "--gt", str(gt_dir), "--config",
                 str(tmp / "cfg.toml"), "--out", str(run)]) == 2
    assert "is in --out's vo_poses/, which the run writes" in _error_line(capsys)


@pytest.mark.parametrize("edit, message", [
    (lambda text: "\ufeff" + text, None),  # a byte-order mark (Windows tools write one): read
    (lambda text: text.replace("e+00", "e+0_0", 1), "non-numeric value"),  # was read as e+00
    (lambda text: "".join(f"{1317384587000000000 + 100_000_000 * k} {line}\n"
                          for k, line in enumerate(text.splitlines())), "is not a frame number"),
    (lambda text: text.replace(text.split()[3], "5.5e+283", 1), "beyond 1e+09 m: not a trajectory in metres"),
])
def test_trajectory_text_that_only_looks_numeric(run_inputs, capsys, tmp_path, edit, message):
    _, gt_dir, est_dir = run_inputs
    path = est_dir / "04.txt"
    path.write_text(edit(path.read_text()), encoding="utf-8")
    # a timestamp as frame index was a MemoryError in correct; 1e283 m gave inf figures in eval
    code = main(["eval", "--gt", str(gt_dir / "04.txt"), "--est", str(path)])
    if message is None:
        assert code == 0
        capsys.readouterr()
    else:
        assert code == 2 and message in _error_line(capsys)


def test_a_file_given_for_a_folder_says_so(run_inputs, capsys, tmp_path):
    tmp, gt_dir, est_dir = run_inputs
    assert main(["train", "--est", str(est_dir / "04.txt"), "--gt", str(gt_dir), "--split", str(tmp / "two.toml"),
                 "--corrector", "affine", "--model", str(tmp_path / "m.npz")]) == 2
    # was: "--est folder not found" for a file that is there
    assert "--est is a file; give a folder (it needs a folder of NN.txt or NN.tum)" in _error_line(capsys)
