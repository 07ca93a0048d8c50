"""The VO recovers from what a drive can do: a turn whose end it did not see, reversing, standing still.

Frames: the images of a KITTI sequence (``kitti_drive``: the real snippet, or 51 frames rendered
where it is absent) turned about the camera centre by a homography ``K R^T K^-1`` (exact for any
depth), so the true rotation is known; repeated frames for a standstill; the frames played
backwards for a reversing car.
"""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vodrnn.datasets.kitti import Sequence
from vodrnn.vo.config import VOConfig
from vodrnn.vo.log import FrameStatus
from vodrnn.vo.pipeline import MonocularVO
from vodrnn.vo.scale import ScaleSource


@pytest.fixture(scope="module")
def seq(kitti_drive):
    return Sequence(kitti_drive, "06")


def _turned(seq, yaw_deg_per_frame, black=()):
    K = seq.calibration.K
    theta = np.r_[0.0, np.cumsum(yaw_deg_per_frame)]
    out = []
    for k, yaw in enumerate(theta):
        image = seq.image(k)
        R = Rotation.from_euler("y", yaw, degrees=True).as_matrix()
        out.append(np.zeros_like(image) if k in black else
                   cv2.warpPerspective(image, K @ R.T @ np.linalg.inv(K), image.shape[::-1]))
    return out


def test_a_turn_whose_end_was_not_seen_is_not_repeated_for_good(seq):
    # 3.5 deg/frame, frames 9-11 black (the VO repeats the turn), then straight: the measured
    # increments differ from the repeated one by more than max_rotation_change_deg (3), which
    # before locked the VO into the turn (FALLBACK at 3.5 deg/frame to the end)
    rates = [3.5] * 11 + [0.0] * 20
    vo = MonocularVO(seq.calibration)
    results = [r for r in (vo.step(im) for im in _turned(seq, rates, black=(9, 10, 11))) if r is not None]
    tail = results[-10:]
    assert all(r.status == FrameStatus.OK for r in tail)
    assert max(abs(np.degrees(r.rotvec[1])) for r in tail) < 0.3  # straight again


def test_a_jump_in_the_turn_rate_is_still_refused(seq):
    # a single measured jump of 5 deg against a steady 0 deg/frame is check 7's gross failure
    vo = MonocularVO(seq.calibration, VOConfig(max_rotation_change_deg=3.0))
    frames = _turned(seq, [0.0] * 6 + [5.0] + [0.0] * 3)
    statuses = [r.status for r in (vo.step(im) for im in frames) if r is not None]
    assert statuses[6] == FrameStatus.FALLBACK
    assert statuses[-1] == FrameStatus.OK


def test_a_standstill_gives_steps_of_zero_and_the_speed_is_found_again(seq):
    images = [seq.image(k) for k in range(20)]
    frames = images[:12] + [images[11]] * 8 + images[12:20]  # 8 repeated frames: the car stands
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    results = [r for r in (vo.step(im) for im in frames) if r is not None]
    stand = results[11:19]
    assert all(r.scale_source == ScaleSource.STANDSTILL and r.scale == 0.0 for r in stand)
    truth = np.linalg.norm(np.diff(seq.poses[12:20, :3, 3], axis=0), axis=1)
    moving = np.array([r.scale for r in results[20:]])
    assert np.all(np.abs(moving[-3:] - truth[-3:]) < 0.1 * truth[-3:])  # moving again, at the right speed


def test_reversing_keeps_the_road_normal_and_the_steps(seq):
    # forward over frames 0-50, then the same frames backwards: a car reversing along its path
    # (the signed directions of travel, summed over the normal's memory of 50 pairs, cancelled
    # after about 25 pairs of reversing and tilted the normal: steps 23 % short)
    n = 51
    images = [seq.image(k) for k in range(n)]
    vo = MonocularVO(seq.calibration, VOConfig(scale="camera-height"))
    results = [r for r in (vo.step(im) for im in images + images[-2::-1]) if r is not None]
    truth = np.linalg.norm(np.diff(seq.poses[:n, :3, 3], axis=0), axis=1)
    back = np.array([r.scale for r in results[n - 1:]])[::-1]  # pair n-1+j reverses step n-2-j
    err = np.abs(back - truth) / truth
    assert np.median(err) < 0.03 and err.max() < 0.1
