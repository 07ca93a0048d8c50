"""Synthetic KITTI realism (issue 11): distant scenery, ground-truth noise of the GPS/IMU unit."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import DEFAULT, NONE, StreetRenderer, load_kitti_trajectory, render_sequence
from vodrnn.datasets.synthetic.path import road_path
from vodrnn.datasets.synthetic.textures import LAYER
from vodrnn.datasets.synthetic.world import BACKDROP_CLEARANCE, World
from vodrnn.geometry import matrix_to_rotvec, rotvec_to_matrix

SMALL = (400, 128)


def test_tree_lines_stand_far_from_the_road_on_both_sides() -> None:
    T = load_kitti_trajectory("01")  # opens with a long bend
    path = road_path(T)
    world = World(path, 0, 0.1 * np.arange(len(T)), 0.0)
    sides = []
    for index in range(0, 8):
        opaque, _ = world.chunk_mesh(index)
        tree = opaque[opaque[:, 5] == LAYER["treeline"], :3].astype(np.float64)
        assert len(tree) > 0
        d, _ = world._centre_tree.query(tree)
        assert d.min() > BACKDROP_CLEARANCE - 1.0
        j = np.clip(world._centre_tree.query(tree)[1], 0, len(path.centre) - 1)
        sides.append(np.sign(np.sum((tree - path.centre[j]) * path.right[j], axis=1)))
    sides = np.concatenate(sides)
    assert np.mean(sides > 0) > 0.2 and np.mean(sides < 0) > 0.2


def test_the_open_side_of_a_bend_has_features_up_to_the_horizon() -> None:
    """KITTI 01 frame 16: before the tree lines the left two thirds were sky over bare verge."""
    T = load_kitti_trajectory("01")
    cal, size = kitti_camera("01")
    fast = cv2.FastFeatureDetector_create(30)
    with StreetRenderer(T, cal, size, NONE, seed=0) as street:
        image = street.frame(16)
    left = image[:, : size[0] // 2]
    assert len(fast.detect(left)) > 100  # 19 without them


def test_ground_truth_carries_the_gps_imu_noise_and_the_images_do_not() -> None:
    T = load_kitti_trajectory("07")[:4000]
    measured = DEFAULT.measured_poses(T, seed=0)
    np.testing.assert_array_equal(measured[:, :3, 3], T[:, :3, 3])
    err = np.degrees(matrix_to_rotvec(np.swapaxes(T[:, :3, :3], 1, 2) @ measured[:, :3, :3]))
    np.testing.assert_allclose(err.std(axis=0), DEFAULT.gt_rotation_noise_deg, rtol=0.1)
    assert np.all(np.abs(err.mean(axis=0)) < 0.001)
    np.testing.assert_array_equal(DEFAULT.measured_poses(T[:10], seed=0), measured[:10])  # per frame, seeded
    np.testing.assert_array_equal(NONE.measured_poses(T, seed=0), T)
    exact = dataclasses.replace(DEFAULT, gt_rotation_noise_deg=(0.0, 0.0, 0.0))
    cal = kitti_camera("07")[0]
    noisy = list(render_sequence(T, cal, SMALL, DEFAULT, seed=1, frames=range(20, 22)))
    clean = list(render_sequence(T, cal, SMALL, exact, seed=1, frames=range(20, 22)))
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(noisy, clean))
    assert not np.allclose(noisy[1][1][:3, :3], clean[1][1][:3, :3], atol=1e-6)


def test_frames_are_rendered_from_a_drivable_path_where_the_gps_altitude_jumps() -> None:
    from vodrnn.datasets.synthetic.trajectories import drivable_poses

    T = load_kitti_trajectory("08")[:300]  # GPS altitude: +16 m over the first 90 m, camera level
    D = drivable_poses(T)
    np.testing.assert_array_equal(D[:, :3, :3], T[:, :3, :3])
    step = np.einsum("kji,kj->ki", D[:-1, :3, :3], np.diff(D[:, :3, 3], axis=0))
    angle = np.degrees(np.arctan2(step[:, 1], np.linalg.norm(step[:, [0, 2]], axis=1)))
    assert angle.min() >= -4.5 - 1e-9 and angle.max() <= 2.5 + 1e-9
    assert abs(D[100, 1, 3] - T[100, 1, 3]) > 10.0  # the climb is gone
    normal = load_kitti_trajectory("06")
    assert np.abs(drivable_poses(normal)[:, :3, 3] - normal[:, :3, 3]).max() < 1e-9


def test_the_drivable_path_does_not_crab_where_the_ground_truth_interpolates_a_gps_gap() -> None:
    """00 frames 2687-2700: the ground truth goes straight while the camera turns 3.75 deg a frame."""
    from vodrnn.datasets.synthetic.trajectories import drivable_poses

    T = load_kitti_trajectory("00")[2600:2800]
    D = drivable_poses(T)
    np.testing.assert_array_equal(D[:, :3, :3], T[:, :3, :3])

    def slip_deg(P):  # sideways angle of the rear axle's steps (1 m behind the camera), mean heading
        axle = P[:, :3, 3] - P[:, :3, 2]
        step = np.einsum("kji,kj->ki", P[:-1, :3, :3] + P[1:, :3, :3], np.diff(axle, axis=0))
        return np.degrees(np.arctan2(step[:, 0], step[:, 2]))

    assert slip_deg(T)[86] > 25.0  # frame 2687: 0.26 m sideways in a 0.46 m step
    assert np.abs(slip_deg(D)).max() < 6.5
    assert np.abs(D[-1, :3, 3] - T[-1, :3, 3]).max() < 0.01  # caught up with the measured positions


def test_the_vo_follows_the_rendered_turn_where_the_ground_truth_jumps_sideways() -> None:
    """Before the drivable path clipped sideways slip, 00 frame 2687 was a 1.74 deg FALLBACK."""
    from vodrnn.geometry import relative_poses
    from vodrnn.vo.pipeline import MonocularVO

    T = load_kitti_trajectory("00")
    cal, size = kitti_camera("00")
    frames = list(render_sequence(T, cal, size, DEFAULT, seed=0, frames=range(2683, 2690)))
    vo = MonocularVO(cal)
    results = [r for r in (vo.step(image) for image, _ in frames) if r is not None]
    rel = relative_poses(np.array([pose for _, pose in frames]))
    err = [np.degrees(np.linalg.norm(matrix_to_rotvec(g[:3, :3].T @ rotvec_to_matrix(r.rotvec))))
           for g, r in zip(rel, results)]
    assert max(err) < 0.2
