"""KITTI odometry layout: calibration, timestamps, poses and lazy images.

Layout (as in the KITTI odometry benchmark)::

    ROOT/sequences/NN/image_0/000000.png ...   8-bit grayscale, left camera
    ROOT/sequences/NN/calib.txt                 lines ``P0: 12 floats`` ... (``Tr:`` optional)
    ROOT/sequences/NN/times.txt                 seconds, one a line
    ROOT/poses/NN.txt                           ground truth, 3x4 row-major T_wc a line

Pose files have 12 numbers a line, or 13 with a leading frame index (then
frames may be missing); blank lines and ``#`` comments are skipped.  Every rotation
block is checked (``|R^T R - I| <`` :data:`~vodrnn.geometry.ROTATION_TOLERANCE`, ``det R > 0``:
published files round to 7-9 digits), and every parse error names the file and line.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vodrnn.errors import InputError, located
from vodrnn.fileio import write_text_atomic
from vodrnn.geometry import ROTATION_TOLERANCE

PathLike = str | os.PathLike[str]
#: An image's name without ``.png``: its frame number in six digits.
_FRAME_NAME = re.compile(r"[0-9]{6}")



@dataclass(frozen=True)
class Calibration:
    """Camera calibration of one sequence.

    Attributes
    ----------
    K : (3, 3) intrinsics of camera 0 [px], ``P0[:, :3]``.
    projections : dict name -> (3, 4) projection matrices (``P0`` .. ``P3``).
    Tr : (4, 4) velodyne-to-camera-0 transform, or None when absent.
    """

    K: NDArray[np.float64]
    projections: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    Tr: NDArray[np.float64] | None = None

    @property
    def fx(self) -> float:
        """Focal length along x [px]."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along y [px]."""
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        """Principal point x [px]."""
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        """Principal point y [px]."""
        return float(self.K[1, 2])

    @classmethod
    def from_intrinsics(cls, fx: float, fy: float, cx: float, cy: float) -> "Calibration":
        """A calibration with P0 = [K | 0] (the other cameras left out)."""
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(K=K, projections={"P0": np.hstack([K, np.zeros((3, 1))])})


def principal_point_inside(K: ArrayLike, width: float, height: float) -> bool:
    """Whether the principal point ``(K[0, 2], K[1, 2])`` [px] of intrinsics K (3, 3) lies strictly
    inside an image of ``width`` x ``height`` px (a calibration outside it is not this camera's)."""
    cx, cy = np.asarray(K, dtype=np.float64)[:2, 2]
    return bool(0 < cx < width and 0 < cy < height)


#: KITTI odometry calibration of camera 0 per sequence: (fx=fy, cx, cy, width, height).
KITTI_CAMERAS: dict[str, tuple[float, float, float, int, int]] = {
    **{f"{s:02d}": (718.856, 607.1928, 185.2157, 1241, 376) for s in (0, 1, 2)},
    "03": (721.5377, 609.5593, 172.854, 1242, 375),
    **{f"{s:02d}": (707.0912, 601.8873, 183.1104, 1226, 370) for s in range(4, 11)},
}


def kitti_camera(seq: str) -> tuple[Calibration, tuple[int, int]]:
    """Nominal camera-0 calibration and image size (width, height) [px] of KITTI sequence ``seq``.

    Sequences 11-21 share the calibration of 04-10 except where KITTI says otherwise;
    only 00-10 are known here and others raise :class:`InputError`.
    """
    if seq not in KITTI_CAMERAS:
        raise InputError(f"no KITTI calibration known for sequence {seq!r} (known: 00-10)")
    f, cx, cy, w, h = KITTI_CAMERAS[seq]
    return Calibration.from_intrinsics(f, f, cx, cy), (w, h)


def _parse_floats(path: PathLike, lineno: int, text: str) -> NDArray[np.float64]:
    grouped = next((tok for tok in text.split() if "_" in tok), None)
    if grouped is not None:  # float() reads "1_0" as 10 (Python's digit grouping): a corrupted number
        raise located(path, lineno, f"non-numeric value {grouped!r}")
    try:
        values = np.array([float(tok) for tok in text.split()], dtype=np.float64)
    except ValueError as exc:
        raise located(path, lineno, f"non-numeric value ({exc})") from None
    if not np.all(np.isfinite(values)):
        raise located(path, lineno, "non-finite value")
    return values


def _read_lines(path: PathLike) -> list[str]:
    try:
        return Path(path).read_text(encoding="utf-8-sig").splitlines()  # a byte-order mark (Windows tools) is read
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None


def read_calib(path: PathLike) -> Calibration:
    """Read a KITTI ``calib.txt`` (``P0:`` required, ``P1..P3`` and ``Tr:`` optional, 12 numbers
    each; other names, e.g. ``R0_rect:`` of KITTI's raw data, are read as numbers and kept with
    the projections if they hold 12, else skipped; a name given twice is an InputError: which of
    the two was meant cannot be told)."""
    projections: dict[str, NDArray[np.float64]] = {}
    Tr = None
    first_line: dict[str, int] = {}
    for lineno, line in enumerate(_read_lines(path), start=1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        if not sep:
            raise located(path, lineno, "expected 'NAME: 12 numbers'")
        if key.strip() in first_line:
            raise located(path, lineno, f"{key.strip()} given again (first on line {first_line[key.strip()]})")
        first_line[key.strip()] = lineno
        values = _parse_floats(path, lineno, rest)
        if values.size != 12 and key.strip() not in ("P0", "P1", "P2", "P3", "Tr"):
            continue  # not one of the odometry's matrices (R0_rect: 9 numbers): not used
        if values.size != 12:
            raise located(path, lineno, f"{key.strip()} has {values.size} numbers, expected 12")
        M = values.reshape(3, 4)
        if key.strip() == "Tr":
            Tr = np.vstack([M, [0.0, 0.0, 0.0, 1.0]])
        else:
            projections[key.strip()] = M
    if "P0" not in projections:
        raise InputError(f"{path}: no 'P0:' line")
    return Calibration(K=_intrinsics(path, projections["P0"]), projections=projections, Tr=Tr)


def _intrinsics(path: PathLike, P0: NDArray[np.float64]) -> NDArray[np.float64]:
    """K (3, 3) of a rectified camera's projection matrix P0 = s K [I | t], normalised to K[2, 2] = 1.

    A projection matrix is defined up to its scale s, so P0 is divided by ``P0[2, 2]``; a left
    3x3 that is not then an upper-triangular K without skew (a camera that is not rectified,
    or a skewed one, which the road geometry does not model) is an InputError.
    """
    if not P0[2, 2] > 0:
        raise InputError(f"{path}: P0[2, 2] = {P0[2, 2]:g}; a rectified camera's P0 has a positive third "
                         "diagonal entry (1 in KITTI)")
    K = P0[:, :3] / P0[2, 2]
    off = np.abs(K[[1, 2, 2, 0], [0, 0, 1, 1]])
    if np.any(off > 1e-9 * np.abs(K[0, 0])):
        raise InputError(f"{path}: P0's left 3x3 is not a rectified camera's intrinsic matrix "
                         "[[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (up to scale): got "
                         + np.array2string(K, precision=4, separator=", ").replace("\n", ""))
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"{path}: P0 has a non-positive focal length")
    return K


def write_calib(path: PathLike, projections: dict[str, NDArray[np.float64]]) -> None:
    """Write projection matrices (name -> 3x4) in KITTI's ``calib.txt`` form, atomically."""
    lines = [f"{name}: " + " ".join(f"{v:.12e}" for v in np.asarray(P).reshape(-1))
             for name, P in projections.items()]
    write_text_atomic(path, "\n".join(lines) + "\n")


def read_times(path: PathLike) -> NDArray[np.float64]:
    """Read ``times.txt``: one timestamp [s] a line, each later than the one before."""
    out: list[float] = []
    for lineno, line in enumerate(_read_lines(path), start=1):
        if not line.strip():
            continue
        values = _parse_floats(path, lineno, line)
        if values.size != 1:
            raise located(path, lineno, f"{values.size} numbers, expected 1")
        if out and not values[0] > out[-1]:
            raise located(path, lineno, f"{values[0]:g} s does not follow {out[-1]:g} s (timestamps must increase)")
        out.append(float(values[0]))
    return np.asarray(out, dtype=np.float64)


#: What a sequence name may hold: it names folders and files (``sequences/NN``, ``logs/NN.npz``).
SEQUENCE_NAME = re.compile(r"[A-Za-z0-9_-]+")


def check_sequence_name(name: str, label: str = "sequence") -> None:
    """InputError unless ``name`` is letters, digits, ``_`` or ``-`` (no path: ``06/``, ``../x``
    and absolute names would put files outside the folders they belong in)."""
    if not SEQUENCE_NAME.fullmatch(name):
        raise InputError(f"{label} {name!r}: a sequence name is letters, digits, _ or - (it names a folder)")


@dataclass(frozen=True)
class PoseFile:
    """Poses read from a KITTI pose file.

    Attributes
    ----------
    poses : (N, 4, 4) T_wc [m].
    frames : (N,) int frame indices (0..N-1 for 12-column files).
    """

    poses: NDArray[np.float64]
    frames: NDArray[np.int64]


#: Largest frame index of a 13-column pose file: 11 days of a 10 Hz camera (a larger one is a
#: timestamp in the frame column).
MAX_FRAME = 10_000_000
#: Largest distance [m] of a pose from the origin: a million kilometres (beyond, the squares of
#: the evaluation overflow; no vehicle trajectory comes near).
MAX_POSITION_M = 1e9


def check_position(path: PathLike, lineno: int, t: NDArray[np.float64]) -> None:
    """Raise an :class:`InputError` naming ``path:lineno`` if the position ``t`` (3,) [m] is beyond
    :data:`MAX_POSITION_M`."""
    if not np.max(np.abs(t)) <= MAX_POSITION_M:
        raise located(path, lineno, f"position {np.max(np.abs(t)):.3g} m from the origin, beyond "
                                    f"{MAX_POSITION_M:g} m: not a trajectory in metres")


def check_rotation(path: PathLike, lineno: int, R: NDArray[np.float64]) -> None:
    """Raise an :class:`InputError` naming ``path:lineno`` unless ``R`` (3, 3) is a rotation."""
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if not err <= ROTATION_TOLERANCE or np.linalg.det(R) <= 0:
        raise located(path, lineno, f"rotation block is not a rotation (|R^T R - I| = {err:.2g}, "
                                    f"det = {np.linalg.det(R):.4f})")


def read_pose_file(path: PathLike) -> PoseFile:
    """Read a 12- or 13-column KITTI pose file, checking every line."""
    return _pose_lines(path, _data_lines(path))


def _data_lines(path: PathLike) -> list[tuple[int, str]]:
    """(line number, text) of every line of ``path`` that is neither blank nor a ``#`` comment."""
    lines = ((lineno, line.strip()) for lineno, line in enumerate(_read_lines(path), start=1))
    return [(lineno, text) for lineno, text in lines if text and not text.startswith("#")]


def _pose_lines(path: PathLike, lines: list[tuple[int, str]]) -> PoseFile:
    """The poses of the numbered KITTI pose lines ``lines`` of ``path`` (see :func:`_data_lines`)."""
    poses, frames = [], []
    ncols = None
    for lineno, line in lines:
        values = _parse_floats(path, lineno, line)
        if values.size not in (12, 13):
            raise located(path, lineno, f"{values.size} columns, expected 12 or 13")
        if ncols is None:
            ncols = values.size
        elif values.size != ncols:
            raise located(path, lineno, f"{values.size} columns, earlier lines have {ncols}")
        if ncols == 13:
            if values[0] != int(values[0]) or values[0] < 0:
                raise located(path, lineno, f"frame index {float(values[0]):g} is not a non-negative integer")
            if values[0] > MAX_FRAME:
                raise located(path, lineno, f"frame index {float(values[0]):g} is not a frame number (a 13-column "
                                            "file starts with the frame; a timestamped trajectory is TUM: 8 columns, "
                                            "dated by times.txt)")
            frame = int(values[0])
            if frames and frame <= frames[-1]:
                raise located(path, lineno, f"frame index {frame} does not increase")
            values = values[1:]
        else:
            frame = len(frames)
        T = np.eye(4)
        T[:3, :] = values.reshape(3, 4)
        check_rotation(path, lineno, T[:3, :3])
        check_position(path, lineno, T[:3, 3])
        poses.append(T)
        frames.append(frame)
    if not poses:
        raise InputError(f"{path}: no poses")
    return PoseFile(poses=np.asarray(poses), frames=np.asarray(frames, dtype=np.int64))


def read_poses(path: PathLike) -> NDArray[np.float64]:
    """The poses (N, 4, 4) T_wc of frames 0..N-1 from a KITTI pose file (a ground truth, a pose
    list to render along): pose k is frame k.

    The translations are in the file's unit, metres for KITTI (nothing is converted); the
    poses are taken as they are, not rebased (KITTI's ground truth has pose 0 = the identity to
    rounding: world = the first camera frame).

    A 13-column file whose indices are not 0, 1, ..., N-1 (frames missing, or not starting at 0)
    is an :class:`InputError`: its poses cannot stand for consecutive frames (an estimate that
    skips frames is read by :func:`read_pose_file`).
    """
    pose_file = read_pose_file(path)
    frames = pose_file.frames
    if not np.array_equal(frames, np.arange(len(frames))):
        gap = int(np.flatnonzero(frames != np.arange(len(frames)))[0])
        raise InputError(f"{path}: needs a pose for every frame from 0, but its frame indices jump to "
                         f"{int(frames[gap])} where frame {gap} was expected")
    return pose_file.poses


def format_poses(poses: NDArray[np.float64], frames: NDArray[np.int64] | None = None) -> str:
    """KITTI text for poses (N, 4, 4): 12 numbers a line, no trailing space.

    With ``frames`` (N,) each line starts with its frame index (the 13-column format).
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"expected poses of shape (N, 4, 4), got {poses.shape}")
    rows = poses[:, :3, :].reshape(len(poses), 12)
    lead = [""] * len(rows) if frames is None else [f"{int(f)} " for f in frames]
    return "".join(head + " ".join(f"{v:.9e}" for v in row) + "\n" for head, row in zip(lead, rows))


def write_poses(path: PathLike, poses: NDArray[np.float64], frames: NDArray[np.int64] | None = None) -> None:
    """Write poses (N, 4, 4) as a KITTI pose file, atomically.

    ``frames`` (N,) are the poses' dataset frames: the file has 12 columns when they are 0, 1, ...
    (or not given), else 13 with the frame index first, so that the poses of frames A..B are not
    read as those of frames 0..B-A.
    """
    consecutive = frames is None or np.array_equal(frames, np.arange(len(poses)))
    write_text_atomic(path, format_poses(poses, None if consecutive else frames))


def read_image(path: PathLike) -> NDArray[np.uint8]:
    """Read one image as 8-bit grayscale; a missing or unreadable file is an InputError."""
    import cv2  # here, so that reading poses and calibrations does not load OpenCV

    if not os.path.isfile(path):
        raise InputError(f"{path}: image not found")
    img = cv2.imread(os.fspath(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError(f"{path}: cannot decode image (truncated or not an image)")
    return img


#: The mark ``vodrnn synth`` keeps in a sequence folder while it writes it (removed last).
SYNTH_PARTIAL = "synth.partial"


def check_numbering(image_dir: Path, paths: list[Path]) -> None:
    """InputError unless the sorted ``paths`` are KITTI's frame names ``000000.png``,
    ``000001.png``, ... (six digits) without a gap: frame k is the k-th image, so a missing image
    would shift every later frame against its pose and timestamp without a word."""
    for path in paths:
        if not _FRAME_NAME.fullmatch(path.stem):
            raise InputError(f"{path}: not a KITTI frame name (six digits: 000000.png, 000001.png, ...)")
    numbers = [int(path.stem) for path in paths]  # sorted by name, so by number (six digits each)
    if numbers == list(range(len(numbers))):
        return
    missing = sorted(set(range(numbers[-1] + 1)) - set(numbers))  # not empty: the numbers are not 0..n-1
    names = ", ".join(f"{k:06d}.png" for k in missing[:3]) + (", ..." if len(missing) > 3 else "")
    raise InputError(f"{image_dir}: {len(missing)} image{'s' if len(missing) > 1 else ''} missing from frames "
                     f"0..{numbers[-1]} ({names}); every frame from 000000.png on is needed")


class Sequence:
    """One KITTI odometry sequence, images read lazily.

    Parameters
    ----------
    root : path
        The dataset root (holding ``sequences/`` and, optionally, ``poses/``).
    seq : str
        Sequence name, e.g. ``"06"``.
    """

    def __init__(self, root: PathLike, seq: str) -> None:
        check_sequence_name(seq)
        self.root = Path(root)
        self.name = seq
        self.path = self.root / "sequences" / seq
        if not self.path.is_dir():
            there = sorted(p.name for p in (self.root / "sequences").glob("*") if p.is_dir())
            listed = f" (sequences there: {', '.join(there[:12])}{', ...' if len(there) > 12 else ''})" if there else ""
            raise InputError(f"{self.path}: sequence folder not found{listed}")
        if (self.path / SYNTH_PARTIAL).is_file():
            raise InputError(f"{self.path}: an interrupted vodrnn synth left it half-written (synth.partial); "
                             "render it again")
        self.calibration = read_calib(self.path / "calib.txt")
        self.image_dir = self.path / "image_0"
        if not self.image_dir.is_dir():
            raise InputError(f"{self.image_dir}: image folder not found")
        self.image_paths = sorted(self.image_dir.glob("*.png"))
        if not self.image_paths:
            raise InputError(f"{self.image_dir}: no .png images")
        folders = [p for p in self.image_paths if p.is_dir()]
        if folders:
            raise InputError(f"{folders[0]}: a folder, not an image")
        check_numbering(self.image_dir, self.image_paths)
        times_path = self.path / "times.txt"
        self.times = read_times(times_path) if times_path.exists() else None
        if self.times is not None and len(self.times) != len(self.image_paths):
            raise InputError(f"{times_path}: {len(self.times)} timestamps for "
                             f"{len(self.image_paths)} images in {self.image_dir}")
        pose_path = self.root / "poses" / f"{seq}.txt"
        self.pose_path = pose_path if pose_path.exists() else None
        self.poses = read_poses(pose_path) if self.pose_path else None
        if self.poses is not None and len(self.poses) != len(self.image_paths):
            raise InputError(f"{pose_path}: {len(self.poses)} poses for "
                             f"{len(self.image_paths)} images in {self.image_dir}")
        self._image_size: tuple[int, int] | None = None

    def __len__(self) -> int:
        return len(self.image_paths)

    def __repr__(self) -> str:
        return f"Sequence({str(self.root)!r}, {self.name!r}, frames={len(self)})"

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) [px] of the images, read from the first one."""
        if self._image_size is None:
            h, w = self.image(0).shape
            self._image_size = (w, h)
        return self._image_size

    def image(self, index: int) -> NDArray[np.uint8]:
        """Grayscale image of frame ``index`` (0 .. len - 1; IndexError otherwise)."""
        if not 0 <= index < len(self.image_paths):
            raise IndexError(f"frame {index} of sequence {self.name}: it has frames 0..{len(self.image_paths) - 1}")
        return read_image(self.image_paths[index])

    def images(self, start: int = 0, stop: int | None = None) -> Iterator[NDArray[np.uint8]]:
        """Yield the grayscale images of frames ``start`` .. ``stop - 1``, one at a time."""
        for path in self.image_paths[start:stop]:
            yield read_image(path)


def list_sequences(root: PathLike) -> list[str]:
    """Names of the sequences under ``root/sequences`` (sorted)."""
    seq_dir = Path(root) / "sequences"
    if not seq_dir.is_dir():
        raise InputError(f"{seq_dir}: not a KITTI odometry root (no sequences/ folder)")
    return sorted(p.name for p in seq_dir.iterdir() if p.is_dir())
