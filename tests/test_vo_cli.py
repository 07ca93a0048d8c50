"""``vodrnn vo`` and the VO stage of the run layer on a few frames of the real snippet."""

import shutil

import numpy as np
import pytest

from vodrnn.cli import main
from vodrnn.datasets.kitti import Sequence, read_pose_file, read_poses
from vodrnn.errors import InputError
from vodrnn.frames import FrameRange
from vodrnn.run.layout import RunFolder
from vodrnn.run.sources import KittiSource
from vodrnn.run.vo import run_vo as run_stage
from vodrnn.vo.config import PRESETS, VOConfig
from vodrnn.vo.log import VOLog
from vodrnn.vo.pipeline import MonocularVO


def log_path(out, seq):
    return RunFolder(out).log(seq)


def poses_path(out, seq):
    return RunFolder(out).vo_poses(seq)


def run_vo(root, seq, config, out, frames=None, progress=None):
    """One sequence through the VO stage, in this process."""
    report = None if progress is None else (lambda s, d, t: progress(d, t))
    return run_stage(KittiSource(root, [seq]), {seq: frames}, config, RunFolder(out), 1, report)[seq]


@pytest.fixture()
def small_root(kitti_snippet, tmp_path):
    real_snippet = kitti_snippet  # real frames where ../shared has them, else synthetic ones
    """A copy of the first 6 frames of the snippet, as sequences 06 and 16."""
    root = tmp_path / "kitti"
    for name in ("06", "16"):
        src, dst = real_snippet / "sequences" / "06", root / "sequences" / name
        (dst / "image_0").mkdir(parents=True)
        shutil.copy(src / "calib.txt", dst / "calib.txt")
        for i in range(6):
            shutil.copy(src / "image_0" / f"{i:06d}.png", dst / "image_0" / f"{i:06d}.png")
        (dst / "times.txt").write_text("".join(f"{0.1 * i:.1f}\n" for i in range(6)))
        (root / "poses").mkdir(exist_ok=True)
        lines = (real_snippet / "poses" / "06.txt").read_text().splitlines()[:6]
        (root / "poses" / f"{name}.txt").write_text("\n".join(lines) + "\n")
    return root


def test_cli_writes_logs_and_kitti_poses(small_root, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["vo", "--dataset", str(small_root), "--seq", "06", "16", "--frames", "1:5",
                 "--out", str(out)]) == 0
    gt = read_poses(small_root / "poses" / "06.txt")
    for seq in ("06", "16"):
        log = VOLog.load(log_path(out, seq))
        assert list(log.frames) == [1, 2, 3, 4]
        written = read_pose_file(poses_path(out, seq))
        poses = written.poses
        assert poses.shape == (4, 4, 4) and list(written.frames) == [1, 2, 3, 4]  # eval pairs them right
        assert np.allclose(poses[0], gt[1], atol=1e-8)
        assert np.allclose(poses, log.trajectory(), atol=1e-8)
        assert np.linalg.norm(poses[-1, :3, 3] - gt[4, :3, 3]) < 0.1
    err = capsys.readouterr().err  # one line over both sequences, its total known from the start
    assert "vo: started, 8 frames" in err and "vo: done 8/8 frames in" in err
    # a rerun reuses the logs and writes their trajectories again: a stale one does not survive
    kept = poses_path(out, "06").read_text()
    poses_path(out, "06").write_text("not the log's trajectory\n")
    assert main(["vo", "--dataset", str(small_root), "--seq", "06", "16", "--frames", "1:5",
                 "--out", str(out)]) == 0
    assert poses_path(out, "06").read_text() == kept


def test_cli_detector_and_config_file(small_root, tmp_path):
    cfg = tmp_path / "vo.toml"
    cfg.write_text(VOConfig(n_features=500, ransac_threshold=0.8).to_toml())
    out = tmp_path / "out"
    assert main(["vo", "--dataset", str(small_root), "--seq", "06", "--frames", "0:3", "--detector", "orb",
                 "--config", str(cfg), "--out", str(out)]) == 0
    config = VOConfig.from_dict(VOLog.load(log_path(out, "06")).header["config"])
    assert config == VOConfig(detector="orb", n_features=500, ransac_threshold=0.8)
    assert main(["vo", "--dataset", str(small_root), "--seq", "06", "--frames", "0:3", "--detector", "sift",
                 "--out", str(tmp_path / "sift")]) == 0
    assert VOLog.load(log_path(tmp_path / "sift", "06")).header["config"] == PRESETS["sift"].to_dict()


def test_existing_log_with_same_config_is_reused(small_root, tmp_path):
    out = tmp_path / "out"
    calls = []
    first = run_vo(small_root, "06", VOConfig(), out, frames=FrameRange(0, 4), progress=lambda d, t: calls.append(d))
    assert calls == [1, 2, 3, 4]
    mtime = log_path(out, "06").stat().st_mtime_ns
    again = run_vo(small_root, "06", VOConfig(), out, frames=FrameRange(0, 4), progress=lambda d, t: calls.append(d))
    assert calls == [1, 2, 3, 4] and log_path(out, "06").stat().st_mtime_ns == mtime
    assert np.array_equal(again.rotvec, first.rotvec)
    other = run_vo(small_root, "06", VOConfig(n_features=400), out, frames=FrameRange(0, 4))
    assert other.header["config"]["n_features"] == 400
    assert len(run_vo(small_root, "06", VOConfig(n_features=400), out, frames=FrameRange(0, 3))) == 2


def test_a_log_made_by_other_code_is_made_again_and_says_why(small_root, tmp_path):
    out = tmp_path / "out"
    run_vo(small_root, "06", VOConfig(), out, frames=FrameRange(0, 3))
    log = VOLog.load(log_path(out, "06"))
    log.header.update(fingerprint="of older code", code="0" * 64)
    log.save(log_path(out, "06"))
    notices = []
    run_stage(KittiSource(small_root, ["06"]), {"06": FrameRange(0, 3)}, VOConfig(), RunFolder(out), 1,
              notice=notices.append)
    assert notices == [f"{log_path(out, '06')}: made by another version of vodrnn's code; running the VO on 06 again"]
    assert VOLog.load(log_path(out, "06")).header["code"] != "0" * 64


def test_parallel_runs_match_serial_ones(small_root, tmp_path):
    seen = set()
    done = run_stage(KittiSource(small_root, ["06", "16"]), {"06": FrameRange(0, 4), "16": FrameRange(0, 4)},
                     VOConfig(), RunFolder(tmp_path / "par"), workers=2,
                     progress=lambda seq, d, t: seen.add((seq, d, t)))
    assert sorted(done) == ["06", "16"] and ("06", 4, 4) in seen and ("16", 4, 4) in seen
    serial = run_vo(small_root, "06", VOConfig(), tmp_path / "ser", frames=FrameRange(0, 4))
    parallel = VOLog.load(log_path(tmp_path / "par", "06"))
    assert np.allclose(parallel.rotvec, serial.rotvec, atol=1e-9)
    assert np.array_equal(parallel.status, serial.status)


def test_truncated_image_is_an_error_naming_the_file(small_root, tmp_path, capsys):
    bad = small_root / "sequences" / "06" / "image_0" / "000003.png"
    bad.write_bytes(bad.read_bytes()[:200])
    code = main(["vo", "--dataset", str(small_root), "--seq", "06", "--workers", "1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "000003.png" in err and "Traceback" not in err


def test_an_image_edited_to_the_same_size_runs_the_vo_again(small_root, tmp_path):
    import cv2

    image = small_root / "sequences" / "06" / "image_0" / "000002.png"
    pixels = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
    stored = [cv2.IMWRITE_PNG_COMPRESSION, 0]  # uncompressed: any edit keeps the file's size
    cv2.imwrite(str(image), pixels, stored)
    out = tmp_path / "out"
    first = run_vo(small_root, "06", VOConfig(), out, frames=FrameRange(0, 4))
    size = image.stat().st_size
    edited = pixels.copy()
    edited[:40, :40] = 255 - edited[:40, :40]  # a corner inverted
    cv2.imwrite(str(image), edited, stored)
    assert image.stat().st_size == size
    notices = []
    # was reused without a word: the images were known by their names and sizes only
    again = run_stage(KittiSource(small_root, ["06"]), {"06": FrameRange(0, 4)}, VOConfig(), RunFolder(out), 1,
                      notice=notices.append)["06"]
    assert len(notices) == 1 and "source.images" in notices[0] and "running the VO on 06 again" in notices[0]
    assert not np.array_equal(again.rotvec, first.rotvec)
    copy = tmp_path / "copy"  # a copied dataset (other files, the same bytes) is the same input
    shutil.copytree(small_root, copy)
    notices.clear()
    reused = run_stage(KittiSource(copy, ["06"]), {"06": FrameRange(0, 4)}, VOConfig(), RunFolder(out), 1,
                       notice=notices.append)["06"]
    assert notices == [f"VO log of 06 reused from {out / 'logs'} (the same inputs and options)"]
    assert np.array_equal(reused.rotvec, again.rotvec)


def test_missing_image_after_listing_is_reported(small_root, tmp_path):
    seq = Sequence(small_root, "06")
    seq.image_paths[2].unlink()
    with pytest.raises(InputError, match="000002.png"):
        MonocularVO(seq.calibration).run(seq)


def test_bad_frames_and_config_are_input_errors(small_root, tmp_path):
    with pytest.raises(InputError, match="--frames"):
        FrameRange.parse("3")
    with pytest.raises(InputError, match=r"frames 5:9 ask for frames outside the 6 there are \(frames 0:6\)"):
        run_vo(small_root, "06", VOConfig(), tmp_path, frames=FrameRange(5, 9))
    bad = tmp_path / "bad.toml"
    bad.write_text('detector = "surf"\n')
    with pytest.raises(InputError, match="bad.toml"):
        VOConfig.from_toml(bad)
    bad.write_text("n_feature = 3\n")
    with pytest.raises(InputError, match="unknown key 'n_feature' \\(did you mean 'n_features'\\?\\)"):
        VOConfig.from_toml(bad)
