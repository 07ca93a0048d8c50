"""Monocular scale from the camera height: the road fit, the speed filter, the option, the log."""

import shutil

import cv2
import numpy as np
import pytest

from vodrnn.cli import main
from vodrnn.datasets.kitti import Sequence
from vodrnn.errors import InputError
from vodrnn.geometry import relative_poses, rotvec_to_matrix
from vodrnn.run.layout import RunFolder
from vodrnn.vo.config import VOConfig
from vodrnn.vo.ground import DOWN, fit_road
from vodrnn.vo.log import VOLog
from vodrnn.vo.pipeline import MonocularVO
from vodrnn.vo.road import road_region
from vodrnn.vo.scale import CameraHeightScale, ConstantScale, ScaleSource, fill_start

K = np.array([[707.0912, 0.0, 601.8873], [0.0, 707.0912, 183.1104], [0.0, 0.0, 1.0]])


def road_pair(step, normal, height=1.65, n=150, above=0, seed=0):
    """Pixels of road points (and ``above`` points 0.5 m above the road) in two frames.

    The camera moves by ``step`` [m] along a direction slightly off its axis while turning.
    Returns prev, cur, recoverPose's R and unit t.
    """
    rng = np.random.default_rng(seed)
    Z, X = rng.uniform(6, 25, n + above), rng.uniform(-1.8, 1.8, n + above)
    lift = np.r_[np.zeros(n), np.full(above, 0.5)]
    Y = (height - lift - normal[0] * X - normal[2] * Z) / normal[1]
    P0 = np.c_[X, Y, Z]
    R_rel = rotvec_to_matrix(np.array([0.001, 0.02, 0.0005]))
    d = np.array([0.02, -0.015, 1.0])
    d /= np.linalg.norm(d)
    R = R_rel.T
    t = -R @ (R_rel @ (d * step))
    P1 = P0 @ R.T + t
    px0, px1 = P0 @ K.T, P1 @ K.T
    return px0[:, :2] / px0[:, 2:], px1[:, :2] / px1[:, 2:], R, t / np.linalg.norm(t)


def tilted(deg):
    a = np.radians(deg)
    return np.array([0.0, np.cos(a), np.sin(a)])


def test_road_fit_recovers_step_and_normal_exactly():
    normal = tilted(1.2)
    prev, cur, R, t = road_pair(1.1, normal)
    fit = fit_road(prev, cur, K, R, t, 1.65, normal)
    assert fit.step == pytest.approx(1.1, rel=1e-9)
    assert np.allclose(fit.normal, normal, atol=1e-9)
    # a wrong prior normal biases the step but the free normal is still exact: the filter uses it
    off = fit_road(prev, cur, K, R, t, 1.65, DOWN)
    assert abs(off.step / 1.1 - 1) > 0.05
    assert np.allclose(off.normal, normal, atol=1e-6)


def test_road_fit_ignores_points_above_the_road_and_noise():
    normal = tilted(1.0)
    prev, cur, R, t = road_pair(1.2, normal, above=30)
    cur = cur + np.random.default_rng(1).normal(0, 0.2, cur.shape)
    fit = fit_road(prev, cur, K, R, t, 1.65, normal, step=1.0)
    assert fit.step == pytest.approx(1.2, rel=0.02)
    assert fit.n_inliers <= 150 + 3  # the lifted points are (nearly all) rejected


def test_road_fit_needs_road_points():
    prev, cur, R, t = road_pair(1.0, DOWN, n=5)
    assert fit_road(prev, cur, K, R, t, 1.65, DOWN) is None
    sky = np.c_[np.linspace(100, 1100, 50), np.full(50, 60.0)]  # above the horizon
    assert fit_road(sky, sky + 1, K, R, t, 1.65, DOWN) is None


def started_filter():
    """A camera-height filter started on a blank frame, and a gentle turn: rotation vector, direction."""
    f = CameraHeightScale(K)
    blank = np.zeros((370, 1226), np.uint8)
    f.start(blank)
    d = np.array([0.02, -0.015, 1.0])
    return f, blank, np.array([0.001, 0.02, 0.0005]), d / np.linalg.norm(d)


def driven_filter(step, pairs, normal):
    """:func:`started_filter` after ``pairs`` pairs of road at ``step`` [m] a frame."""
    f, blank, rv, d = started_filter()
    for k in range(pairs):
        prev, cur, _, _ = road_pair(step, normal, seed=k)
        f.update(blank, prev, cur, rv, d, True)
    return f, blank, rv, d


def test_filter_keeps_the_speed_without_road_and_rejects_a_jump():
    normal = tilted(1.0)
    f, blank, rv, d = started_filter()
    steps = []
    for k in range(8):
        prev, cur, _, _ = road_pair(1.0 + 0.01 * k, normal, seed=k)
        steps.append(f.update(blank, prev, cur, rv, d, True))
    assert all(s.source == ScaleSource.ROAD for s in steps)
    assert steps[-1].scale == pytest.approx(1.07, rel=0.02)
    none = f.update(blank, np.zeros((0, 2)), np.zeros((0, 2)), rv, d, False)
    assert none.source == ScaleSource.PREDICTED and none.scale == pytest.approx(steps[-1].scale)
    assert none.confidence < steps[-1].confidence
    prev, cur, _, _ = road_pair(2.0, normal, seed=9)  # 2 m in one frame: a car taken for the road
    jump = f.update(blank, prev, cur, rv, d, True)
    assert jump.source == ScaleSource.PREDICTED and jump.scale == pytest.approx(steps[-1].scale)


def test_scale_option_parsing_and_stable_default_dict():
    assert "scale" not in VOConfig().to_dict() and "camera_height" not in VOConfig().to_dict()
    c = VOConfig(scale="camera-height=1.7")
    assert (c.scale, c.camera_height) == ("camera-height", 1.7)
    assert VOConfig.from_dict(c.to_dict()) == c
    assert VOConfig(scale="camera-height").camera_height == 1.65
    for bad in ("lidar", "gt=2", "camera-height=abc", "camera-height=0"):
        with pytest.raises(ValueError):
            VOConfig(scale=bad)
    # replacing the scale with a height replaces the height (it was refused as two heights)
    assert VOConfig(camera_height=1.5).replace(scale="camera-height=1.7").camera_height == 1.7
    with pytest.raises(ValueError, match="camera_height 'x' must be a number"):  # not "two camera heights"
        VOConfig(scale="camera-height=1.5", camera_height="x")


def test_toml_scale_and_bad_value_names_the_file(tmp_path):
    path = tmp_path / "vo.toml"
    path.write_text('[vo]\nscale = "camera-height"\ncamera_height = 1.5\n')
    assert VOConfig.from_toml(path) == VOConfig(scale="camera-height", camera_height=1.5)
    path.write_text('[vo]\nscale = "camera-height=2"\ncamera_height = 1.5\n')  # 2 was used without a word
    with pytest.raises(InputError, match="give two camera heights"):
        VOConfig.from_toml(path)
    path.write_text('[vo]\nscale = "sonar"\n')
    with pytest.raises(InputError, match=str(path)):
        VOConfig.from_toml(path)


@pytest.fixture(scope="module")
def seq(real_snippet):
    return Sequence(real_snippet, "06")


@pytest.fixture(scope="module")
def any_seq(kitti_snippet):
    """06 from the real snippet, or its synthetic stand-in where ../shared is absent."""
    return Sequence(kitti_snippet, "06")


def test_real_snippet_without_ground_truth(seq):
    """Loose regression bounds on the 51 real frames (the targets are measured in benchmarks/scale.py)."""
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    log = vo.run_stream((seq.image(i) for i in range(len(seq))), range(len(seq)), "06", {"test": 1})
    gt = np.linalg.norm(relative_poses(seq.poses)[:, :3, 3], axis=1)
    err = log.scale / gt - 1
    assert abs(log.scale.sum() / gt.sum() - 1) < 0.05
    assert np.median(np.abs(err)) < 0.05
    assert log.header["scale"] == "camera_height" and log.header["camera_height_m"] == 1.65
    assert np.all(np.isin(log.scale_source, [ScaleSource.ROAD, ScaleSource.PREDICTED]))
    assert np.mean(log.scale_source == ScaleSource.ROAD) > 0.8
    assert np.all((log.scale_confidence >= 0) & (log.scale_confidence <= 1))


def test_frames_without_road_keep_the_speed_and_say_so(seq):
    images = [seq.image(i) for i in range(20)]
    black, wall = np.zeros_like(images[0]), np.full_like(images[0], 128)
    stream = images[:12] + [black, wall] + images[14:]
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    results = [vo.step(im) for im in stream]
    steps = np.array([r.scale for r in results[1:]])
    source = np.array([r.scale_source for r in results[1:]])
    # pairs 11->black, black->wall, wall->14 have no road: predicted, at the speed before
    assert list(source[11:14]) == [ScaleSource.PREDICTED] * 3
    assert np.allclose(steps[11:14], steps[10], rtol=0.02)
    assert np.all(np.abs(steps / 1.19 - 1) < 0.15)  # the car drives at ~1.19 m a frame throughout
    assert source[-1] == ScaleSource.ROAD


def test_gt_scale_logs_source_and_old_logs_still_load(any_seq, tmp_path):
    seq = any_seq
    log = MonocularVO(seq.calibration).run(seq, frames=range(0, 4))
    assert np.all(log.scale_source == ScaleSource.GROUND_TRUTH) and np.all(log.scale_confidence == 1)
    log.save(tmp_path / "new.npz")
    with np.load(tmp_path / "new.npz") as data:
        old = {k: data[k] for k in data.files if k not in ("scale_source", "scale_confidence")}
    np.savez(tmp_path / "old.npz", **old)
    back = VOLog.load(tmp_path / "old.npz")
    assert np.array_equal(back.scale_source, log.scale_source)
    assert np.array_equal(back.scale_confidence, log.scale_confidence)
    with pytest.raises(ValueError, match="camera-height"):
        MonocularVO(seq.calibration, VOConfig(scale="camera-height")).run(seq, frames=range(0, 3),
                                                                          scale=ConstantScale())


def test_cli_scale_option(kitti_snippet, tmp_path, capsys):
    root = tmp_path / "kitti"
    dst = root / "sequences" / "06"
    (dst / "image_0").mkdir(parents=True)
    src = kitti_snippet / "sequences" / "06"
    shutil.copy(src / "calib.txt", dst / "calib.txt")
    for i in range(8):
        shutil.copy(src / "image_0" / f"{i:06d}.png", dst / "image_0" / f"{i:06d}.png")
    (dst / "times.txt").write_text("".join(f"{0.1 * i:.1f}\n" for i in range(8)))
    out = tmp_path / "out"
    config = tmp_path / "vo.toml"
    config.write_text('scale = "camera-height"\ncamera_height = 1.5\n')
    # the option's height replaces the file's
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--scale", "camera-height=1.7",
                 "--config", str(config), "--out", str(out), "--workers", "1"]) == 0
    log = VOLog.load(RunFolder(out).log("06"))
    assert log.header["scale"] == "camera_height" and log.header["camera_height_m"] == 1.7
    assert log.header["config"]["scale"] == "camera-height"  # the options are part of the cache key
    assert log.header["config"]["camera_height"] == 1.7
    assert main(["vo", "--dataset", str(root), "--seq", "06", "--scale", "sonar", "--out", str(out)]) == 2
    assert "--scale" in capsys.readouterr().err


def test_road_homography_maps_road_pixels_between_frames():
    from vodrnn.vo.ground import road_homography

    normal = tilted(1.0)
    prev, cur, R, t = road_pair(1.3, normal)
    H = road_homography(K, R, t * 1.3, normal, 1.65)
    mapped = prev @ H[:, :2].T + H[:, 2]
    assert np.allclose(mapped[:, :2] / mapped[:, 2:], cur, atol=1e-6)


def test_filter_recovers_from_a_bad_start():
    normal = tilted(1.0)
    f, blank, rv, d = started_filter()
    prev, cur, _, _ = road_pair(0.4, normal)  # a first pair that measures 0.4 m
    f.update(blank, prev, cur, rv, d, True)
    steps = []
    for k in range(20):  # then 1.2 m a frame, too far from the filter for its gate
        prev, cur, _, _ = road_pair(1.2, normal, seed=k + 1)
        steps.append(f.update(blank, prev, cur, rv, d, True))
    assert steps[0].source == ScaleSource.PREDICTED
    assert steps[-1].source == ScaleSource.ROAD and steps[-1].scale == pytest.approx(1.2, rel=0.02)


def test_first_step_on_a_camera_pitched_against_the_road():
    # the camera looks 1 deg down more than its axis says: the down axis as the road normal made
    # the first step 11 % long (10-16 % on the real snippet); the direction of travel fixes the pitch
    f, blank, rv, d = started_filter()
    prev, cur, _, _ = road_pair(1.2, tilted(1.0))
    first = f.update(blank, prev, cur, rv, d, True)
    assert first.source == ScaleSource.ROAD and first.scale == pytest.approx(1.2, rel=0.02)


def test_a_road_that_does_not_move_does_not_start_the_filter():
    # a car ahead at our speed covers the lane: its texture measures ~0 m; the VO saw parallax
    f, blank, rv, d = started_filter()
    for k in range(3):
        prev, cur, _, _ = road_pair(0.005, tilted(1.0), seed=k)
        still = f.update(blank, prev, cur, rv, d, True)
        assert still.source == ScaleSource.PREDICTED and still.scale == 0.0 and still.confidence == 0.0
    assert f.road_still_at_start  # the car may have stood: a whole run's log does not fill these pairs
    prev, cur, _, _ = road_pair(1.2, tilted(1.0), seed=5)  # the road appears: taken at once
    road = f.update(blank, prev, cur, rv, d, True)
    assert road.source == ScaleSource.ROAD and road.scale == pytest.approx(1.2, rel=0.02)


def test_directions_of_pairs_without_road_do_not_tilt_the_normal():
    # a car ahead covers the lane: its road measurements are rejected, and its features bias the
    # VO's direction of travel, which must not enter the road normal (the steps after it ran 4 % long)
    normal = tilted(1.0)
    f, blank, rv, d = driven_filter(1.2, 10, normal)
    before = f.normal.copy()
    biased = rotvec_to_matrix(np.array([np.radians(3.0), 0.0, 0.0])) @ d  # 3 deg of pitch
    for k in range(CameraHeightScale.RESTART_AFTER - 1):  # (as many in a row would restart the filter)
        prev, cur, _, _ = road_pair(2.5, normal, seed=20 + k)  # far off the speed: rejected
        assert f.update(blank, prev, cur, rv, biased, True).source == ScaleSource.PREDICTED
    prev, cur, _, _ = road_pair(1.2, normal, seed=40)
    assert f.update(blank, prev, cur, rv, d, True).source == ScaleSource.ROAD
    assert np.degrees(np.arccos(min(f.normal @ before, 1.0))) < 0.05


def test_fill_start_gives_the_first_pairs_the_first_measured_step():
    P, R, S = ScaleSource.PREDICTED, ScaleSource.ROAD, ScaleSource.STANDSTILL
    steps, sources = np.array([0.0, 0.0, 0.0, 1.1, 1.2, 0.0]), np.array([P, P, P, R, R, P])
    fill_start(steps, sources, np.array([False, True, True, True, True, True]))  # pair 0: VO failed
    assert steps.tolist() == [0.0, 1.1, 1.1, 1.1, 1.2, 0.0] and sources.tolist() == [P, P, P, R, R, P]
    after_standstill = np.array([0.0, 0.0, 0.9])  # a car starting from rest: its 0 m may be right
    fill_start(after_standstill, np.array([S, P, R]), np.ones(3, bool))
    assert after_standstill.tolist() == [0.0, 0.0, 0.9]
    never = np.zeros(3)  # no road measured at all: nothing to fill from
    fill_start(never, np.array([P, P, P]), np.ones(3, bool))
    assert never.tolist() == [0.0, 0.0, 0.0]


def covered(image, texture, box, zoom=1.0):
    """``image`` with the lane of ``box`` (and 40 rows above it) covered by ``texture`` zoomed
    by ``zoom`` about the image centre: a car ahead (zoom 1: at our speed; > 1: we close in)."""
    h, w = image.shape
    H = np.array([[zoom, 0, w / 2 * (1 - zoom)], [0, zoom, h / 2 * (1 - zoom)], [0, 0, 1]])
    tex = cv2.warpPerspective(texture, H, (w, h), borderMode=cv2.BORDER_REFLECT)
    x0, y0, x1, _ = box
    xa, xb = max(int(x0 + 0.15 * (x1 - x0) - 150), 0), int(x0 + 0.85 * (x1 - x0) + 150)
    out = image.copy()
    out[y0 - 40:, xa:xb] = tex[y0 - 40:, xa:xb]
    return out


def test_no_start_from_a_car_ahead_we_close_in_on(seq):
    # its texture zooms by 1 % a frame: the road fit read 0.035-0.136 m on a plane tilted far beyond
    # a road's, the filter started there and gated out the real road (pairs 20-49 87 % short)
    images = [seq.image(k) for k in range(len(seq))]
    texture = cv2.GaussianBlur(np.random.default_rng(0).integers(0, 255, images[0].shape).astype(np.uint8),
                               (5, 5), 0)
    box = road_region(seq.calibration.K, images[0].shape[::-1], 1.65)
    frames = [covered(im, texture, box, 1.01 ** k) if k < 20 else im for k, im in enumerate(images)]
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    log = vo.run_stream(iter(frames), range(len(frames)), "06", {"test": 1})
    gt = np.linalg.norm(relative_poses(seq.poses)[:, :3, 3], axis=1)
    assert np.flatnonzero(log.scale_source == ScaleSource.ROAD)[0] == 20
    assert np.all(np.abs(log.scale[20:] / gt[20:] - 1) < 0.05)


def test_a_standing_start_with_cross_traffic_is_not_filled(seq):
    # the car stands at frame 0 while a truck crosses the upper image (the VO sees parallax, so no
    # STANDSTILL) and the road measures ~0 m: the log must not give those pairs the first driving step
    truck = cv2.GaussianBlur(np.random.default_rng(1).integers(0, 255, (165, 4000)).astype(np.uint8), (3, 3), 0)
    standing = []
    for k in range(10):
        im = seq.image(0).copy()
        im[60:225] = truck[:, 15 * k:15 * k + im.shape[1]]
        standing.append(im)
    frames = standing + [seq.image(k) for k in range(1, 21)]
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    log = vo.run_stream(iter(frames), range(len(frames)), "06", {"test": 1})
    assert vo.scale_filter.road_still_at_start
    assert np.all(log.scale[:9] == 0.0)  # was 1.19 m each: 10.75 m of travel while standing
    assert log.scale_source[10] == ScaleSource.ROAD


def test_a_run_started_while_driving_has_no_zero_first_step(seq):
    # frames 10-30 of the real snippet: the first pair has too little road for a fit
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    log = vo.run_stream((seq.image(i) for i in range(10, 30)), range(10, 30), "06", {"test": 1})
    gt = np.linalg.norm(relative_poses(seq.poses[10:30])[:, :3, 3], axis=1)
    assert log.scale_source[0] == ScaleSource.PREDICTED and log.scale_confidence[0] == 0.0
    assert np.all(np.abs(log.scale / gt - 1) < 0.05)  # was 0 m, then +16 %, +11 %


def test_filter_catches_up_with_a_braking_it_lost():
    # synthetic 08 frames 395-410: the filter held 0.84 m for 15 frames while the car braked to 0.55 m
    normal = tilted(1.0)
    f, blank, rv, d = driven_filter(1.0, 8, normal)
    truth = 0.75 - 0.03 * np.arange(14)  # braking at 3 m/s^2, 0.25 m below the filter from the start
    steps = []
    for k, step in enumerate(truth):
        prev, cur, _, _ = road_pair(step, normal, seed=20 + k)
        steps.append(f.update(blank, prev, cur, rv, d, True))
    assert steps[0].source == ScaleSource.PREDICTED
    assert all(s.source == ScaleSource.ROAD for s in steps[-6:])
    # within the lag of a constant-speed filter behind a steady braking (~0.01 m a frame)
    assert steps[-1].scale == pytest.approx(truth[-1], rel=0.05)
