import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from vodrnn.datasets import kitti
from vodrnn.errors import InputError
from vodrnn.geometry import make_pose

pose_lists = st.integers(1, 30).flatmap(
    lambda n: st.tuples(st.just(n), st.integers(0, 2**31 - 1)))


def make_poses(n, seed):
    rng = np.random.default_rng(seed)
    R = Rotation.random(n, random_state=seed).as_matrix()
    return make_pose(R, rng.normal(size=(n, 3)) * 100)


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture], deadline=None)
@given(pose_lists)
def test_pose_round_trip_12_columns(tmp_path, n_seed):
    n, seed = n_seed
    poses = make_poses(n, seed)
    path = tmp_path / "p.txt"
    kitti.write_poses(path, poses)
    text = path.read_text()
    assert all(len(line.split()) == 12 and not line.endswith(" ") for line in text.splitlines())
    back = kitti.read_pose_file(path)
    assert np.allclose(back.poses, poses, rtol=1e-8, atol=1e-7)
    assert back.frames.tolist() == list(range(n))


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture], deadline=None)
@given(st.lists(st.integers(0, 10_000), min_size=1, max_size=20, unique=True))
def test_13_column_files_keep_frame_indices(tmp_path, frames):
    frames = sorted(frames)
    poses = make_poses(len(frames), 0)
    rows = [f"{f} " + " ".join(f"{v:.12g}" for v in T[:3].reshape(-1)) for f, T in zip(frames, poses)]
    path = tmp_path / "p.txt"
    path.write_text("\n".join(rows) + "\n")
    back = kitti.read_pose_file(path)
    assert back.frames.tolist() == frames
    assert np.allclose(back.poses, poses, atol=1e-9)


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(alphabet="0123456789.e- xab", min_size=1, max_size=60))
def test_garbage_lines_give_input_error_naming_the_line(tmp_path, line):
    path = tmp_path / "bad.txt"
    good = " ".join(["1", "0", "0", "0", "0", "1", "0", "0", "0", "0", "1", "0"])
    path.write_text(good + "\n" + line + "\n")
    try:
        read = kitti.read_pose_file(path)
    except InputError as exc:
        assert f"{path}:2:" in str(exc)
        return
    # some garbage is a valid line (or blank, or a comment): then it must read as one
    fields = line.split()
    assert len(read.poses) == 1 + (len(fields) in (12, 13))
    assert np.all(np.isfinite(read.poses))


@pytest.mark.parametrize("line, message", [
    ("1 0 0 0 0 1 0 0 0 0 1", "11 columns"),
    ("1 0 0 0 0 1 0 0 0 0 1 x", "non-numeric"),
    ("1 0 0 0 0 1 0 0 0 0 1 nan", "non-finite"),
    ("1 0 0 0 0 1 0 0 0 0 1 inf", "non-finite"),
    ("2 0 0 0 0 1 0 0 0 0 1 0", "not a rotation"),
])
def test_bad_pose_lines(tmp_path, line, message):
    path = tmp_path / "p.txt"
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" + line + "\n")
    with pytest.raises(InputError, match=f"p.txt:2: .*{message}"):
        kitti.read_pose_file(path)


def test_mixed_columns_and_decreasing_frames(tmp_path):
    eye = "1 0 0 0 0 1 0 0 0 0 1 0"
    path = tmp_path / "p.txt"
    path.write_text(f"0 {eye}\n{eye}\n")
    with pytest.raises(InputError, match="p.txt:2: 12 columns, earlier lines have 13"):
        kitti.read_pose_file(path)
    path.write_text(f"5 {eye}\n3 {eye}\n")
    with pytest.raises(InputError, match="p.txt:2: frame index 3 does not increase"):
        kitti.read_pose_file(path)


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        kitti.read_poses(tmp_path / "nope.txt")
    (tmp_path / "empty.txt").write_text("")
    with pytest.raises(InputError, match="no poses"):
        kitti.read_poses(tmp_path / "empty.txt")


def test_calib_round_trip_and_errors(tmp_path):
    cal, size = kitti.kitti_camera("06")
    assert size == (1226, 370) and cal.fx == pytest.approx(707.0912)
    P1 = cal.projections["P0"].copy()
    P1[0, 3] = -379.8145
    kitti.write_calib(tmp_path / "calib.txt", {"P0": cal.projections["P0"], "P1": P1})
    back = kitti.read_calib(tmp_path / "calib.txt")
    assert np.allclose(back.K, cal.K)
    assert np.allclose(back.projections["P1"], P1)
    assert back.Tr is None
    (tmp_path / "bad.txt").write_text("P0: 1 2 3\n")
    with pytest.raises(InputError, match="bad.txt:1: P0 has 3 numbers"):
        kitti.read_calib(tmp_path / "bad.txt")
    (tmp_path / "nop0.txt").write_text("P1: " + " ".join(["1"] * 12) + "\n")
    with pytest.raises(InputError, match="no 'P0:' line"):
        kitti.read_calib(tmp_path / "nop0.txt")


def test_real_snippet_sequence(real_snippet):
    seq = kitti.Sequence(real_snippet, "06")
    assert len(seq) == 51
    assert seq.image_size == (1226, 370)
    assert seq.poses.shape == (51, 4, 4)
    assert seq.times[1] == pytest.approx(0.1044989)
    cal, _ = kitti.kitti_camera("06")
    assert np.allclose(seq.calibration.K, cal.K)
    images = list(seq.images(0, 3))
    assert len(images) == 3 and images[0].dtype == np.uint8 and images[0].shape == (370, 1226)
    assert kitti.list_sequences(real_snippet) == ["06"]


def write_tiny_sequence(root, n_images=3, n_poses=3):
    seq_dir = root / "sequences" / "00" / "image_0"
    seq_dir.mkdir(parents=True)
    import cv2
    for i in range(n_images):
        cv2.imwrite(str(seq_dir / f"{i:06d}.png"), np.full((8, 10), i, np.uint8))
    cal, _ = kitti.kitti_camera("00")
    kitti.write_calib(root / "sequences" / "00" / "calib.txt", cal.projections)
    (root / "poses").mkdir()
    kitti.write_poses(root / "poses" / "00.txt", np.repeat(np.eye(4)[None], n_poses, axis=0))


def test_count_mismatch_and_bad_images(tmp_path):
    write_tiny_sequence(tmp_path, n_images=3, n_poses=4)
    with pytest.raises(InputError, match="4 poses for 3 images"):
        kitti.Sequence(tmp_path, "00")
    kitti.write_poses(tmp_path / "poses" / "00.txt", np.repeat(np.eye(4)[None], 3, axis=0))
    seq = kitti.Sequence(tmp_path, "00")
    assert seq.image_size == (10, 8)
    (seq.image_paths[1]).write_bytes(b"\x89PNG truncated")
    with pytest.raises(InputError, match="000001.png: cannot decode"):
        seq.image(1)
    with pytest.raises(InputError, match="sequence folder not found"):
        kitti.Sequence(tmp_path, "07")


def test_calib_p0_is_taken_up_to_its_scale_and_a_camera_that_is_not_rectified_is_refused(tmp_path):
    cal, _ = kitti.kitti_camera("06")
    P0 = cal.projections["P0"]
    kitti.write_calib(tmp_path / "scaled.txt", {"P0": 2.0 * P0})  # the same camera (a projection is up to scale)
    assert np.allclose(kitti.read_calib(tmp_path / "scaled.txt").K, cal.K)
    skewed = P0.copy()
    skewed[0, 1] = 0.5
    kitti.write_calib(tmp_path / "skew.txt", {"P0": skewed})
    with pytest.raises(InputError, match="skew.txt: P0's left 3x3 is not a rectified camera's intrinsic matrix"):
        kitti.read_calib(tmp_path / "skew.txt")
    turned = P0.copy()
    turned[:, :3] = P0[:, :3] @ np.array([[1, 0, 0], [0, 0.999, -0.0447], [0, 0.0447, 0.999]])
    kitti.write_calib(tmp_path / "turned.txt", {"P0": turned})
    with pytest.raises(InputError, match="not a rectified camera"):
        kitti.read_calib(tmp_path / "turned.txt")
    flipped = -P0
    kitti.write_calib(tmp_path / "flipped.txt", {"P0": flipped})
    with pytest.raises(InputError, match=r"flipped.txt: P0\[2, 2\] = -1"):
        kitti.read_calib(tmp_path / "flipped.txt")


def test_a_missing_image_or_a_name_that_is_not_a_frame_number_is_named(tmp_path):
    write_tiny_sequence(tmp_path, n_images=5, n_poses=5)
    image_dir = tmp_path / "sequences" / "00" / "image_0"
    (image_dir / "000002.png").unlink()
    # without the check, frame 2 would silently be image 000003.png (and the pose count would be the error)
    with pytest.raises(InputError, match=r"image_0: 1 image missing from frames 0..4 \(000002.png\)"):
        kitti.Sequence(tmp_path, "00")
    (image_dir / "000004.png").rename(image_dir / "000002.png")
    for name in ("2.png", "left.png", "\u00b2.png", "0000002.png"):  # not six ASCII digits ("²".isdigit())
        (image_dir / name).write_bytes(b"")
        with pytest.raises(InputError, match=f"{name}: not a KITTI frame name"):
            kitti.Sequence(tmp_path, "00")
        (image_dir / name).unlink()
    (image_dir / "000003.png").unlink()  # frames 0..2 and the five poses of 0..4
    with pytest.raises(InputError, match="5 poses for 3 images"):
        kitti.Sequence(tmp_path, "00")


def test_calib_lines_of_other_kitti_files_do_not_block_a_run(tmp_path):
    path = tmp_path / "calib.txt"
    p0 = "P0: 700 0 600 0 0 700 180 0 0 0 1 0\n"
    path.write_text(p0 + "R0_rect: 1 0 0 0 1 0 0 0 1\n")  # was: "R0_rect has 9 numbers, expected 12"
    assert kitti.read_calib(path).K[0, 0] == 700
    path.write_text(p0 + "P1: 1 2 3\n")  # the odometry's own matrices still need their 12 numbers
    with pytest.raises(InputError, match="calib.txt:2: P1 has 3 numbers, expected 12"):
        kitti.read_calib(path)
