"""Write a synthetic sequence in the exact KITTI odometry layout.

::

    ROOT/sequences/NN/image_0/000000.png ...   8-bit grayscale
    ROOT/sequences/NN/calib.txt                 NOMINAL P0..P3 (what a user of KITTI would be given), Tr
    ROOT/sequences/NN/times.txt                 10 Hz
    ROOT/sequences/NN/synth.json                every parameter, the seed, the code (version, source digest,
                                                commit), the digest of the trajectory
    ROOT/poses/NN.txt                           ground truth, first written frame = identity

Images are encoded by a pool of writer threads (OpenCV releases the GIL), each
written atomically; the text files come last, so a folder with a ``synth.json``
is complete.  While it is written the folder holds ``synth.partial`` instead.  A sequence
folder (or ``poses/NN.txt``) that holds data without either file was not written by
``vodrnn synth`` (e.g. real KITTI): it is refused, never overwritten.
"""

from __future__ import annotations

import hashlib
import os
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vodrnn import __version__
from vodrnn.datasets.kitti import SYNTH_PARTIAL, Calibration, write_calib, write_poses
from vodrnn.datasets.synthetic.nuisances import DEFAULT, Nuisances
from vodrnn.datasets.synthetic.path import CAMERA_HEIGHT
from vodrnn.datasets.synthetic.renderer import check_camera
from vodrnn.datasets.synthetic.stream import FRAME_INTERVAL, check_ground_truth, render_sequence, true_camera
from vodrnn.datasets.synthetic.world import world_parameters
from vodrnn.errors import InputError
from vodrnn.fileio import atomic_path, write_json_atomic, write_text_atomic
from vodrnn.provenance import describe

#: PNG compression level (0-9): 1 is several times faster than the default 3 and ~10 % larger.
PNG_COMPRESSION = 1
#: PNG encoding of the images: the "sub" row filter and run-length deflate encode a rendered
#: 1241x376 frame in a third to a half of the time of level 1 alone (adaptive filters, full
#: deflate), 8 % smaller, and decode 30 % faster (benchmarks/synth_speed.py).  Spelled out
#: because OpenCV's own default changed between versions.
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION,
              cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
              cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]
#: Longest trajectory [m] synth renders: the world's road is laid a station a metre along the whole
#: path (about 220 bytes a metre), and KITTI's longest sequence is 5 km.
MAX_PATH_M = 1_000_000.0
#: KITTI's stereo baseline [m], used for the nominal P1..P3 (camera 0 is the one rendered).
_BASELINES = {"P0": 0.0, "P1": -0.54, "P2": 0.06, "P3": -0.48}
#: ``Tr`` of calib.txt, velodyne to camera 0: the synthetic world has no lidar, so this is the
#: nominal mounting (axes x forward, y left, z up to KITTI's camera axes; the scanner 0.08 m above
#: and 0.27 m behind camera 0), there for readers that expect the line (pykitti needs it).
_TR_VELO_TO_CAM = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27]])


def kitti_projections(calibration: Calibration) -> dict[str, NDArray[np.float64]]:
    """Nominal P0..P3 in KITTI's form, P_i = K [I | (b_i, 0, 0)] with KITTI's rig baselines [m],
    and the nominal ``Tr`` (:data:`_TR_VELO_TO_CAM`)."""
    K = calibration.K
    out = {name: np.hstack([K, (K @ np.array([b, 0.0, 0.0]))[:, None]]) for name, b in _BASELINES.items()}
    return {**out, "Tr": _TR_VELO_TO_CAM}


def _check_own(seq_dir: Path, poses_file: Path) -> None:
    """InputError if ``seq_dir`` or ``poses_file`` holds data that ``vodrnn synth`` did not write."""
    if (seq_dir / "synth.json").is_file() or (seq_dir / SYNTH_PARTIAL).is_file():
        return
    held = [p for p in (seq_dir.iterdir() if seq_dir.is_dir() else []) if p.name != "image_0"]
    held += list((seq_dir / "image_0").iterdir()) if (seq_dir / "image_0").is_dir() else []
    held += [poses_file] if poses_file.exists() else []
    if held:
        raise InputError(f"{seq_dir}: holds data that vodrnn synth did not write ({held[0]}"
                         f"{f' and {len(held) - 1} more' if len(held) > 1 else ''}); give a new --out "
                         "(synth replaces only a sequence it wrote)")


def _write_png(path: Path, image: NDArray[np.uint8]) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(os.fspath(tmp), image, PNG_PARAMS):
            raise InputError(f"{path}: cannot write image")


def poses_digest(poses: NDArray[np.float64]) -> str:
    """SHA-256 (hex) of a trajectory (N, 4, 4) as float64 in C order: the same poses, the same
    digest (a pose file read again, a shipped trajectory), whatever file they came from."""
    return hashlib.sha256(np.ascontiguousarray(poses, dtype=np.float64).tobytes()).hexdigest()


def write_sequence(root: str | os.PathLike[str], seq: str, poses: NDArray[np.float64],
                   calibration: Calibration, image_size: tuple[int, int],
                   nuisances: Nuisances = DEFAULT, seed: int = 0, frames: range | None = None,
                   source: str = "", progress: Callable[[int, int], None] | None = None,
                   workers: int = 2, renderers: int | None = None, ground_truth: str = "given") -> Path:
    """Render ``frames`` of trajectory ``poses`` and write them as KITTI sequence ``seq`` under ``root``.

    Parameters
    ----------
    root : dataset root (``sequences/`` and ``poses/`` are created in it).
    seq : sequence name, e.g. "07".
    poses : (N, 4, 4) T_wc [m], the whole trajectory (the world is built around it).
    calibration : NOMINAL calibration, written to calib.txt; the rendering camera
        differs from it by ``nuisances``.
    image_size : (width, height) [px].
    frames : frames of ``poses`` to render (default all); written as 000000, 000001, ...
    source : a description of where ``poses`` came from, recorded in synth.json.
    progress : ``progress(done, total)`` callback.
    workers : PNG writer threads.
    renderers : processes that render the frames (default: one per core), beside this one,
        which encodes and writes them; 0 renders here. Any number writes the same images.
    ground_truth : what ``poses/NN.txt`` holds: the poses as given or the rendered camera path
        (see :func:`~.stream.render_sequence`).

    Returns
    -------
    The sequence folder ``root/sequences/seq``.
    """
    root = Path(root)
    frames = range(len(poses)) if frames is None else frames
    if len(frames) == 0:
        raise InputError("no frames to render (empty --frames range)")
    check_ground_truth(ground_truth)  # here: render_sequence, a generator, checks only when first iterated
    camera = true_camera(calibration, image_size, nuisances)
    check_camera(camera)
    length = float(np.sum(np.linalg.norm(np.diff(np.asarray(poses)[:, :3, 3], axis=0), axis=1)))
    if length > MAX_PATH_M:  # the world is laid along the whole path, a station a metre
        raise InputError(f"the trajectory is {length / 1000:,.0f} km long; synth renders paths of up to "
                         f"{MAX_PATH_M / 1000:,.0f} km (a pose file in millimetres?)")
    seq_dir = root / "sequences" / seq
    image_dir = seq_dir / "image_0"
    for folder in (root, root / "sequences", seq_dir, image_dir, root / "poses"):
        if folder.exists() and not folder.is_dir():
            raise InputError(f"{folder}: is a file, where vodrnn synth writes a folder; give another --out")
    _check_own(seq_dir, root / "poses" / f"{seq}.txt")
    try:
        image_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{image_dir}: cannot create the output folder ({exc.strerror})") from None
    write_text_atomic(seq_dir / SYNTH_PARTIAL, "being written by vodrnn synth\n")
    names = {f"{i:06d}.png" for i in range(len(frames))}
    for stale in image_dir.glob("*.png"):  # images of an earlier, longer run would break the counts
        if stale.name not in names:
            stale.unlink()
    # a stopped run must not leave an earlier run's calibration, times and poses beside new images:
    # without them the sequence reads as incomplete, not as a mix of two renderings
    for done in (seq_dir / "synth.json", seq_dir / "calib.txt", seq_dir / "times.txt", root / "poses" / f"{seq}.txt"):
        done.unlink(missing_ok=True)
    gt = np.empty((len(frames), 4, 4))
    pending: deque[Future[None]] = deque()
    renderers = (os.cpu_count() or 1) if renderers is None else renderers
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for i, (image, T) in enumerate(render_sequence(poses, calibration, image_size, nuisances, seed,
                                                       frames, progress, renderers, ground_truth)):
            gt[i] = T
            pending.append(pool.submit(_write_png, image_dir / f"{i:06d}.png", image))
            while len(pending) > 2 * workers:  # bound the images held in memory
                pending.popleft().result()
        for future in pending:
            future.result()
    write_calib(seq_dir / "calib.txt", kitti_projections(calibration))
    write_text_atomic(seq_dir / "times.txt", "".join(f"{FRAME_INTERVAL * i:.6e}\n" for i in range(len(frames))))
    write_poses(root / "poses" / f"{seq}.txt", gt)
    meta = {
        "generator": "vodrnn synth", "version": __version__, "code": describe(), "seed": seed, "sequence": seq,
        "source": source, "poses_sha256": poses_digest(poses), "ground_truth": ground_truth,
        "frames": {"start": frames.start, "stop": frames.stop, "step": frames.step},
        "image_size": list(image_size), "camera_height_m": CAMERA_HEIGHT,
        "frame_interval_s": FRAME_INTERVAL,
        "nominal_K": calibration.K.tolist(), "true_K": camera.K.tolist(),
        "nuisances": nuisances.to_dict(), "world": world_parameters(), "png_compression": PNG_COMPRESSION,
    }
    write_json_atomic(seq_dir / "synth.json", meta)
    (seq_dir / SYNTH_PARTIAL).unlink()
    return seq_dir
