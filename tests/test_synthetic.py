"""Synthetic KITTI: trajectories, road path, nuisances, rendering geometry, writer, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from vodrnn.cli import main
from vodrnn.datasets.kitti import Calibration, Sequence, kitti_camera
from vodrnn.datasets.synthetic import (DEFAULT, INSTALL_COMMAND, KITTI_TRAJECTORIES, NONE,
                                       RendererUnavailableError, StreetRenderer, load_kitti_trajectory,
                                       load_nuisances, render_sequence, write_sequence)
from vodrnn.datasets.synthetic.path import CAMERA_HEIGHT, STATION_SPACING, road_path
from vodrnn.datasets.synthetic.textures import LAYER
from vodrnn.datasets.synthetic.trajectories import drivable_poses
from vodrnn.datasets.synthetic.world import (BUILDING_CLEARANCE, CELL_REACH, CENTRE_LINE, CHUNK_STATIONS, ROAD,
                                             World, mesh_from_quads)
from vodrnn.datasets.synthetic.writer import poses_digest
from vodrnn.errors import InputError
from vodrnn.provenance import describe

#: A small camera for fast rendering tests (not a KITTI size: the projection holds for any K).
SMALL_CAL = Calibration.from_intrinsics(310.0, 308.0, 201.3, 62.7)
SMALL_SIZE = (400, 128)


def straight_poses(n: int, step: float = 1.0) -> np.ndarray:
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 2, 3] = step * np.arange(n)
    return T


def test_shipped_trajectories_match_kitti() -> None:
    for name in KITTI_TRAJECTORIES:
        T = load_kitti_trajectory(name)
        assert T.shape[1:] == (4, 4) and len(T) > 200
        np.testing.assert_allclose(np.linalg.det(T[:, :3, :3]), 1.0, atol=1e-9)
        np.testing.assert_allclose(T[0], np.eye(4), atol=1e-5)
    with pytest.raises(InputError, match="known: 00-10"):
        load_kitti_trajectory("11")


def test_shipped_trajectory_is_the_kitti_text_file(kitti_poses_dir: Path) -> None:
    ref = np.loadtxt(kitti_poses_dir / "07.txt")
    T = load_kitti_trajectory("07")
    np.testing.assert_allclose(T[:, :3, :].reshape(-1, 12), ref, atol=1e-4)


def test_road_lies_camera_height_below_the_camera() -> None:
    T = load_kitti_trajectory("07")
    path = road_path(T)
    assert np.allclose(np.diff(path.s), STATION_SPACING)
    for k in (0, 200, 700):
        i = path.index(path.frame_s[k])
        down = T[k, :3, :3].T @ (path.centre[i] - T[k, :3, 3])  # road point in the camera frame
        assert abs(down[1] - CAMERA_HEIGHT) < 0.15 and abs(down[0]) < 0.5
    np.testing.assert_allclose(np.sum(path.forward * path.right, axis=1), 0.0, atol=1e-9)
    # 07 starts with a sharp left turn: negative curvature (positive is to the right).
    assert path.curvature[path.index(5.0)] < -0.05


def test_world_is_seeded_and_chunked() -> None:
    T = load_kitti_trajectory("00")
    path = road_path(T)
    times = 0.1 * np.arange(len(T))
    w1, w2, w3 = (World(path, s, times, 10.0) for s in (1, 1, 2))
    a, b, c = w1.chunk_mesh(5)[0], w2.chunk_mesh(5)[0], w3.chunk_mesh(5)[0]
    assert np.array_equal(a, b) and not (a.shape == c.shape and np.array_equal(a, c))
    # The chunks in view do not depend on how far along the trajectory the camera is: those along
    # the path, and the ones of nearby stretches that own ground next to them.
    counts = {len(w1.chunks_near(s)) for s in np.linspace(0, path.frame_s[-1], 50)}
    assert max(counts) <= 7 + 2 * CELL_REACH // CHUNK_STATIONS
    # Moving cars exist and move.
    s0 = w1.traffic[3].meet_s
    t0 = w1.traffic[3].meet_t
    m1, m2 = w1.traffic_mesh(t0 - 1.0, s0 - 10.0), w1.traffic_mesh(t0 - 0.5, s0 - 10.0)
    assert len(m1) > 0 and len(m1) == len(m2) and not np.allclose(m1, m2)


def test_a_returning_stretch_keeps_its_verges_off_the_road_it_passes() -> None:
    """06 turns back onto the other carriageway of the road it came along, 12 m to the left: each
    stretch's raised pavements and verges stop halfway, so none covers the other's road, and the
    other stretch is loaded wherever it owns ground next to a chunk in view."""
    path = road_path(drivable_poses(load_kitti_trajectory("06")))
    world = World(path, 0, 0.1 * np.arange(len(path.frame_s)), 0.0)
    centres = path.centre + CENTRE_LINE * path.right
    half_road = ROAD[1] - CENTRE_LINE
    raised = [LAYER[name] for name in ("grass", "gravel", "pavement")]
    for index in (6, 9, 18, 22):
        j0 = index * CHUNK_STATIONS
        others = np.r_[max(j0 - CELL_REACH, 0):max(j0 - 60, 0), j0 + 100:j0 + CHUNK_STATIONS + CELL_REACH]
        verge = world.chunk_mesh(index)[0]
        verge = verge[np.isin(verge[:, 5], raised), :3]
        tree = cKDTree(centres[others])
        assert tree.query(verge)[0].min() > half_road - 0.35, index
        across = others[tree.query(centres[j0 + CHUNK_STATIONS // 2])[1]]  # the other carriageway
        assert across // CHUNK_STATIONS in world.chunks_near(path.s[j0])


def test_a_junction_turn_has_houses_in_its_corner_plots() -> None:
    """05 turns left at a junction around frame 508 (radius 7 m): the corner plots hold houses,
    every corner of them clear of every road, so the view halfway round is not bare ground."""
    path = road_path(drivable_poses(load_kitti_trajectory("05")))
    world = World(path, 0, 0.1 * np.arange(len(path.frame_s)), 0.0)
    index = path.index(path.frame_s[508]) // CHUNK_STATIONS
    j0, j1 = index * CHUNK_STATIONS, (index + 1) * CHUNK_STATIONS
    houses = [world._corner_houses(np.random.default_rng([0, index, side + 2]), j0, j1, side) for side in (-1, 1)]
    walls = np.concatenate([pos.reshape(-1, 3) for side in houses for pos, *_ in side])
    assert len(walls) >= 16  # at least one house of four walls
    centres = cKDTree(path.centre + CENTRE_LINE * path.right)
    assert centres.query(walls)[0].min() >= BUILDING_CLEARANCE - 1e-9


def test_nuisances_presets_and_toml(tmp_path: Path) -> None:
    assert load_nuisances("none") == NONE and load_nuisances("default") == DEFAULT
    K = SMALL_CAL.K
    Kt = DEFAULT.true_intrinsics(K)
    assert 0.003 < abs(Kt[0, 0] / K[0, 0] - 1) < 0.02 and 0 < abs(Kt[0, 2] - K[0, 2]) < 5
    np.testing.assert_array_equal(NONE.true_intrinsics(K), K)
    f = tmp_path / "n.toml"
    f.write_text('base = "default"\nradial_k1 = -0.02\nprincipal_offset_px = [1.0, 2]\nblur_taps = 3\n')
    n = load_nuisances(f)
    assert n.radial_k1 == -0.02 and n.principal_offset_px == (1.0, 2.0) and n.blur_taps == 3
    assert n.noise_read_dn == DEFAULT.noise_read_dn
    f.write_text("radial_k3 = 0.1\n")
    with pytest.raises(InputError, match="unknown key 'radial_k3' \\(did you mean 'radial_k2'\\?\\)"):
        load_nuisances(f)
    f.write_text('noise_shot = "a lot"\n')
    with pytest.raises(InputError, match='noise_shot must be a finite number, got "a lot"'):
        load_nuisances(f)
    f.write_text("vignetting = -0.5\n")
    with pytest.raises(InputError, match="n.toml: vignetting must be >= 0"):
        load_nuisances(f)
    with pytest.raises(InputError, match="not found"):
        load_nuisances(tmp_path / "missing.toml")
    g = DEFAULT.gains(500, 0)
    assert np.all(g > 0) and 0.02 < np.std(np.log(g)) < 0.2 and np.all(NONE.gains(5, 0) == 1)


def test_marker_appears_at_its_pinhole_projection() -> None:
    """With nuisances off a world point projects exactly through the (true = nominal) K."""
    with StreetRenderer(straight_poses(30), SMALL_CAL, SMALL_SIZE, NONE, seed=5) as street:
        for Xc in ([0.7, -0.6, 7.0], [-2.1, 0.4, 9.5], [3.0, -0.4, 6.5]):
            expected = SMALL_CAL.K @ np.asarray(Xc)
            got = _marker_centroid(street, 10, np.asarray(Xc))
            assert np.all(np.abs(got - expected[:2] / expected[2]) < 0.5)


def test_same_seed_same_bytes_other_seed_other_images() -> None:
    T = load_kitti_trajectory("07")
    frames = range(100, 103)

    def render(seed: int) -> list[np.ndarray]:
        return [img for img, _ in render_sequence(T, SMALL_CAL, SMALL_SIZE, DEFAULT, seed, frames)]

    a, b, c = render(3), render(3), render(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert all(np.mean(x != y) > 0.3 for x, y in zip(a, c))
    assert a[0].dtype == np.uint8 and a[0].shape == (SMALL_SIZE[1], SMALL_SIZE[0])
    assert np.std(a[0]) > 20  # structure, not a flat image


def test_streamed_poses_are_rebased() -> None:
    T = load_kitti_trajectory("07")
    out = list(render_sequence(T, SMALL_CAL, SMALL_SIZE, NONE, 0, range(50, 53)))
    np.testing.assert_allclose(out[0][1], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(out[2][1], np.linalg.inv(T[50]) @ T[52], atol=1e-9)


def test_written_sequence_reads_back_as_kitti(tmp_path: Path) -> None:
    T = load_kitti_trajectory("07")
    cal, size = kitti_camera("07")
    write_sequence(tmp_path, "07", T, cal, size, DEFAULT, seed=1, frames=range(10, 14), source="test")
    seq = Sequence(tmp_path, "07")
    assert len(seq) == 4 and len(seq.times) == 4 and seq.poses.shape == (4, 4, 4)
    assert seq.image_size == size
    np.testing.assert_allclose(seq.calibration.K, cal.K)
    assert set(seq.calibration.projections) == {"P0", "P1", "P2", "P3"}
    np.testing.assert_allclose(seq.times, [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(seq.poses[0], np.eye(4), atol=1e-9)
    M = DEFAULT.measured_poses(T, seed=1)  # the ground truth as the GPS/IMU unit reports it
    np.testing.assert_allclose(seq.poses[3], np.linalg.inv(M[10]) @ M[13], atol=1e-6)
    meta = json.loads((seq.path / "synth.json").read_text())
    assert meta["seed"] == 1 and meta["nuisances"]["radial_k1"] == DEFAULT.radial_k1
    assert meta["true_K"][0][0] == pytest.approx(cal.fx * DEFAULT.focal_scale)
    # which code rendered it and from which poses (the same poses read from a file: the same digest)
    assert meta["code"] == describe() and meta["poses_sha256"] == poses_digest(np.array(T))
    assert poses_digest(T[:-1]) != meta["poses_sha256"]
    # A shorter rerun replaces the sequence instead of leaving stale frames behind.
    write_sequence(tmp_path, "07", T, cal, size, NONE, seed=1, frames=range(0, 2))
    assert len(Sequence(tmp_path, "07")) == 2

    # A rerun stopped part-way leaves no sequence that reads as complete (new images, old files).
    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_sequence(tmp_path, "07", T, cal, size, NONE, seed=1, frames=range(50, 53), progress=stop,
                       renderers=0)
    assert not (tmp_path / "poses" / "07.txt").exists() and not (seq.path / "synth.json").exists()
    with pytest.raises(InputError, match=r"an interrupted vodrnn synth left it half-written \(synth.partial\)"):
        Sequence(tmp_path, "07")
    # ... and the next run finishes it: the folder is its own (synth.partial), not someone else's
    write_sequence(tmp_path, "07", T, cal, size, NONE, seed=1, frames=range(0, 2), renderers=0)
    assert len(Sequence(tmp_path, "07")) == 2 and not (seq.path / "synth.partial").exists()


def test_calib_has_the_lines_kitti_readers_expect(tmp_path: Path) -> None:
    write_sequence(tmp_path, "07", straight_poses(3), SMALL_CAL, SMALL_SIZE, NONE, renderers=0)
    names = [line.split(":")[0] for line in (tmp_path / "sequences" / "07" / "calib.txt").read_text().splitlines()]
    assert names == ["P0", "P1", "P2", "P3", "Tr"]  # pykitti reads Tr (velodyne to camera 0)


def test_a_dataset_synth_did_not_write_is_refused_untouched(tmp_path: Path) -> None:
    real = tmp_path / "sequences" / "07"
    (real / "image_0").mkdir(parents=True)
    (real / "image_0" / "000000.png").write_bytes(b"a real frame")
    (real / "calib.txt").write_text("P0: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    with pytest.raises(InputError, match="holds data that vodrnn synth did not write"):
        write_sequence(tmp_path, "07", straight_poses(3), SMALL_CAL, SMALL_SIZE, NONE, renderers=0)
    assert (real / "image_0" / "000000.png").read_bytes() == b"a real frame" and (real / "calib.txt").exists()
    (tmp_path / "other" / "poses").mkdir(parents=True)  # a ground truth alone counts too
    (tmp_path / "other" / "poses" / "07.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    with pytest.raises(InputError, match="poses/07.txt"):
        write_sequence(tmp_path / "other", "07", straight_poses(3), SMALL_CAL, SMALL_SIZE, NONE, renderers=0)


def test_missing_egl_is_one_line_with_the_install_command(monkeypatch, capsys, tmp_path: Path) -> None:
    import moderngl

    def no_egl(*args, **kwargs):
        raise Exception("libEGL.so: cannot open shared object file:\nNo such file or directory")

    monkeypatch.setattr(moderngl, "create_standalone_context", no_egl)
    with pytest.raises(RendererUnavailableError) as err:
        StreetRenderer(straight_poses(3), SMALL_CAL, SMALL_SIZE, NONE)
    assert INSTALL_COMMAND in str(err.value) and "\n" not in str(err.value)
    code = main(["synth", "--kitti-trajectory", "07", "--seq", "07", "--out", str(tmp_path),
                 "--frames", "0:2"])
    line = capsys.readouterr().err.strip()
    assert code == 2 and INSTALL_COMMAND in line and len(line.splitlines()) == 1
    assert not (tmp_path / "sequences").exists()


def test_cli_synth(tmp_path: Path, capsys) -> None:
    poses = tmp_path / "p.txt"
    T = load_kitti_trajectory("07")[:40]
    poses.write_text("".join(" ".join(f"{v:.9e}" for v in t[:3].ravel()) + "\n" for t in T))
    code = main(["synth", "--poses", str(poses), "--seq", "99", "--out", str(tmp_path / "o"),
                 "--frames", "5:8", "--seed", "2", "--nuisance", "none", "--size", "320x96",
                 "--intrinsics", "250,250,160,48"])
    assert code == 0
    seq = Sequence(tmp_path / "o", "99")
    assert len(seq) == 3 and seq.image_size == (320, 96) and seq.calibration.fx == 250
    assert main(["synth", "--kitti-trajectory", "07", "--seq", "07", "--out", str(tmp_path),
                 "--frames", "9:3"]) == 2
    assert main(["synth", "--kitti-trajectory", "07", "--seq", "42", "--out", str(tmp_path)]) == 2
    assert "--size and --intrinsics" in capsys.readouterr().err


def _marker_centroid(street: StreetRenderer, k: int, Xc: np.ndarray, half: float = 0.25) -> np.ndarray:
    """Pixel centroid of a square marker centred at camera point ``Xc`` in frame ``k``."""
    corners = Xc + np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]])
    T = street.poses[k]
    world = corners @ T[:3, :3].T + T[:3, 3]
    base = street.frame(k).astype(int)
    marker = street.renderer.mesh(mesh_from_quads(world[None], np.zeros((1, 4, 2)),
                                                  np.array([float(LAYER["marking"])])))
    img = street.frame(k, (marker,)).astype(int)
    marker.release()
    v, u = np.nonzero(img != base)
    return np.array([u.mean(), v.mean()])


def test_true_camera_follows_opencv_distortion_model() -> None:
    """Focal/principal-point errors and radial distortion act as OpenCV's camera model says."""
    import cv2
    import dataclasses

    nz = dataclasses.replace(NONE, focal_scale=1.01, principal_offset_px=(3.0, -2.0), radial_k1=-0.05)
    T = straight_poses(30)
    with StreetRenderer(T, SMALL_CAL, SMALL_SIZE, nz, seed=5) as street:
        Kt = nz.true_intrinsics(SMALL_CAL.K)
        for Xc in ([3.0, -0.3, 7.0], [-3.5, 0.5, 8.0]):
            Xc = np.asarray(Xc)
            got = _marker_centroid(street, 10, Xc, half=0.35)
            want, _ = cv2.projectPoints(Xc[None], np.zeros(3), np.zeros(3), Kt,
                                        np.array([nz.radial_k1, 0.0, 0.0, 0.0]))
            pinhole = SMALL_CAL.K @ Xc
            # Rasterised coverage alone can shift a centroid by up to 0.5 px; the curved edges of the
            # distorted marker add a little more.
            assert np.all(np.abs(got - want.ravel()) < 0.6)
            assert np.linalg.norm(got - pinhole[:2] / pinhole[2]) > 3.0  # the nuisance is visible


def test_motion_blur_grows_with_yaw_rate() -> None:
    import cv2
    import dataclasses

    from vodrnn.datasets.synthetic.renderer import Exposure

    nz = dataclasses.replace(NONE, exposure_time_s=0.01, blur_taps=8)
    T = load_kitti_trajectory("07")
    with StreetRenderer(T, SMALL_CAL, SMALL_SIZE, nz, seed=0) as street:
        street.frame(200)
        meshes = street.world_meshes()

        def sharpness(omega_y: float) -> float:
            img = street.renderer.render(T[200], meshes, Exposure(np.zeros(3), np.array([0.0, omega_y, 0.0]),
                                                                  nz.exposure_time_s))
            return float(cv2.Laplacian(img, cv2.CV_64F).var())

        still, turning, fast = sharpness(0.0), sharpness(0.3), sharpness(1.0)
    assert still > turning > fast


def test_sensor_noise_follows_read_and_shot_model() -> None:
    import dataclasses

    noisy_nz = dataclasses.replace(NONE, noise_read_dn=2.0, noise_shot=0.05)
    T = np.repeat(load_kitti_trajectory("07")[300:301], 3, axis=0)  # a camera standing still
    with StreetRenderer(T, SMALL_CAL, SMALL_SIZE, NONE, seed=0) as clean_street:
        clean = clean_street.frame(1).astype(float)
    with StreetRenderer(T, SMALL_CAL, SMALL_SIZE, noisy_nz, seed=0) as street:
        noisy, again, other = (street.frame(k).astype(float) for k in (1, 1, 2))
    ok = (clean > 10) & (clean < 245)  # away from clipping
    sigma = np.sqrt(2.0 ** 2 + 0.05 * clean[ok] + 1.0 / 12.0)  # + quantisation
    z = (noisy - clean)[ok] / sigma
    assert abs(np.mean(z)) < 0.05 and 0.9 < np.std(z) < 1.1
    assert np.array_equal(noisy, again)  # reproducible per (seed, frame)
    assert np.corrcoef((noisy - clean)[ok], (other - clean)[ok])[0, 1] < 0.05  # fresh noise each frame


def test_a_frame_does_not_depend_on_the_rendered_range() -> None:
    T = load_kitti_trajectory("07")
    short = [img for img, _ in render_sequence(T, SMALL_CAL, SMALL_SIZE, DEFAULT, 7, range(120, 122))]
    with StreetRenderer(T, SMALL_CAL, SMALL_SIZE, DEFAULT, 7) as street:
        street.frame(0)  # a different history of loaded chunks
        late = street.frame(121)
    assert np.array_equal(short[1], late)


def test_meshes_draw_exactly_their_vertices() -> None:
    T = load_kitti_trajectory("07")
    with StreetRenderer(T, SMALL_CAL, SMALL_SIZE, NONE, 0) as street:
        street.frame(0)
        opaque, cutout = street.world.chunk_mesh(0)
        mesh = street.renderer.mesh(opaque)
        assert mesh.count == len(opaque) and mesh.vbo.size == opaque.nbytes
        assert street.renderer.mesh(cutout[:0]).count == 0


def test_quads_are_wound_towards_their_visible_side() -> None:
    """A one-sided quad's triangles turn counter-clockwise seen from its facing side; two-sided come twice."""
    square = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]], float)  # right-hand normal +z
    uv, layer = np.zeros((1, 4, 2)), np.zeros(1)
    for facing, sign in (([0, 0, 1.0], 1.0), ([0, 0, -1.0], -1.0)):
        tris = mesh_from_quads(square, uv, layer, np.array([facing]))[:, :3].reshape(-1, 3, 3)
        normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        assert len(tris) == 2 and np.all(np.sign(normals[:, 2]) == sign)
    both = mesh_from_quads(square, uv, layer)[:, :3].reshape(-1, 3, 3)
    normals = np.cross(both[:, 1] - both[:, 0], both[:, 2] - both[:, 0])
    assert len(both) == 4 and list(np.sign(normals[:, 2])) == [1, 1, -1, -1]


@pytest.mark.parametrize("seq, frames", [("07", range(700, 704)), ("00", range(1000, 1004))])
def test_culling_the_hidden_sides_leaves_the_image_unchanged(seq: str, frames: range) -> None:
    """Every surface the world draws one-sided is closed off behind it (walls, roofs, hedge tops; blocks
    a bend would fold are left out): culling changes at most a few pixels where two surfaces meet at
    equal depth (the shared walls of adjacent blocks)."""
    T = load_kitti_trajectory(seq)
    with StreetRenderer(T, SMALL_CAL, SMALL_SIZE, DEFAULT, 3) as street:
        culled = [street.frame(k) for k in frames]
        street.renderer.cull = False
        both = [street.frame(k) for k in frames]
    for a, b in zip(culled, both):
        assert np.mean(a != b) < 2e-4


def test_synth_says_when_the_camera_leaves_a_pose_file(tmp_path: Path, capsys) -> None:
    from vodrnn.datasets.kitti import write_poses

    sideways = straight_poses(4)
    sideways[:, 0, 3] += np.arange(4.0)  # 1 m to the right a frame: no car drives that
    write_poses(tmp_path / "side.txt", sideways)
    args = ["synth", "--poses", str(tmp_path / "side.txt"), "--seq", "x1", "--out", str(tmp_path / "o"),
            "--size", "64x32", "--intrinsics", "50,50,32,16"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "the camera is rendered along the path a car can drive under the poses: up to" in err
    write_poses(tmp_path / "straight.txt", straight_poses(4))
    assert main([*args[:2], str(tmp_path / "straight.txt"), *args[3:5], "--out", str(tmp_path / "p"), *args[7:]]) == 0
    assert "rendered along the path" not in capsys.readouterr().err  # a drivable file: nothing to say
