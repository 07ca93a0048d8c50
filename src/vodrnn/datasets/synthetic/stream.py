"""Streaming synthetic KITTI: render the frames of a trajectory without touching disk."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import closing

import numpy as np
from numpy.typing import NDArray

from vodrnn.datasets.kitti import Calibration
from vodrnn.datasets.synthetic.farm import RenderTask, render_in_processes
from vodrnn.datasets.synthetic.nuisances import DEFAULT, Nuisances
from vodrnn.datasets.synthetic.path import CAMERA_HEIGHT, road_path
from vodrnn.datasets.synthetic.renderer import Exposure, Mesh, Renderer, TrueCamera
from vodrnn.datasets.synthetic.textures import make_textures
from vodrnn.datasets.synthetic.trajectories import drivable_poses
from vodrnn.datasets.synthetic.world import CHUNK_STATIONS, VERTEX_FLOATS, World
from vodrnn.geometry import inverse_pose, matrix_to_rotvec

#: Frame interval of KITTI odometry [s] (10 Hz).
FRAME_INTERVAL = 0.1
#: What a stream's poses follow: the poses as given (a GPS/IMU's, glitches kept) or the path the
#: camera was rendered along (:func:`~.trajectories.drivable_poses` of them).
GROUND_TRUTHS = ("given", "rendered")


def check_ground_truth(ground_truth: str) -> None:
    """ValueError unless ``ground_truth`` is one of :data:`GROUND_TRUTHS`."""
    if ground_truth not in GROUND_TRUTHS:
        raise ValueError(f"ground_truth must be one of {GROUND_TRUTHS}, got {ground_truth!r}")


def true_camera(calibration: Calibration, image_size: tuple[int, int], nuisances: Nuisances) -> TrueCamera:
    """The camera that forms the images: the nominal ``calibration`` changed by ``nuisances``
    (focal scale, principal-point offset, radial distortion), ``image_size`` (w, h) [px]."""
    w, h = image_size
    return TrueCamera(nuisances.true_intrinsics(calibration.K), w, h, nuisances.radial_k1, nuisances.radial_k2)


class StreetRenderer:
    """The street world along a trajectory and the camera that drives it.

    Parameters
    ----------
    poses : (N, 4, 4) T_wc [m] of the whole trajectory (the world is built around it); frames
        are rendered from :func:`~.trajectories.drivable_poses` of it.
    calibration : nominal calibration (the one written to calib.txt); the true
        camera is derived from it by ``nuisances``.
    image_size : (width, height) [px].
    nuisances : imaging nuisances.
    seed : world and noise seed.
    camera_height : camera height above the road [m].

    World chunks are built when the camera comes near and dropped behind it, so
    memory and per-frame cost do not grow with the trajectory length.
    """

    def __init__(self, poses: NDArray[np.float64], calibration: Calibration, image_size: tuple[int, int],
                 nuisances: Nuisances = DEFAULT, seed: int = 0,
                 camera_height: float = CAMERA_HEIGHT) -> None:
        # Rendered from the path a car could have driven (GPS altitude and sideways glitches removed).
        self.poses = drivable_poses(poses)
        self.nuisances, self.seed = nuisances, seed
        self.times = FRAME_INTERVAL * np.arange(len(self.poses))
        self.path = road_path(self.poses, camera_height)
        self.world = World(self.path, seed, self.times, nuisances.moving_cars_per_km)
        self.camera = true_camera(calibration, image_size, nuisances)
        self.renderer = Renderer(self.camera, make_textures(seed),
                                 max_taps=nuisances.blur_taps if nuisances.exposure_time_s > 0 else 1,
                                 noise=nuisances.noise_read_dn > 0 or nuisances.noise_shot > 0,
                                 haze_m=nuisances.haze_distance_m)
        self.gains = nuisances.gains(len(self.poses), seed)
        self._chunks: dict[int, tuple[Mesh, Mesh]] = {}
        self._traffic = self.renderer.mesh(np.zeros((0, VERTEX_FLOATS), np.float32), reserve=1 << 16)

    def __enter__(self) -> "StreetRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the GL context and every mesh."""
        self.renderer.close()
        self._chunks.clear()

    def _update_chunks(self, s: float) -> None:
        wanted = set(self.world.chunks_near(s))
        for index in list(self._chunks):
            if index not in wanted:
                for mesh in self._chunks.pop(index):
                    mesh.release()
        for index in sorted(wanted - set(self._chunks)):
            opaque, cutout = self.world.chunk_mesh(index)
            self._chunks[index] = (self.renderer.mesh(opaque), self.renderer.mesh(cutout, cutout=True))

    @property
    def live_chunks(self) -> int:
        """Number of world chunks currently on the GPU (bounded, whatever the trajectory length)."""
        return len(self._chunks)

    def world_meshes(self) -> list[Mesh]:
        """The meshes of the loaded chunks (as left by the last :meth:`frame`)."""
        return [m for pair in self._chunks.values() for m in pair]

    def exposure(self, k: int) -> Exposure:
        """Camera velocities at frame ``k`` (central differences of the poses) and exposure settings."""
        n = len(self.poses)
        a, b = max(k - 1, 0), min(k + 1, n - 1)
        dt = max(b - a, 1) * FRAME_INTERVAL
        Ta, Tb, Tk = self.poses[a], self.poses[b], self.poses[k]
        velocity = Tk[:3, :3].T @ (Tb[:3, 3] - Ta[:3, 3]) / dt
        omega = matrix_to_rotvec(Ta[:3, :3].T @ Tb[:3, :3]) / dt
        nz = self.nuisances
        return Exposure(velocity, omega, nz.exposure_time_s, float(self.gains[k]),
                        nz.vignetting, nz.noise_read_dn, nz.noise_shot, (self.seed, k))

    def advance(self, k: int) -> float:
        """Load the world chunks in view of frame ``k`` and drop the others; returns its arc length [m].

        :meth:`frame` does it; a renderer that skips frames of a stream calls it for those, so
        that the chunks it holds (and the order they are drawn in) are a single renderer's.
        """
        s = float(self.path.frame_s[k])
        self._update_chunks(s)
        return s

    def frame(self, k: int, extra: tuple[Mesh, ...] = ()) -> NDArray[np.uint8]:
        """Frame ``k`` as the camera delivers it: (h, w) uint8; ``extra`` meshes are drawn too."""
        s = self.advance(k)
        self._traffic = self.renderer.update(self._traffic, self.world.traffic_mesh(self.times[k], s))
        # Nearest chunks first: the depth test then rejects most hidden fragments before shading.
        here = self.path.index(s) // CHUNK_STATIONS
        order = sorted(self._chunks, key=lambda i: abs(i - here))
        meshes = [self._traffic, *extra, *(m for i in order for m in self._chunks[i])]
        return self.renderer.render(self.poses[k], meshes, self.exposure(k))


def _render_here(task: RenderTask) -> Iterator[NDArray[np.uint8]]:
    with StreetRenderer(task.poses, task.calibration, task.image_size, task.nuisances, task.seed) as street:
        for k in task.frames:
            yield street.frame(k)


def render_sequence(poses: NDArray[np.float64], calibration: Calibration, image_size: tuple[int, int],
                    nuisances: Nuisances = DEFAULT, seed: int = 0, frames: range | None = None,
                    progress: Callable[[int, int], None] | None = None, processes: int = 0,
                    ground_truth: str = "given") -> Iterator[tuple[NDArray[np.uint8], NDArray[np.float64]]]:
    """Render frames of a trajectory, yielding ``(image, T_wc)`` one frame at a time.

    Parameters
    ----------
    poses : (N, 4, 4) T_wc [m] of the whole trajectory.
    calibration, image_size, nuisances, seed : see :class:`StreetRenderer`.
    frames : the frames to render (default all); the world does not depend on it.
    progress : optional ``progress(done, total)`` callback.
    processes : 0 renders in this process; N >= 1 in N child processes (:mod:`.farm`), which
        leaves this process free for the consumer of the frames: the same images.
    ground_truth : the poses yielded: ``"given"``, ``poses`` themselves, as KITTI's GPS/IMU ground
        truth keeps its glitches; ``"rendered"``, the path the camera was rendered along (where a
        step of ``poses`` no car can drive was clipped: 14 m of height on KITTI 08), so that the
        ground truth is the camera's own motion. Either carries the nuisances' GPS/IMU orientation
        noise.

    Yields
    ------
    image : (h, w) uint8 grayscale.
    T_wc : (4, 4) ground-truth pose [m] re-based so that the first rendered frame is the identity:
        the pose as KITTI's GPS/IMU would have measured it (``nuisances.gt_rotation_noise_deg``;
        the images are rendered from the true poses).
    """
    check_ground_truth(ground_truth)
    frames = range(len(poses)) if frames is None else frames
    if len(frames) == 0:
        return
    measured = nuisances.measured_poses(poses if ground_truth == "given" else drivable_poses(poses), seed)
    origin_inv = inverse_pose(measured[frames[0]])
    task = RenderTask(poses, calibration, image_size, nuisances, seed, frames)
    with closing(render_in_processes(task, processes) if processes else _render_here(task)) as images:
        for i, (k, image) in enumerate(zip(frames, images)):
            yield image, origin_inv @ measured[k]
            if progress is not None:
                progress(i + 1, len(frames))
