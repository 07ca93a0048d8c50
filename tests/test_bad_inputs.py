"""Bad and unusual inputs fed through the CLI: exit 2 and one line, or exit 0 with a notice.

Needs nothing from ../shared: the datasets are made here (black or noise PNGs, or a
tiny synthetic KITTI rendered once for the module).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from test_experiment import TINY_SPLIT

from vodrnn.cli import main
from vodrnn.datasets.kitti import write_poses
from vodrnn.geometry import make_pose

TINY = """
name = "tiny"
split = "tiny_split.toml"
correctors = ["drnn", "affine"]
[training]
epochs = 3
[vo]
detector = "klt"
"""
CALIB = "P0: 100 0 32 0 0 100 24 0 0 0 1 0\n"


def one_line_error(capsys, *needles: str) -> str:
    """The stderr of the last command: no traceback, one error line holding every needle."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def make_dataset(root: Path, seq: str = "06", sizes: list[tuple[int, int]] | None = None,
                 black: bool = True) -> Path:
    """A KITTI folder with one image per entry of ``sizes`` (w, h), calib.txt and ground truth."""
    sizes = sizes or [(64, 48)] * 6
    image_dir = root / "sequences" / seq / "image_0"
    image_dir.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i, (w, h) in enumerate(sizes):
        image = np.zeros((h, w), np.uint8) if black else rng.integers(0, 255, (h, w), dtype=np.uint8)
        cv2.imwrite(str(image_dir / f"{i:06d}.png"), image)
    (root / "sequences" / seq / "calib.txt").write_text(CALIB)
    write_poses(root / "poses" / f"{seq}.txt",
                np.array([make_pose(np.eye(3), [0.0, 0.0, 0.8 * i]) for i in range(len(sizes))]))
    return root


# ---------------------------------------------------------------- configurations

@pytest.mark.parametrize("text, message", [
    ('corrector = ["affine"]\n', "unknown key 'corrector' (did you mean 'correctors'?)"),
    ("[training]\nepoch = 5\n", "[training] unknown key 'epoch' (did you mean 'epochs'?)"),
    ('[training]\nepochs = "many"\n', "[training] epochs must be a whole number, got \"many\""),
    ("[training]\nepochs = -3\n", "[training] epochs (-3) and hidden (30) must be >= 1"),
    ('correctors = "affine"\n', "correctors must be a non-empty list of names"),
    ('correctors = ["afine"]\n', "unknown corrector 'afine' (did you mean 'affine'?)"),
    ("[vo]\nn_feature = 500\n", "[vo] unknown key 'n_feature' (did you mean 'n_features'?)"),
    ('[vo]\ngrid = "12x4"\n', "[vo] grid must be a list of 2 whole numbers, got \"12x4\""),
    ("[vo]\nransac_threshold = -1.0\n", "[vo] ransac_threshold must be positive"),
    ("[vo]\nransac_threshold = nan\n", "[vo] ransac_threshold must be a finite number, got nan"),
    ("[vo]\nseed = true\n", "[vo] seed must be a whole number, got true"),
    ("[vo]\nklt_window = 2\n", "[vo] klt_window must be >= 3 px, got 2"),  # were: an OpenCV error mid-run
    ("[vo]\nseed = 9223372036854775807\n", "[vo] seed must be below 2^31"),
    ("[training]\nhidden = 100000000\n", "hidden (100000000) must be at most 1000"),  # a MemoryError after the VO
    ("[training]\nhidden = 0\n", "hidden (0) must be >= 1"),
    ('correctors = ["drnn", "drnn"]\n', "correctors lists a name twice"),
    ("training = 5\n", "[training] must be a table of key = value lines, got 5"),
    ('[demo]\nseed = 1\n[[demo.stretch]]\ntrajectory = "04"\nframes = [200, 400]\n',
     "frames 200:400 ask for frames outside the 271 there are (frames 0:271)"),
    ('[demo]\nsed = 1\n', "[demo] unknown key 'sed' (did you mean 'seed'?)"),
    ('split = "s.toml"\n', "s.toml: cannot read split file"),
])
def test_bad_configuration_fails_before_any_work(tmp_path, capsys, text, message):
    config = tmp_path / "bad.toml"
    config.write_text(text)
    out = tmp_path / "out"
    assert main(["experiment", "--dataset", str(tmp_path / "nowhere"), "--config", str(config),
                 "--out", str(out)]) == 2
    one_line_error(capsys, message)
    assert not out.exists()


def experiment_with_split(tmp_path, split: str, dataset: Path, config: str = "") -> int:
    """``vodrnn experiment`` on ``dataset`` with the split file ``split`` (into ``tmp_path/o``)."""
    (tmp_path / "s.toml").write_text(split)
    (tmp_path / "c.toml").write_text('split = "s.toml"\n' + config)
    return main(["experiment", "--dataset", str(dataset), "--config", str(tmp_path / "c.toml"),
                 "--out", str(tmp_path / "o")])


def test_synth_refuses_a_trajectory_too_long_to_lay_out(tmp_path, capsys):
    poses = np.array([make_pose(np.eye(3), [0.0, 0.0, 1e8 * i]) for i in range(10)])  # 900,000 km
    write_poses(tmp_path / "far.txt", poses)
    # was: 12 GB of road stations, then the renderer killed and a traceback
    assert main(["synth", "--poses", str(tmp_path / "far.txt"), "--seq", "00", "--out", str(tmp_path / "o"),
                 "--size", "160x48", "--intrinsics", "90,90,80,24"]) == 2
    one_line_error(capsys, "the trajectory is 900,000 km long; synth renders paths of up to 1,000 km")
    assert not (tmp_path / "o").exists()


def test_the_demo_checks_its_split_before_it_renders(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[[train]]\nsequence = "07"\nstop = 0.6\n[[test]]\nsequence = "07"\n'
                                     'start = 0.99\n')
    (tmp_path / "c.toml").write_text('split = "s.toml"\ncorrectors = ["affine"]\n[demo]\n[[demo.stretch]]\n'
                                     'trajectory = "07"\nframes = [0, 30]\n')
    # was: the 30 frames rendered (and left in OUT/dataset) before the error
    assert main(["demo", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--keep-dataset"]) == 2
    one_line_error(capsys, "test part 07 0.99..1 holds 0 of the 30 frames of sequence 07")
    assert not (tmp_path / "o").exists()


def test_a_part_without_a_frame_pair_fails_before_the_vo(tmp_path, capsys, monkeypatch):
    root = make_dataset(tmp_path / "kitti")  # sequence 06, 6 frames
    assert experiment_with_split(tmp_path, '[[train]]\nsequence = "06"\nstop = 0.8\n'
                                 '[[test]]\nsequence = "06"\nstart = 0.9\n', root, 'correctors = ["affine"]\n') == 2
    one_line_error(capsys, "test part 06 0.9..1 holds 1 of the 6 frames of sequence 06; a part needs two")
    assert not (tmp_path / "o" / "logs").exists()  # no VO ran
    # a relative dataset root is made absolute for the jobs, which may run in another directory
    from vodrnn.run.sources import KittiSource

    monkeypatch.chdir(tmp_path)
    job = KittiSource("kitti", ["06"]).vo_job("06", range(6), {})
    assert all(Path(p).is_absolute() for p in job.image_paths)


def test_bad_split_file(tmp_path, capsys):
    assert experiment_with_split(tmp_path, '[[train]]\nsequence = "00"\nstart = 0.7\nstop = 0.2\n'
                                 '[[test]]\nsequence = "00"\n', tmp_path) == 2
    one_line_error(capsys, "[train[0]] part 00 needs 0 <= start < stop <= 1")
    assert experiment_with_split(tmp_path, '[[train]]\nsequense = "00"\n[[test]]\nsequence = "00"\n', tmp_path) == 2
    one_line_error(capsys, "unknown key 'sequense' (did you mean 'sequence'?)")
    # a name that is a path wrote logs and trajectories outside the run folder (over an input, too)
    assert experiment_with_split(tmp_path, '[[train]]\nsequence = "00"\nstop = 0.5\n[[test]]\n'
                                 'sequence = "../gt/00"\nstart = 0.5\n', tmp_path) == 2
    one_line_error(capsys, "[test[0]] sequence '../gt/00': a sequence name is letters, digits, _ or -")
    # two test parts of one sequence: the first was evaluated, then its row overwritten by the second
    assert experiment_with_split(tmp_path, '[[train]]\nsequence = "00"\nstop = 0.2\n[[test]]\nsequence = "00"\n'
                                 'start = 0.3\nstop = 0.5\n[[test]]\nsequence = "00"\nstart = 0.6\n', tmp_path) == 2
    one_line_error(capsys, "sequence 00 has 2 test parts; a split tests each sequence on one part")


def test_bad_nuisance_file(tmp_path, capsys):
    for text, message in (("blur_taps = 0\n", "blur_taps must be 1 to 64, got 0"),
                          ("blur_taps = 9223372036854775807\n", "blur_taps must be 1 to 64"),  # was: GLSL error
                          ("focal_scale = 0.0\n", "focal_scale must be > 0, got 0"),
                          ("gain_log_sigma = 1e3\n", "gain_log_sigma 1000 is above 2"),  # exp() overflow warnings
                          ("vignetting = 1.5\n", "vignetting 1.5 is above 1"),
                          ('base = ["none"]\n', "base = ['none'], expected 'default' or 'none'"),  # a traceback
                          ("focal_scale = 1e-6\n", "the rendering camera's focal length"),  # one grey value
                          ("principal_offset_px = [1e4, 0.0]\n", "with the nuisances' principal_offset_px is outside")):
        (tmp_path / "n.toml").write_text(text)
        assert main(["synth", "--kitti-trajectory", "04", "--seq", "04", "--out", str(tmp_path / "o"),
                     "--nuisance", str(tmp_path / "n.toml")]) == 2
        one_line_error(capsys, "n.toml" if "principal" not in message and "rendering" not in message else "", message)
    (tmp_path / "n.toml").write_text("moving_cars_per_km = 1e9\n")  # would fill the memory with cars
    assert main(["synth", "--kitti-trajectory", "04", "--seq", "04", "--out", str(tmp_path / "o"),
                 "--nuisance", str(tmp_path / "n.toml")]) == 2
    one_line_error(capsys, "n.toml: moving_cars_per_km 1e+09 is above 400")
    assert not (tmp_path / "o").exists()


def test_synth_says_where_the_camera_leaves_the_kitti_poses(tmp_path, capsys):
    """KITTI 08's ground truth rises 15 m in 90 frames, which no car drives: the rendered camera
    stays below it, and synth says so for a shipped trajectory as for a pose file."""
    small = ["--size", "64x32", "--intrinsics", "60,60,32,16", "--nuisance", "none"]
    assert main(["synth", "--kitti-trajectory", "08", "--seq", "08", "--out", str(tmp_path / "o"),
                 "--frames", "95:96", *small]) == 0
    err = capsys.readouterr().err
    assert "rendered along the path a car can drive under the poses: up to 14.15 m from them at pose 95" in err
    assert main(["synth", "--kitti-trajectory", "04", "--seq", "04", "--out", str(tmp_path / "o"),
                 "--frames", "0:1", *small]) == 0
    assert "rendered along the path" not in capsys.readouterr().err


def test_synth_writes_the_rendered_camera_path_as_ground_truth_if_asked(tmp_path, capsys):
    """--ground-truth rendered: poses/NN.txt is the camera's own path (08's clipped 15 m rise is not in
    it), where the default keeps the poses as given, glitches and all."""
    import json

    from vodrnn.datasets.kitti import read_poses
    from vodrnn.datasets.synthetic import load_kitti_trajectory
    from vodrnn.datasets.synthetic.trajectories import drivable_poses
    from vodrnn.geometry import inverse_pose

    small = ["--size", "64x32", "--intrinsics", "60,60,32,16", "--nuisance", "none", "--frames", "60:63"]
    given, drivable = load_kitti_trajectory("08"), drivable_poses(load_kitti_trajectory("08"))
    for choice, expected in (("given", given), ("rendered", drivable)):
        out = tmp_path / choice
        assert main(["synth", "--kitti-trajectory", "08", "--seq", "08", "--out", str(out), *small,
                     *(["--ground-truth", choice] if choice == "rendered" else [])]) == 0
        assert f"poses/08.txt {'keeps the given poses' if choice == 'given' else 'holds the camera'}" in \
            capsys.readouterr().err
        written = read_poses(out / "poses" / "08.txt")
        np.testing.assert_allclose(written, inverse_pose(expected[60]) @ expected[60:63], atol=1e-6)
        assert json.loads((out / "sequences" / "08" / "synth.json").read_text())["ground_truth"] == choice
    rise = [np.linalg.norm(read_poses(tmp_path / c / "poses" / "08.txt")[2, :3, 3]) for c in ("given", "rendered")]
    assert rise[0] - rise[1] > 0.05  # two frames of the climb no car drives


def test_synth_refuses_a_file_where_it_writes_a_folder(tmp_path, capsys):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "poses").write_text("")
    assert main(["synth", "--kitti-trajectory", "04", "--seq", "04", "--out", str(tmp_path / "o"),
                 "--frames", "0:2"]) == 2
    one_line_error(capsys, "o/poses: is a file, where vodrnn synth writes a folder")
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["poses"]


@pytest.mark.parametrize("options, message", [
    (["--size", "100000x100000"], "--size 100000x100000: each side must be 16 to 4096 px"),
    (["--intrinsics", "700,700,5000,180"], "the principal point of --intrinsics (5000, 180) px is outside the "
                                           "1226x370 image"),
    (["--size", "160x48"], "the principal point of KITTI 04's calibration (601.887, 183.11) px is outside the "
                           "160x48 image; give --intrinsics for a camera of that size"),
    (["--size", "nanx300"], "--size 'nanx300': expected WxH"),
    (["--intrinsics", "inf,700,600,180"], "--intrinsics 'inf,700,600,180': expected FX,FY,CX,CY"),
    (["--seq", "../x"], "--seq '../x': a sequence name is letters, digits, _ or -"),
    # a frame far off the principal point, or a very short focal length: the distortion runs away
    (["--size", "4096x4096"], "margin for the lens distortion at its corners: a scene of"),
    (["--size", "640.5x192"], "--size '640.5x192': expected WxH in whole pixels"),
    (["--size", "1e3x370"], "--size '1e3x370': expected WxH in whole pixels"),  # float() read it as 1000
    (["--size", "1000,370"], "--size '1000,370': expected WxH in whole pixels"),
    (["--intrinsics", "10,10,600,180"], "above the renderer's 8192; give a smaller image (--size) or a longer"),
    (["--size", "160x48", "--intrinsics", "1e-300,1e-300,80,24"], "the rendering camera's focal length"),  # NaN
])
def test_bad_synth_camera(tmp_path, capsys, options, message):
    assert main(["synth", "--kitti-trajectory", "04", "--seq", "04", "--out", str(tmp_path / "o"), *options]) == 2
    one_line_error(capsys, message)
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- command-line arguments

@pytest.mark.parametrize("frames, message", [
    ("abc", "--frames: expected A:B with whole numbers"),
    ("-5:10", "--frames: need 0 <= A < B"),
    ("7:3", "--frames: need 0 <= A < B"),
    ("10:20", "frames 10:20 ask for frames outside the 6 there are (frames 0:6)"),
    ("3:4", "frames 3:4 hold 1 frame; at least 2 needed"),
])
def test_bad_frames(tmp_path, capsys, frames, message):
    root = make_dataset(tmp_path / "kitti")
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--frames", frames, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and "expected one argument" not in err


def test_bad_numbers_and_cluster(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti")
    assert main(["train", "--runs", str(tmp_path), "--gt", str(tmp_path), "--epochs", "-3",
                 "--model", str(tmp_path / "m.npz")]) == 2
    assert "--epochs: must be a whole number >= 1, got '-3'" in capsys.readouterr().err
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--workers: must be a whole number >= 1, got '0'" in capsys.readouterr().err
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--cluster", "ray:6379", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "unknown cluster 'ray:6379'; use ray or ray=ADDRESS")
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--cluster", "ray=127.0.0.1:1", "--workers", "2",
                 "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "--workers 2: a cluster at an address uses the CPUs its nodes offer")
    assert main(["train", "--runs", str(tmp_path), "--gt", str(tmp_path), "--corrector", "dnn",
                 "--model", str(tmp_path / "m.npz")]) == 2
    one_line_error(capsys, "unknown corrector 'dnn' (did you mean 'drnn'?)")


# ---------------------------------------------------------------- images

def test_a_sequence_given_twice_and_an_interrupted_synth_folder(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti")
    assert main(["vo", "--dataset", str(root), "--seq", "06", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "--seq 06 06: 06 given twice")
    from vodrnn.datasets.kitti import Sequence

    for frame in (6, -1):  # not the last frame again, as a list index would give
        with pytest.raises(IndexError, match=f"frame {frame} of sequence 06: it has frames 0..5"):
            Sequence(root, "06").image(frame)
    (root / "sequences" / "06" / "synth.partial").write_text("")
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "an interrupted vodrnn synth left it half-written (synth.partial); render it again")


def test_mixed_image_sizes_name_the_file(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti", sizes=[(64, 48)] * 3 + [(80, 48)] + [(64, 48)] * 2)
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "000003.png: image of 80x48 px, but 000000.png to 000002.png are 64x48 px")


def test_a_standstill_is_not_a_lost_frame():
    from vodrnn.run.vo import lost_frames_notice
    from vodrnn.vo.log import MOMENT_NAMES, FrameStatus, VOLog
    from vodrnn.vo.scale import ScaleSource

    def log(step_m, source, status=FrameStatus.DEGENERATE):
        m = len(step_m)
        zeros = np.zeros(m, dtype=np.int64)
        return VOLog(header={}, frames=np.arange(m + 1), rotvec=np.zeros((m, 3)),
                     direction=np.tile([0, 0, 1.0], (m, 1)), scale=np.asarray(step_m, dtype=float),
                     moments=np.zeros((m, len(MOMENT_NAMES))),
                     n_keypoints=zeros, n_matches=zeros, n_inliers=zeros,
                     status=np.broadcast_to(status, m).copy(), scale_source=np.broadcast_to(source, m).copy())

    stood = [FrameStatus.DEGENERATE] * 6 + [FrameStatus.OK] * 4  # the car stood for 6 pairs: not lost
    assert lost_frames_notice("00", log([0.0] * 6 + [1.0] * 4, ScaleSource.GROUND_TRUTH, stood)) is None
    road = [ScaleSource.STANDSTILL] * 4 + [ScaleSource.ROAD] * 6  # camera height: stood for 4 pairs
    assert lost_frames_notice("00", log([0.0] * 4 + [1.0] * 6, road, stood[2:] + [FrameStatus.OK] * 2)) is None
    assert "the VO lost 10 of 10 frame pairs" in lost_frames_notice("00", log([1.0] * 10, ScaleSource.GROUND_TRUTH))
    assert "the VO lost 6 of 10" in lost_frames_notice("00", log([0.0] * 4 + [1.0] * 6, ScaleSource.GROUND_TRUTH))
    # black frames while the car stands are lost all the same (no matches: the motion is guessed)
    assert "the VO lost 10 of 10" in lost_frames_notice("00", log([0.0] * 10, ScaleSource.GROUND_TRUTH,
                                                                 FrameStatus.TOO_FEW_MATCHES))
    # most pairs without parallax: said where no ground truth confirms the standstill (a frozen feed
    # looks the same to the camera-height scale)
    assert "10 of 10 frame pairs show no parallax" in lost_frames_notice("00", log([0.0] * 10, ScaleSource.STANDSTILL))
    assert lost_frames_notice("00", log([0.0] * 10, ScaleSource.GROUND_TRUTH)) is None


def test_all_black_sequence_warns_how_many_frames_were_lost(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti", sizes=[(64, 48)] * 8)
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--workers", "1", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "warning: 06: the VO lost 7 of 7 frame pairs" in err and "Traceback" not in err


def test_run_folder_that_is_a_file(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti")
    (tmp_path / "o").write_text("")
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "o: is a file; give a folder")


# ---------------------------------------------------------------- models

def test_bad_model_files(tmp_path, capsys):
    (tmp_path / "logs").mkdir()
    random_file = tmp_path / "random.npz"
    random_file.write_bytes(np.random.default_rng(0).bytes(3000))
    assert main(["correct", "--runs", str(tmp_path), "--model", str(random_file)]) == 2
    line = one_line_error(capsys, "random.npz: not a model file")
    assert "allow_pickle" not in line
    np.save(tmp_path / "array.npy", np.zeros(3))
    assert main(["correct", "--runs", str(tmp_path), "--model", str(tmp_path / "array.npy")]) == 2
    one_line_error(capsys, "array.npy: not a model file")
    assert main(["correct", "--runs", str(tmp_path), "--model", str(tmp_path)]) == 2
    one_line_error(capsys, "is a folder, expected a model file")
    assert main(["train", "--runs", str(tmp_path), "--gt", str(tmp_path), "--model", str(tmp_path)]) == 2
    one_line_error(capsys, "is a folder; give a file name")


def test_frame_index_is_shown_as_a_number(tmp_path, capsys):
    pose = " ".join(f"{v:g}" for v in np.eye(4)[:3].ravel())
    (tmp_path / "gt.txt").write_text(f"{pose}\n{pose}\n")
    (tmp_path / "est.txt").write_text(f"0 {pose}\n2.5 {pose}\n")
    assert main(["eval", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt")]) == 2
    line = one_line_error(capsys, "est.txt:2: frame index 2.5 is not a non-negative integer")
    assert "np.float64" not in line


# ---------------------------------------------------------------- run folders and the cache

@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    """A tiny synthetic KITTI (07: 25 frames, 10: 15 frames) written once, with its configuration."""
    from vodrnn.datasets.kitti import kitti_camera
    from vodrnn.datasets.synthetic import DEFAULT, load_kitti_trajectory, require_renderer, write_sequence
    from vodrnn.datasets.synthetic.renderer import RendererUnavailableError

    try:
        require_renderer()
    except RendererUnavailableError as exc:
        pytest.skip(f"no headless GL renderer: {exc}")
    root = tmp_path_factory.mktemp("tiny")
    for name, frames in (("07", range(0, 25)), ("10", range(500, 515))):
        calibration, size = kitti_camera(name)
        write_sequence(root / "kitti", name, load_kitti_trajectory(name), calibration, size, DEFAULT, 3, frames)
    (root / "tiny.toml").write_text(TINY)
    (root / "tiny_split.toml").write_text(TINY_SPLIT)
    return root


def _experiment(root: Path, out: Path) -> int:
    return main(["experiment", "--dataset", str(root / "kitti"), "--config", str(root / "tiny.toml"),
                 "--out", str(out), "--workers", "1"])


@pytest.mark.slow
def test_copied_run_folder_and_foreign_or_corrupt_artefacts(tiny_dataset, tmp_path, capsys):
    import json

    first = tmp_path / "first"
    assert _experiment(tiny_dataset, first) == 0
    capsys.readouterr()
    moved = tmp_path / "elsewhere" / "moved"
    shutil.copytree(first, moved)
    stamps = {p.name: p.stat().st_mtime_ns for p in (moved / "logs").glob("*.npz")}
    assert _experiment(tiny_dataset, moved) == 0
    assert capsys.readouterr().err.count("again") == 0
    assert {p.name: p.stat().st_mtime_ns for p in (moved / "logs").glob("*.npz")} == stamps  # no VO redone
    results = json.loads((moved / "results.json").read_text())
    assert all(results["training"][n]["reused"] for n in ("drnn", "affine"))

    # another corrector's model under models/drnn.npz: retrained, not reported as drnn
    shutil.copy(moved / "models" / "affine.npz", moved / "models" / "drnn.npz")
    assert _experiment(tiny_dataset, moved) == 0
    assert "drnn.npz: missing or changed since it was trained" in capsys.readouterr().err
    from vodrnn.drnn.correctors import load_corrector
    from vodrnn.drnn.model import DRNN
    assert isinstance(load_corrector(moved / "models" / "drnn.npz", expected="drnn"), DRNN)
    # a garbage record, a truncated model, a corrupt VO log: rebuilt with a notice
    (moved / "models" / "drnn.json").write_text("{garbage")
    data = (moved / "models" / "affine.npz").read_bytes()
    (moved / "models" / "affine.npz").write_bytes(data[: len(data) // 2])
    (moved / "logs" / "10.npz").write_bytes(b"\x00" * 100)
    assert _experiment(tiny_dataset, moved) == 0
    err = capsys.readouterr().err
    assert "drnn.json: not a training record; training drnn again" in err
    assert "affine.npz: missing or changed since it was trained" in err
    assert "10.npz: not a VO log (not an .npz archive); running the VO on 10 again" in err
    assert "Traceback" not in err
    again = json.loads((moved / "results.json").read_text())
    assert again["test_parts"]["07"] == results["test_parts"]["07"]  # deterministic rebuild
    assert (moved / "logs" / "07.npz").stat().st_mtime_ns == stamps["07.npz"]

    # another VO configuration: the logs are made again, with a notice
    (tiny_dataset / "other.toml").write_text(TINY.replace('detector = "klt"', 'n_features = 800'))
    assert main(["experiment", "--dataset", str(tiny_dataset / "kitti"), "--config",
                 str(tiny_dataset / "other.toml"), "--out", str(moved), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert "07.npz: made with vo.n_features 1500 -> 800; running the VO on 07 again" in err, err


@pytest.mark.slow
def test_train_and_correct_commands_on_a_run_folder(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["vo", "--dataset", str(tiny_dataset / "kitti"), "--seq", "07", "10", "--workers", "1",
                 "--out", str(out)]) == 0
    model = tmp_path / "model"  # no suffix: the file is written exactly there
    assert main(["train", "--runs", str(out), "--gt", str(tiny_dataset / "kitti" / "poses"), "--split",
                 str(tiny_dataset / "tiny_split.toml"), "--epochs", "4", "--model", str(model)]) == 0
    printed = capsys.readouterr().out
    assert "ran all 4 epochs" in printed or "stopped in epoch" in printed
    assert model.is_file()
    assert main(["correct", "--runs", str(out), "--model", str(model)]) == 0
    assert (out / "drnn_poses" / "07.txt").is_file()
    data = model.read_bytes()
    model.write_bytes(data[:-200])
    assert main(["correct", "--runs", str(out), "--model", str(model)]) == 2
    one_line_error(capsys, "model: truncated or corrupt model file")
    assert main(["correct", "--runs", str(tmp_path / "empty"), "--model", str(tmp_path / "none.npz")]) == 2
    one_line_error(capsys, "none.npz: model file not found")


def test_moment_correctors_refuse_logs_without_moments(tmp_path):
    from vodrnn.drnn.correctors import make_corrector
    from vodrnn.errors import InputError
    from vodrnn.run.correct import correct_logs
    from vodrnn.run.layout import RunFolder

    assert make_corrector("drnn").needs_moments and not make_corrector("drnn3").needs_moments
    assert not make_corrector("affine").needs_moments and not make_corrector("affine_drift").needs_moments
    with pytest.raises(InputError, match="reads the feature moments"):
        correct_logs(RunFolder(tmp_path), {}, make_corrector("drnn_robust"), has_moments=False)


def test_early_stop_is_said_in_words_and_noticed(tmp_path):
    from vodrnn.drnn.correctors import describe_fit
    from vodrnn.drnn.inputs import TrainingSet
    from vodrnn.run.layout import RunFolder
    from vodrnn.run.train import train_correctors

    assert describe_fit({"status": 2, "epochs": 1094, "message": "mu exceeded mu_max"}) == \
        "stopped in epoch 1094: no step lowered the objective (mu above 1e10)"
    assert describe_fit({"status": 0, "epochs": 300, "message": "maximum number of epochs reached"}) == \
        "ran all 300 epochs"
    # a robust fit's last reweighting pass ran its share, an earlier one stopped before its own
    assert describe_fit({"status": 0, "epochs": 110, "epochs_asked": 150, "message": "maximum number of epochs "
                         "reached"}) == "ran 110 of its 150 epochs (an earlier reweighting pass stopped before its share)"
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(0)
    X = rng.normal(size=(805, 11)) * 0.01
    data = TrainingSet(X, rng.normal(size=(805, 3)) * 0.01, np.zeros(805, dtype=np.int64))  # noise: stops early
    notices: list[str] = []
    with threadpool_limits(1):
        models, records = train_correctors(RunFolder(tmp_path), ("drnn3",), {"epochs": 300}, data, workers=1,
                                           notice=notices.append)
    assert records["drnn3"]["epochs"] < 300 and records["drnn3"]["stop"].startswith("stopped in epoch")
    assert notices == [f"drnn3: {records['drnn3']['stop']}"]
    again, records = train_correctors(RunFolder(tmp_path), ("drnn3",), {"epochs": 300}, data, workers=1)
    assert records["drnn3"]["reused"] and np.array_equal(again["drnn3"].predict(X), models["drnn3"].predict(X))
    # with a progress display, the item ends where the fit stopped, saying why (not "stopped at 41/300"
    # until the stage ends, with the reason in a separate line)
    reports: list[tuple] = []
    notices.clear()
    with threadpool_limits(1):
        train_correctors(RunFolder(tmp_path / "shown"), ("drnn3",), {"epochs": 300}, data, workers=1,
                         notice=notices.append, progress=lambda *a: reports.append(a))
    label, done, total = reports[-2]  # drnn3 is validated: its folds' epochs come before the fit's
    assert label.startswith("drnn3") and done < total
    assert reports[-1] == (label, done, total, records["drnn3"]["stop"])
    assert notices == []
    # a callback of three arguments (written before progress had messages) is not given one: the notice says it
    def three(label: str, done: int, total: int) -> None:
        reports.append((label, done, total))
    with threadpool_limits(1):
        train_correctors(RunFolder(tmp_path / "old"), ("drnn3",), {"epochs": 300}, data, workers=1,
                         notice=notices.append, progress=three)
    assert notices == [f"drnn3: {records['drnn3']['stop']}"] and len(reports[-1]) == 3


def test_outputs_are_checked_before_any_work_and_bad_input_leaves_no_folder(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti")
    out = tmp_path / "o"
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--frames", "40:60", "--out", str(out)]) == 2
    one_line_error(capsys, "ask for frames outside")
    assert not out.exists()
    (tmp_path / "poses.txt").write_text("")
    assert main(["correct", "--est", str(tmp_path), "--model", str(tmp_path / "none.npz"),
                 "--out", str(tmp_path / "poses.txt")]) == 2
    one_line_error(capsys, "--out " + str(tmp_path / "poses.txt") + ": is a file; give a folder")
    (root / "poses" / "06.txt").unlink()
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(out)]) == 2
    one_line_error(capsys, "06.txt: ground truth not found (the step lengths come from it")
    assert not out.exists()


def test_dangling_image_link_is_one_line(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti")
    image = sorted((root / "sequences" / "06" / "image_0").glob("*.png"))[2]
    image.unlink()
    image.symlink_to(tmp_path / "gone.png")
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, f"{image}: cannot read image (No such file or directory)")


@pytest.mark.parametrize("argv, needle", [
    (["vo", "--dataset", "d", "--seq", "06", "--frames", "40:20", "--out", "o"], "argument --frames: need 0 <= A < B"),
    (["eval", "--gt", "g", "--est", "e", "--align", "9dof"], "argument --align: invalid choice: '9dof'"),
    (["vo"], "the following arguments are required: --dataset, --seq, --out"),
    (["frob"], "invalid choice: 'frob'"),
    (["vo", "--dataset", "d", "--seq", "06", "--out", "o", "--bogus"],  # was said by vodrnn, not vodrnn vo
     "vodrnn vo: error: unrecognized arguments: --bogus (options: vodrnn vo --help)"),
    (["--bogus", "vo", "--dataset", "d", "--seq", "06", "--out", "o"],
     "vodrnn: error: unrecognized arguments: --bogus (options: vodrnn --help)"),
])
def test_argument_errors_are_one_line_too(capsys, argv, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "usage:" not in err, err  # argparse's usage block is not printed
    assert needle in err and err.rstrip().endswith("--help)")


def test_correct_runs_refuses_times(tmp_path, capsys):
    # --times dates TUM trajectories of --est; with --runs it was ignored without a word (exit 0)
    assert main(["correct", "--runs", str(tmp_path), "--model", str(tmp_path / "m.npz"), "--times", str(tmp_path)]) == 2
    one_line_error(capsys, "--times goes with --est")


@pytest.mark.parametrize("name", ["drnn", "affine"])
@pytest.mark.parametrize("edit, message", [
    (lambda h, a: ({**h, "fit_info": {**h["fit_info"], "shrink": "x"}}, a), "bad .*header"),
    (lambda h, a: ({**h, "fit_info": {**h["fit_info"], "shrink": float("nan")}}, a), "shrink nan is not a number in"),
    (lambda h, a: ({**h, "fit_info": [1, 2]}, a), "bad .*header"),
    (lambda h, a: (h, {k: v.astype(str) for k, v in a.items()}), "not numbers"),
])
def test_edited_model_files_are_one_line(tmp_path, capsys, name, edit, message):
    from vodrnn.drnn._store import MODEL_FORMAT
    from vodrnn.drnn.correctors import make_corrector
    from vodrnn.store import load_npz, save_npz

    rng = np.random.default_rng(0)
    X = rng.normal(0, 1e-2, (60, 11))
    make_corrector(name, epochs=2).fit(X, 0.9 * X[:, :3]).save(tmp_path / "m.npz")
    header, arrays = load_npz(tmp_path / "m.npz", MODEL_FORMAT, "model")
    header.pop("format")
    save_npz(tmp_path / "edited.npz", MODEL_FORMAT, *edit(header, arrays))
    (tmp_path / "logs").mkdir()
    # were: a traceback and exit 1, or (a NaN shrink) a trajectory of NaN written with exit 0
    assert main(["correct", "--runs", str(tmp_path), "--model", str(tmp_path / "edited.npz")]) == 2
    assert re.search(message, one_line_error(capsys, "edited.npz: "))


def test_a_network_whose_output_gain_is_zero_is_refused(tmp_path):
    from vodrnn.drnn._store import MODEL_FORMAT
    from vodrnn.drnn.correctors import load_corrector, make_corrector
    from vodrnn.errors import InputError
    from vodrnn.store import load_npz, save_npz

    rng = np.random.default_rng(0)
    X = rng.normal(0, 1e-2, (60, 11))
    make_corrector("drnn", epochs=2).fit(X, 0.9 * X[:, :3]).save(tmp_path / "m.npz")
    header, arrays = load_npz(tmp_path / "m.npz", MODEL_FORMAT, "model")
    header.pop("format")
    save_npz(tmp_path / "zero.npz", MODEL_FORMAT, header, {**arrays, "y_gain": np.zeros(3)})
    with pytest.raises(InputError, match="'y_gain' missing, not numbers, non-finite or zero"):
        load_corrector(tmp_path / "zero.npz")  # was: every prediction inf


@pytest.mark.parametrize("seq", ["06/", "../06", "/tmp/06", "6 "])
def test_a_sequence_name_is_not_a_path(tmp_path, capsys, seq):
    root = make_dataset(tmp_path / "kitti")
    # was: files written outside OUT/logs (an absolute name: into the dataset itself)
    assert main(["vo", "--dataset", str(root), "--seq", seq, "--scale", "camera-height",
                 "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, f"--seq {seq!r}: a sequence name is letters, digits, _ or -")
    assert not (tmp_path / "o").exists() and sorted(p.name for p in (root / "sequences").iterdir()) == ["06"]
    assert main(["vo", "--dataset", str(root), "--seq", "6", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "sequences/6: sequence folder not found (sequences there: 06)")


def _rewrite(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("spoil, message", [
    (lambda p: _rewrite(p, cv2.imencode(".jpg", np.zeros((48, 64), np.uint8))[1].tobytes()),
     "not a PNG image"),
    (lambda p: _rewrite(p, b""), "not a PNG image"),
    (lambda p: _rewrite(p, p.read_bytes()[:-20]), "truncated PNG (no IEND chunk at its end)"),
    (lambda p: cv2.imwrite(str(p), np.zeros((48, 64), np.uint16)), "a 16-bit PNG; the VO reads images of up to 8 bits"),
])
def test_an_image_that_cannot_be_read_whole_is_found_before_any_work(tmp_path, capsys, spoil, message):
    root = make_dataset(tmp_path / "kitti")
    image = root / "sequences" / "06" / "image_0" / "000003.png"
    spoil(image)
    # were: found when decoded, mid-run (a JPEG of another size: a traceback), or never (16 bits: >> 8)
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, f"{image}: {message}")
    assert not (tmp_path / "o").exists()


def test_every_png_of_up_to_8_bits_is_an_image(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti", black=False)
    images = sorted((root / "sequences" / "06" / "image_0").glob("*.png"))
    gray = cv2.imread(str(images[1]), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(images[1]), cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR))  # 8-bit colour
    cv2.imwrite(str(images[2]), (gray > 127).astype(np.uint8), [cv2.IMWRITE_PNG_BILEVEL, 1])  # 1 bit
    images[3].write_bytes(images[3].read_bytes() + b"appended by some tool")  # bytes after IEND
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 0
    capsys.readouterr()


def test_calibration_and_times_that_do_not_fit_are_refused(tmp_path, capsys):
    root = make_dataset(tmp_path / "kitti")
    calib = root / "sequences" / "06" / "calib.txt"
    calib.write_text(CALIB + CALIB.replace(" 100 ", " 50 "))  # which focal length was meant?
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, f"{calib}:2: P0 given again (first on line 1)")
    calib.write_text(CALIB)
    (root / "sequences" / "06" / "image_0" / "000006.png").mkdir()
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "000006.png: a folder, not an image")
    (root / "sequences" / "06" / "image_0" / "000006.png").rmdir()
    for image in (root / "sequences" / "06" / "image_0").glob("*.png"):  # 20x10 px: cx, cy outside
        cv2.imwrite(str(image), np.zeros((10, 20), np.uint8))
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "calib.txt: principal point (", ") px is outside the 20x10 px images of")
    times = root / "sequences" / "06" / "times.txt"
    times.write_text("0.0\n0.1\n0.2\n0.15\n0.4\n0.5\n")
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, f"{times}:4: 0.15 s does not follow 0.2 s (timestamps must increase)")


@pytest.mark.parametrize("make", ["file as logs", "folder as trajectory"])
def test_run_subfolders_that_cannot_be_written_are_found_before_any_work(tmp_path, capsys, make):
    root = make_dataset(tmp_path / "kitti", black=False)
    out = tmp_path / "o"
    (out / "vo_poses").mkdir(parents=True)
    if make == "file as logs":
        (out / "logs").write_text("")
    else:
        (out / "vo_poses" / "06.txt").mkdir()
    # were: a traceback after the VO had run (and a trajectory left without its log)
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--out", str(out)]) == 2
    line = one_line_error(capsys, str(out))
    assert ("is a file; give a folder" if make == "file as logs" else "is a folder; give a file name") in line
    assert [p for p in out.rglob("*") if p.is_file()] == ([out / "logs"] if make == "file as logs" else [])  # no work


def test_configuration_messages_name_what_is_wrong(tmp_path, capsys):
    (tmp_path / "c.toml").write_text('split = "nope.toml"\n')
    assert main(["experiment", "--dataset", str(tmp_path), "--config", str(tmp_path / "c.toml"),
                 "--out", str(tmp_path / "o")]) == 2  # was only "nope.toml: cannot read split file"
    one_line_error(capsys, "c.toml: split = 'nope.toml': ", "nope.toml: cannot read split file")
    assert main(["experiment", "--dataset", str(tmp_path), "--config", "demo_split", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "demo_split: configuration not found (shipped ones: demo, paper)")  # was read as one
    (tmp_path / "d.toml").write_text('[demo]\n[[demo.stretch]]\ntrajectroy = "07"\nframes = [0, 40]\n')
    assert main(["demo", "--config", str(tmp_path / "d.toml"), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "[[demo.stretch]] 1 unknown key 'trajectroy' (did you mean 'trajectory'?)")
    assert main(["synth", "--kitti-trajectory", "7", "--seq", "07", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "no shipped KITTI trajectory '7' (known: 00-10); did you mean '07'?")
    assert not (tmp_path / "o").exists()


def test_a_demo_nuisance_file_that_cannot_be_read_names_the_configuration(tmp_path, capsys):
    (tmp_path / "d.toml").write_text('[demo]\nnuisance = "nope.toml"\n[[demo.stretch]]\ntrajectory = "07"\n'
                                     'frames = [0, 40]\n')
    assert main(["demo", "--config", str(tmp_path / "d.toml"), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "d.toml: [demo] nuisance = 'nope.toml': ", "nope.toml: nuisance file not found")
