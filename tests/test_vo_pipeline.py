"""The VO pipeline: accuracy on real KITTI frames, hard frames, the log it writes.

Only the accuracy target and the low-contrast corner count need the real frames (``real_seq``); the
other tests run on ``kitti_snippet``: the real snippet where ../shared has it, else the first 8 frames
of 06 rendered as synthetic KITTI (see conftest.py).
"""

import dataclasses

import cv2
import numpy as np
import pytest

from vodrnn.datasets.kitti import Sequence
from vodrnn.geometry import relative_poses, rotation_angle, rotvec_to_matrix
from vodrnn.vo.config import PRESETS, VOConfig
from vodrnn.vo.log import FrameStatus, VOLog
from vodrnn.vo.pipeline import STAGES, MonocularVO


def trajectory_rmse(est: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """(rotation RMSE [deg], position RMSE [m]) of poses (N, 4, 4), no alignment."""
    ang = np.degrees(rotation_angle(np.swapaxes(gt[:, :3, :3], 1, 2) @ est[:, :3, :3]))
    pos = np.linalg.norm(gt[:, :3, 3] - est[:, :3, 3], axis=1)
    return float(np.sqrt(np.mean(ang ** 2))), float(np.sqrt(np.mean(pos ** 2)))


@pytest.fixture(scope="module")
def seq(kitti_snippet):
    return Sequence(kitti_snippet, "06")


@pytest.fixture(scope="module")
def real_seq(real_snippet, seq):
    """``seq`` where it holds the real frames; skips, saying why, where ../shared lacks them."""
    assert seq.root == real_snippet  # kitti_snippet is the real snippet wherever that exists
    return seq


@pytest.fixture(scope="module")
def default_log(seq):
    return MonocularVO(seq.calibration, VOConfig()).run(seq)


def test_default_configuration_meets_accuracy_target(real_seq, default_log):
    rot_deg, trans_m = trajectory_rmse(default_log.trajectory(), real_seq.poses)
    assert rot_deg <= 1.0, rot_deg
    assert trans_m <= 0.5, trans_m
    assert np.all(default_log.status == FrameStatus.OK)


def test_log_contents_and_round_trip(seq, default_log, tmp_path):
    log = default_log
    assert len(log) == len(seq) - 1
    assert np.array_equal(log.frames, np.arange(len(seq)))
    assert np.allclose(np.linalg.norm(log.direction, axis=1), 1.0)
    gt_steps = np.linalg.norm(relative_poses(seq.poses)[:, :3, 3], axis=1)
    assert np.allclose(log.scale, gt_steps)
    assert np.all(log.n_inliers <= log.n_matches) and np.all(log.n_matches <= log.n_keypoints)
    # the car drives forward: features flow downwards on average below the horizon, rms >= |mean|
    assert np.all(log.moments[:, 6:] >= np.abs(log.moments[:, :2]) - 1e-9)
    assert log.header["stages"] == list(STAGES) and log.time_ms.shape == (len(log), len(STAGES))
    assert np.allclose(log.header["start_pose"], seq.poses[0])
    assert VOConfig.from_dict(log.header["config"]) == VOConfig()
    log.save(tmp_path / "06.npz")
    back = VOLog.load(tmp_path / "06.npz")
    assert back.header == {**log.header, "format": back.header["format"]}
    for name in ("rotvec", "direction", "scale", "moments", "n_inliers", "status", "time_ms", "frames"):
        assert np.array_equal(getattr(back, name), getattr(log, name))
    assert np.allclose(back.trajectory(), log.trajectory())


def test_frames_subrange_starts_at_its_ground_truth_pose(seq):
    first = len(seq) - 5  # the last five frames (46-50 real, 3-7 synthetic)
    log = MonocularVO(seq.calibration, VOConfig()).run(seq, frames=range(first, len(seq)))
    assert np.array_equal(log.frames, np.arange(first, len(seq)))
    assert np.allclose(log.trajectory()[0], seq.poses[first])
    rot_deg, trans_m = trajectory_rmse(log.trajectory(), seq.poses[first:])
    assert rot_deg < 0.3 and trans_m < 0.1


@pytest.mark.parametrize("detector", ["klt", "orb"])
def test_hard_frames_give_status_and_the_run_goes_on(seq, detector):
    real = [seq.image(i) for i in range(4)]
    black = np.zeros_like(real[0])
    flat = np.full_like(real[0], 128)
    sparse = np.zeros_like(real[0])
    sparse[150:190, 600:640] = 255  # one square: a handful of corners
    sparse_moved = np.roll(sparse, 3, axis=1)
    vo = MonocularVO(seq.calibration, VOConfig(detector=detector, n_features=800))
    stream = [real[0], real[1], black, flat, real[2], real[2], sparse, sparse_moved, real[3]]
    results = [vo.step(img) for img in stream]
    assert results[0] is None
    status = [r.status for r in results[1:]]
    assert status == [FrameStatus.OK,               # real 0 -> 1
                      FrameStatus.TOO_FEW_MATCHES,  # 1 -> black
                      FrameStatus.TOO_FEW_MATCHES,  # black -> textureless
                      FrameStatus.TOO_FEW_MATCHES,  # textureless -> real 2
                      FrameStatus.DEGENERATE,       # duplicate frame
                      FrameStatus.TOO_FEW_MATCHES,  # real 2 -> sparse
                      FrameStatus.TOO_FEW_MATCHES,  # sparse -> sparse moved: a few corners only
                      FrameStatus.TOO_FEW_MATCHES]  # sparse -> real 3
    ok = results[1]
    for r in results[2:5]:  # fallback: the previous increment repeated
        assert np.array_equal(r.rotvec, ok.rotvec) and np.array_equal(r.direction, ok.direction)
    assert np.allclose(results[5].rotvec, 0.0, atol=1e-9)  # duplicate frame: standing still
    assert results[5].n_matches > 100 and results[5].n_inliers == 0
    assert results[2].n_keypoints == 0 and np.array_equal(results[2].moments, np.zeros(8))
    assert vo.step(seq.image(4)).status == FrameStatus.OK  # recovers


def test_low_contrast_frames_still_give_corners_and_motion(real_seq):
    """Real frames only: at contrast / 6 the synthetic renders keep about 450 FAST corners of 1500."""
    dim = [(real_seq.image(i) // 6).astype(np.uint8) for i in range(3)]  # contrast / 6
    vo = MonocularVO(real_seq.calibration, VOConfig())
    results = [vo.step(img) for img in dim][1:]
    assert all(r.status == FrameStatus.OK and r.n_keypoints >= 0.5 * VOConfig().n_features for r in results)


def test_turning_on_the_spot_uses_the_pure_rotation(seq):
    xi = np.array([0.0, 0.02, 0.003])  # camera k in camera k-1
    K = seq.calibration.K
    H = K @ rotvec_to_matrix(xi).T @ np.linalg.inv(K)  # pixels of k-1 to pixels of k
    img = seq.image(0)
    turned = cv2.warpPerspective(img, H, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC)
    vo = MonocularVO(seq.calibration, VOConfig())
    vo.step(seq.image(0))
    result = vo.step(turned)
    assert result.status == FrameStatus.DEGENERATE
    assert np.allclose(result.rotvec, xi, atol=2e-4)


def test_implausible_rotation_is_replaced_by_the_fallback(seq):
    vo = MonocularVO(seq.calibration, VOConfig(max_rotation_deg=1e-4))
    results = [vo.step(seq.image(i)) for i in range(3)]
    assert [r.status for r in results[1:]] == [FrameStatus.FALLBACK, FrameStatus.FALLBACK]
    assert np.array_equal(results[1].rotvec, np.zeros(3)) and np.array_equal(results[1].direction, np.zeros(3))


@pytest.mark.parametrize("config", [PRESETS[name] for name in ("fast", "orb", "akaze", "sift", "sift-full")]
                         + [VOConfig(corner="shi-tomasi")], ids=lambda c: f"{c.detector}-{c.corner}-{c.n_features}")
def test_other_configurations_track_the_start_of_the_snippet(seq, config):
    log = MonocularVO(seq.calibration, config).run(seq, frames=range(0, 8))
    rot_deg, trans_m = trajectory_rmse(log.trajectory(), seq.poses[:8])
    assert np.all(log.status == FrameStatus.OK)
    assert rot_deg < 0.5 and trans_m < 0.2


def test_a_jump_of_the_turn_rate_is_replaced_by_the_fallback(seq):
    """Frame 2 re-rendered as if the camera had turned 4 deg more: far beyond what a car can do."""
    K = seq.calibration.K
    extra_yaw = cv2.Rodrigues(np.array([0.0, np.radians(4.0), 0.0]))[0]
    H = K @ extra_yaw @ np.linalg.inv(K)
    image2 = seq.image(2)
    jumped = cv2.warpPerspective(image2, H, (image2.shape[1], image2.shape[0]))
    vo = MonocularVO(seq.calibration, VOConfig())
    r1 = [vo.step(seq.image(i)) for i in range(2)][1]
    r2 = vo.step(jumped)
    assert r1.status == FrameStatus.OK
    assert r2.status == FrameStatus.FALLBACK and np.array_equal(r2.rotvec, r1.rotvec)
    relaxed = MonocularVO(seq.calibration, VOConfig(max_rotation_change_deg=10.0))
    for i in range(2):
        relaxed.step(seq.image(i))
    r2_relaxed = relaxed.step(jumped)
    assert r2_relaxed.status == FrameStatus.OK
    assert np.degrees(np.linalg.norm(r2_relaxed.rotvec - r1.rotvec)) > 3.0


def test_a_jump_of_the_translation_direction_is_refitted_or_falls_back(seq):
    """A direction that turns away from a confirmed prior is refitted from the previous increment and,
    when the refit still turns (here no change is allowed from frame 3 on), replaced by the fallback;
    the pair after a fallback is not checked (a fallback's direction is no prior: no lock-in)."""
    vo = MonocularVO(seq.calibration, VOConfig())
    results = [vo.step(seq.image(i)) for i in range(3)][1:]  # the second direction confirms the first
    vo.config = dataclasses.replace(vo.config, max_direction_change_deg=0.0)
    results += [vo.step(seq.image(i)) for i in range(3, 6)]
    assert [r.status for r in results] == [FrameStatus.OK, FrameStatus.OK, FrameStatus.FALLBACK,
                                           FrameStatus.OK, FrameStatus.OK]
    assert np.array_equal(results[2].rotvec, results[1].rotvec)
    unchecked = MonocularVO(seq.calibration, VOConfig(max_direction_change_deg=0.0))
    # no direction ever agrees with the one before it within 0 deg, so none is a prior
    assert all(r.status == FrameStatus.OK for r in [unchecked.step(seq.image(i)) for i in range(5)][1:])
    relaxed = MonocularVO(seq.calibration, VOConfig())
    assert all(r.status == FrameStatus.OK for r in [relaxed.step(seq.image(i)) for i in range(4)][1:])


def test_a_wrong_image_is_refused_before_any_state_changes(seq):
    images = [seq.image(k) for k in range(4)]
    clean = MonocularVO(seq.calibration)
    expected = [clean.step(im) for im in images]
    vo = MonocularVO(seq.calibration)
    vo.step(images[0])
    vo.step(images[1])
    for bad, message in [(images[2][::2, ::2], r"image of \d+x\d+ px, but this sequence's frames are"),
                         (images[2].astype(np.float32), "uint8 .* got a float32 array of shape"),
                         (images[2][:, :, None], r"got a uint8 array of shape \(\d+, \d+, 1\)"),
                         (images[2].tolist(), "got a list")]:
        with pytest.raises(ValueError, match=message):
            vo.step(bad)
    assert vo.n_frames == 2
    for image, want in zip(images[2:], expected[2:]):  # the right frames go on as if nothing happened
        got = vo.step(image)
        np.testing.assert_array_equal(got.rotvec, want.rotvec)
        assert got.status == want.status


def _with_K(calibration, K):
    return dataclasses.replace(calibration, K=np.asarray(K, dtype=np.float64))


@pytest.mark.parametrize("arguments, message", [
    (lambda cal: (None,), r"calibration must be a Calibration \(with its K\), got a NoneType"),
    (lambda cal: (_with_K(cal, np.full((3, 3), np.nan)),), r"calibration.K must be finite .* got \[\[nan"),
    (lambda cal: (_with_K(cal, np.zeros((3, 3))),), "focal lengths fx, fy > 0 px"),
    (lambda cal: (_with_K(cal, -cal.K),), "focal lengths fx, fy > 0 px"),
    (lambda cal: (_with_K(cal, np.eye(2)),), r"calibration.K must be a 3x3 matrix .* shape \(2, 2\)"),
    (lambda cal: (cal, {"scale": "gt"}), "config must be a VOConfig or None .* got a dict"),
    (lambda cal: (cal, None, -1), "threads must be a non-negative integer, got -1"),
    (lambda cal: (cal, None, 1.5), "threads must be a non-negative integer, got 1.5"),
    (lambda cal: (cal, None, "2"), "threads must be a non-negative integer, got '2'"),
], ids=["no calibration", "NaN K", "zero K", "negative K", "2x2 K", "dict config", "threads -1", "threads 1.5",
        "threads str"])
def test_wrong_constructor_arguments_are_refused_naming_them(seq, arguments, message):
    # was: accepted, then an AttributeError, LinAlgError or matmul message at the second frame
    with pytest.raises(ValueError, match=message):
        MonocularVO(*arguments(seq.calibration))


def test_any_object_with_a_K_is_a_calibration(seq):
    from types import SimpleNamespace

    images = [seq.image(k) for k in range(2)]
    duck, plain = MonocularVO(SimpleNamespace(K=seq.calibration.K)), MonocularVO(seq.calibration)  # reads only K
    np.testing.assert_array_equal([duck.step(im) for im in images][1].rotvec, [plain.step(im) for im in images][1].rotvec)


def test_a_reused_image_buffer_gives_the_results_of_fresh_arrays(seq):
    images = [seq.image(k) for k in range(4)]
    config = VOConfig(scale="camera-height")  # the road's scale keeps the previous frame too
    vo = MonocularVO(seq.calibration, config)
    fresh = [vo.step(im) for im in images]
    vo, buffer, reused = MonocularVO(seq.calibration, config), np.empty_like(images[0]), []
    for image in images:  # a capture loop writing each frame into one array
        buffer[:] = image
        reused.append(vo.step(buffer))
    assert reused[0] is None
    for got, want in zip(reused[1:], fresh[1:]):  # was: DEGENERATE, 0 inliers, 0 m (a still car)
        np.testing.assert_array_equal(got.rotvec, want.rotvec)
        assert (got.status, got.n_inliers, got.scale) == (want.status, want.n_inliers, want.scale)


def test_a_first_frame_that_does_not_fit_the_calibration_is_refused(seq):
    image = seq.image(0)
    vo = MonocularVO(seq.calibration)
    for bad, message in [(image[::4, ::4], r"principal point \(601.887, 183.11\) px of the calibration is outside "
                                           r"the 307x93 px first frame"),
                         (image.T.copy(), "principal point .* is outside the 370x1226 px first frame"),
                         (np.zeros((0, 0), np.uint8), "non-empty images, got one of 0x0 px"),
                         (np.zeros((1, 0), np.uint8), "non-empty images, got one of 0x1 px")]:
        with pytest.raises(ValueError, match=message):  # was: accepted, and the pairs said OK
            vo.step(bad)
    assert vo.n_frames == 0 and vo.step(image) is None  # the right first frame is still the first
    assert vo.step(seq.image(1)).status == FrameStatus.OK


def test_a_frame_the_detector_fails_on_does_not_fix_the_sequence_size(seq):
    K = seq.calibration.K.copy()
    K[:2, 2] = 0.5  # inside a 1x1 px image
    vo = MonocularVO(dataclasses.replace(seq.calibration, K=K), VOConfig(detector="orb"))
    with pytest.raises(cv2.error):
        vo.step(np.zeros((1, 1), np.uint8))  # too small for ORB's pyramid
    assert vo.step(seq.image(0)) is None  # was: refused as not of the 1x1 px of the failed frame
    assert vo.step(seq.image(1)) is not None


def test_running_twice_gives_the_same_log(seq):
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    first = vo.run(seq, frames=range(0, 5))
    second = vo.run(seq, frames=range(0, 5))  # no state carried over from the first run
    np.testing.assert_array_equal(first.rotvec, second.rotvec)
    np.testing.assert_array_equal(first.status, second.status)
    np.testing.assert_array_equal(first.scale, second.scale)  # the road-scale filter starts afresh
