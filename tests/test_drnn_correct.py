"""Inputs, correctors, corrected trajectories and the train/correct commands on synthetic logs."""

import numpy as np
import pytest
from test_drnn_data import synthetic_log

from vodrnn.cli import main
from vodrnn.datasets.kitti import read_pose_file, read_poses, write_poses
from vodrnn.drnn.correct import corrected_increments, part_pairs, part_trajectory
from vodrnn.drnn.correctors import CORRECTORS, AffineCorrector, load_corrector, make_corrector
from vodrnn.drnn.inputs import features, gt_increments, segment_labels, stack, training_rows
from vodrnn.errors import InputError
from vodrnn.geometry import make_pose, rotvec_to_matrix
from vodrnn.splits import Part


def _gt(n, rng):
    """A smooth random drive: yaw-rate and small pitch/roll wiggles, 1 m steps forward."""
    xi = np.column_stack([rng.normal(0, 2e-3, n), np.sin(np.arange(n) / 30) * 0.03,
                          rng.normal(0, 1e-3, n)])
    steps = make_pose(rotvec_to_matrix(xi), np.tile([0.0, 0.0, 1.0], (n, 1)))
    poses = [np.eye(4)]
    for T in steps:
        poses.append(poses[-1] @ T)
    return np.asarray(poses)


def test_inputs_targets_and_usable_frames():
    rng = np.random.default_rng(0)
    gt = _gt(60, rng)
    log = synthetic_log(gt, rng, failed=(10, 11, 40))
    X = features(log)
    assert X.shape == (60, 11)
    np.testing.assert_array_equal(X[:, :3], log.rotvec)
    np.testing.assert_array_equal(X[:, 3:], log.moments)
    rows = training_rows(log, gt, select=np.arange(60) < 50)
    assert len(rows) == 50 - 3
    np.testing.assert_allclose(rows.Y[:10], gt_increments(gt)[:10])
    assert len(set(rows.groups)) == 3  # gaps at 10-11 and 40 split the rows into three segments
    np.testing.assert_array_equal(segment_labels(np.array([1, 1, 0, 1, 0, 0, 1], bool)),
                                  [0, 0, 1, 1, 2, 3, 3])
    both = stack([rows, rows])
    assert len(set(both.groups)) == 6


def test_affine_recovers_a_known_gain_and_offset(tmp_path):
    rng = np.random.default_rng(1)
    X = rng.normal(0, 0.05, (500, 11))
    A = np.diag([1 / 1.016, 1 / 1.016, 1 / 1.016])
    Y = X[:, :3] @ A.T + [-2e-4, 0, 0]
    aff = make_corrector("affine").fit(X, Y)
    np.testing.assert_allclose(aff.coef_[:3], A.T, atol=1e-12)
    np.testing.assert_allclose(aff.coef_[3], [-2e-4, 0, 0], atol=1e-12)
    aff.save(tmp_path / "a.npz")
    back = load_corrector(tmp_path / "a.npz")
    assert isinstance(back, AffineCorrector) and back.name == "affine"
    np.testing.assert_array_equal(back.predict(X), aff.predict(X))


def test_robust_affine_ignores_rare_gross_failures(tmp_path):
    """1 % of increments off by degrees (failed essential matrices) spoil least squares, not the robust fit."""
    rng = np.random.default_rng(3)
    X = rng.normal(0, 0.02, (3000, 11))
    Y = X[:, :3] / 1.016 + [-2e-4, 0, 0] + rng.normal(0, 1e-4, (3000, 3))
    bad = rng.choice(3000, 30, replace=False)
    X[bad, :3] += rng.normal(0, 0.08, (30, 3))  # the VO's failures: its increment is wrong
    plain = make_corrector("affine").fit(X, Y)
    robust = make_corrector("affine_robust").fit(X, Y)
    true = np.vstack([np.eye(3) / 1.016, [-2e-4, 0, 0]])
    assert np.abs(plain.coef_ - true).max() > 10 * np.abs(robust.coef_ - true).max()
    assert np.abs(robust.coef_ - true).max() < 5e-4
    robust.save(tmp_path / "r.npz")
    back = load_corrector(tmp_path / "r.npz")
    assert back.loss == "cauchy" and np.array_equal(back.predict(X), robust.predict(X))


def test_registry_builds_each_corrector_and_round_trips(tmp_path):
    rng = np.random.default_rng(2)
    X, Y = rng.normal(size=(120, 11)), rng.normal(size=(120, 3))
    for name in CORRECTORS:
        c = make_corrector(name, epochs=2).fit(X, Y, groups=np.repeat([0, 1], 60))
        assert c.name == name
        c.save(tmp_path / f"{name}.npz")
        back = load_corrector(tmp_path / f"{name}.npz")
        assert back.name == name
        np.testing.assert_array_equal(back.predict(X), c.predict(X))
    assert make_corrector("drnn3").fit(X, Y).predict(X).shape == (120, 3)
    with pytest.raises(ValueError, match="unknown corrector"):
        make_corrector("nope")


def test_identity_like_correction_gives_the_vo_trajectory_and_failed_frames_keep_vo():
    rng = np.random.default_rng(3)
    gt = _gt(80, rng)
    log = synthetic_log(gt, rng, failed=(5,))
    identity = AffineCorrector().fit(features(log), log.rotvec)  # learns y = x exactly
    xi = corrected_increments(log, identity)
    np.testing.assert_allclose(xi, log.rotvec, atol=1e-14)
    np.testing.assert_allclose(log.trajectory(rotvec=xi), log.trajectory(), atol=1e-10)
    shifted = AffineCorrector().fit(features(log), log.rotvec + 1.0)
    xi = corrected_increments(log, shifted)
    np.testing.assert_array_equal(xi[5], log.rotvec[5])
    np.testing.assert_allclose(np.delete(xi, 5, axis=0), np.delete(log.rotvec, 5, axis=0) + 1.0)


def test_test_part_starts_at_its_ground_truth_pose():
    rng = np.random.default_rng(4)
    gt = _gt(100, rng)
    log = synthetic_log(gt, rng, gain=1.0, pitch=0.0, noise=0.0, first_frame=0)
    pairs = part_pairs(log, Part("00", 0.6, 1.0), 101)
    assert (pairs.start, pairs.stop) == (61, 100)  # frames 61..100: round(60.6) = 61
    poses = part_trajectory(log, pairs, gt[61])
    np.testing.assert_allclose(poses, gt[61:], atol=1e-9)  # noise-free VO = GT
    with pytest.raises(ValueError):
        part_pairs(log, Part("00", 0.0, 0.001), 101)


def test_train_and_correct_commands(tmp_path, capsys, shipped_poses_dir):
    rng = np.random.default_rng(5)
    gt_dir, runs = tmp_path / "poses", tmp_path / "out"
    for seq in ("05", "07"):
        gt = read_poses(shipped_poses_dir / f"{seq}.txt")[:300]
        write_poses(gt_dir / f"{seq}.txt", gt)
        synthetic_log(gt[20:], rng, sequence=seq, first_frame=20).save(runs / "logs" / f"{seq}.npz")
    split = tmp_path / "split.toml"
    split.write_text('[[train]]\nsequence = "05"\n[[train]]\nsequence = "07"\nstop = 0.6\n'
                     '[[test]]\nsequence = "07"\nstart = 0.6\n')
    model = tmp_path / "m.npz"
    assert main(["train", "--runs", str(runs), "--gt", str(gt_dir), "--split", str(split),
                 "--corrector", "affine", "--model", str(model)]) == 0
    assert main(["correct", "--runs", str(runs), "--model", str(model), "--gt", str(gt_dir)]) == 0
    for seq in ("05", "07"):
        written = read_pose_file(runs / "affine_poses" / f"{seq}.txt")
        poses = written.poses
        assert poses.shape == (280, 4, 4)
        np.testing.assert_array_equal(written.frames, np.arange(20, 300))  # the dataset's frames, not 0..279
        np.testing.assert_allclose(poses[0], read_poses(gt_dir / f"{seq}.txt")[20], atol=1e-8)
    aff = load_corrector(model)
    np.testing.assert_allclose(np.diag(aff.coef_[:3]), 1 / 1.016, atol=0.01)  # undoes the gain
    drift = tmp_path / "drift.npz"
    assert main(["train", "--runs", str(runs), "--gt", str(gt_dir), "--split", str(split),
                 "--corrector", "drnn_drift", "--epochs", "3", "--model", str(drift)]) == 0
    info = load_corrector(drift).fit_info_
    assert info["samples"] == 279 + 159 and info["epochs"] == 3
    assert info["windows"] == (27 + 15) + (5 + 3)  # W = 10 and 50 tiles of the two segments
    assert main(["correct", "--runs", str(runs), "--model", str(drift)]) == 0
    assert read_pose_file(runs / "drnn_drift_poses" / "07.txt").poses.shape == (280, 4, 4)
    model.write_bytes(b"not a model")
    capsys.readouterr()
    assert main(["correct", "--runs", str(runs), "--model", str(model)]) == 2
    assert "m.npz" in capsys.readouterr().err
    assert main(["train", "--runs", str(tmp_path), "--gt", str(gt_dir), "--split", str(split),
                 "--model", str(model)]) == 2


def test_training_ground_truth_must_cover_the_log(tmp_path):
    from vodrnn.run.sources import PoseFolder
    from vodrnn.run.train import training_set
    from vodrnn.splits import Split
    rng = np.random.default_rng(6)
    gt = _gt(50, rng)
    write_poses(tmp_path / "poses" / "00.txt", gt[:30])
    with pytest.raises(InputError, match="30 ground-truth poses"):
        training_set({"00": synthetic_log(gt, rng)}, PoseFolder(tmp_path / "poses"), Split("s", (Part("00"),), ()))
