"""Trajectories of any VO: formats, checks, per-frame motion, training rows, corrected trajectories."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vodrnn.datasets.kitti import format_poses, write_poses
from vodrnn.datasets.trajectory_files import read_trajectory, sequence_names
from vodrnn.drnn.correctors import AffineCorrector, make_corrector
from vodrnn.errors import InputError
from vodrnn.geometry import make_pose, rotvec_to_matrix
from vodrnn.splits import Part, Split
from vodrnn.trajectories import correct_trajectory, integrate_steps, motion, training_set


def _drive(n, rng, held=()):
    """Poses (n, 4, 4): a random smooth drive, 1 m steps, the VO held (no update) at ``held``."""
    xi = np.column_stack([rng.normal(0, 1e-3, n - 1), 0.02 * np.sin(np.arange(n - 1) / 20),
                          rng.normal(0, 1e-3, n - 1)])
    steps = np.tile([0.1, 0.0, 1.0], (n - 1, 1))
    xi[list(held)], steps[list(held)] = 0.0, 0.0
    return integrate_steps(xi, steps, np.eye(4))


def _tum_lines(poses, stamps):
    q = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    return "".join(f"{t:.6f} {p[0, 3]:.9f} {p[1, 3]:.9f} {p[2, 3]:.9f} {a:.9f} {b:.9f} {c:.9f} {d:.9f}\n"
                   for t, p, (a, b, c, d) in zip(stamps, poses, q))


def test_kitti_12_and_13_columns_and_tum_give_the_same_poses(tmp_path):
    poses = _drive(30, np.random.default_rng(0))
    write_poses(tmp_path / "a.txt", poses)
    rows = format_poses(poses).splitlines()
    (tmp_path / "b.txt").write_text("".join(f"{i} {r}\n" for i, r in enumerate(rows) if i != 7))
    times = np.arange(30) * 0.1036
    (tmp_path / "times.txt").write_text("".join(f"{t:.6e}\n" for t in times))
    # TUM: poses of frames 2..29 only, timestamps jittered by 5 ms, a comment line first
    (tmp_path / "c.tum").write_text("# timestamp tx ty tz qx qy qz qw\n" + _tum_lines(poses[2:], times[2:] + 0.005))
    a = read_trajectory(tmp_path / "a.txt")
    b = read_trajectory(tmp_path / "b.txt")
    c = read_trajectory(tmp_path / "c.tum", tmp_path / "times.txt")
    np.testing.assert_allclose(a.poses, poses, atol=1e-8)
    np.testing.assert_array_equal(b.frames, np.delete(np.arange(30), 7))
    np.testing.assert_array_equal(c.frames, np.arange(2, 30))
    np.testing.assert_allclose(c.covering(2, 30), poses[2:], atol=1e-8)
    np.testing.assert_allclose(b.covering(8, 30), poses[8:], atol=1e-8)
    # frame 7 has no pose: interpolated between 6 and 8 (the drive turns smoothly: within 1e-3 rad, 1 cm)
    filled = b.covering(0, 30)
    np.testing.assert_allclose(np.delete(filled, 7, axis=0), np.delete(poses, 7, axis=0), atol=1e-8)
    np.testing.assert_allclose(filled[7, :3, 3], (poses[6, :3, 3] + poses[8, :3, 3]) / 2, atol=1e-12)
    np.testing.assert_allclose(filled[7, :3, :3], poses[7, :3, :3], atol=1e-3)
    np.testing.assert_allclose(filled[7, :3, 3], poses[7, :3, 3], atol=1e-2)
    assert b.interpolated(0, 30) == 1 and b.interpolated(8, 30) == 0
    with pytest.raises(InputError, match=r"c\.tum: no pose for frame\(s\) 0, 1, needed by frames 0\.\.29 "
                                         r"\(its poses are of frames 2\.\.29"):
        c.covering(0, 30)
    with pytest.raises(InputError, match="needs the sequence's times.txt"):
        read_trajectory(tmp_path / "c.tum")
    (tmp_path / "d.tum").write_text(_tum_lines(poses[:3], times[:3] + [0, 0.05, 0.2]))
    with pytest.raises(InputError, match=r"d\.tum:2: timestamp .* from the nearest frame"):
        read_trajectory(tmp_path / "d.tum", times)


@pytest.mark.parametrize("line, message", [
    ("1 0 0 0 0 1 0 0 0 0 1 nan", ":2: non-finite value"),
    ("1 0 0 0 0 1 0 0 0 0 1", ":2: 11 columns"),
    ("1 0.2 0 0 0 1 0 0 0 0 1 0", ":2: rotation block is not a rotation"),
    ("-1 0 0 0 0 -1 0 0 0 0 -1 0", ":2: rotation block is not a rotation"),
])
def test_bad_kitti_lines_name_file_and_line(tmp_path, line, message):
    path = tmp_path / "bad.txt"
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" + line + "\n")
    with pytest.raises(InputError, match="bad.txt" + message):
        read_trajectory(path)


def test_motion_round_trips_and_flags_frames_the_vo_held():
    poses = _drive(40, np.random.default_rng(1), held=(10, 11))
    rotvec, steps, ok = motion(poses)
    assert rotvec.shape == steps.shape == (39, 3)
    np.testing.assert_array_equal(np.flatnonzero(~ok), [10, 11])
    np.testing.assert_allclose(integrate_steps(rotvec, steps, poses[0]), poses, atol=1e-10)


def test_corrected_trajectory_keeps_the_vo_steps_and_held_frames():
    poses = _drive(50, np.random.default_rng(2), held=(20,))
    rotvec, steps, ok = motion(poses)
    identity = AffineCorrector().fit(rotvec, rotvec)
    np.testing.assert_allclose(correct_trajectory(poses, identity), poses, atol=1e-9)
    shifted = AffineCorrector().fit(rotvec, rotvec + [1e-3, 0, 0])
    start = make_pose(rotvec_to_matrix([0, 0.3, 0]), [5.0, 0, 2])
    out = correct_trajectory(poses, shifted, start=start)
    xi, st, ok2 = motion(out)
    np.testing.assert_allclose(out[0], start)
    np.testing.assert_allclose(st, steps, atol=1e-9)  # steps in camera k unchanged
    np.testing.assert_allclose(xi[ok], rotvec[ok] + [1e-3, 0, 0], atol=1e-9)
    np.testing.assert_allclose(xi[20], 0.0, atol=1e-12)  # held frame left uncorrected
    with pytest.raises(InputError, match="needs the VO's feature-motion moments"):
        correct_trajectory(poses, make_corrector("drnn"))


def test_training_set_rows_folds_and_missing_files(tmp_path):
    rng = np.random.default_rng(3)
    (tmp_path / "est").mkdir()
    (tmp_path / "gt").mkdir()
    for seq, n in (("00", 60), ("01", 40)):
        gt = _drive(n, rng)
        write_poses(tmp_path / "gt" / f"{seq}.txt", gt)
        est = gt.copy()
        est[1:] = gt[1:] @ make_pose(rotvec_to_matrix([2e-3, 0, 0]), np.zeros(3))
        write_poses(tmp_path / "est" / f"{seq}.txt", est)
    split = Split("t", (Part("00", 0.0, 0.5), Part("01")), (Part("00", 0.5, 1.0),))
    data = training_set(tmp_path / "est", tmp_path / "gt", split)
    assert data.X.shape == (29 + 39, 3) and data.Y.shape == (68, 3)
    np.testing.assert_array_equal(np.bincount(data.folds), [29, 39])
    assert not make_corrector("drnn3").needs_moments and make_corrector("drnn").needs_moments
    (tmp_path / "est" / "01.txt").unlink()
    with pytest.raises(InputError, match=r"01\.txt: trajectory of sequence 01 not found"):
        training_set(tmp_path / "est", tmp_path / "gt", split)
    (tmp_path / "est" / "01.txt").mkdir()
    with pytest.raises(InputError, match=r"01\.txt: is a folder, not a trajectory file of sequence 01"):
        training_set(tmp_path / "est", tmp_path / "gt", split)
    (tmp_path / "est" / "01.txt").rmdir()
    write_poses(tmp_path / "est" / "01.txt", _drive(20, rng))
    with pytest.raises(InputError, match=r"01\.txt: no pose for frame\(s\) 20, 21"):
        training_set(tmp_path / "est", tmp_path / "gt", split)
    write_poses(tmp_path / "est" / "01.txt", _drive(43, rng))  # three poses more than 01 has images
    with pytest.raises(InputError, match=r"01\.txt: frame 42 is beyond the 40 ground-truth poses of .*01\.txt"):
        training_set(tmp_path / "est", tmp_path / "gt", split)
    write_poses(tmp_path / "est" / "01.txt", _drive(40, rng))
    (tmp_path / "est" / "01.tum").write_text("")
    with pytest.raises(InputError, match=r"01\.txt: 01\.tum is there too"):
        training_set(tmp_path / "est", tmp_path / "gt", split)


def test_only_numbered_files_are_trajectories(tmp_path):
    (tmp_path / "00.txt").write_text("")
    (tmp_path / "07.tum").write_text("")
    (tmp_path / "README.txt").write_text("a VO's output\n")
    (tmp_path / "notes.md").write_text("")
    assert sequence_names(tmp_path) == ["00", "07"]
