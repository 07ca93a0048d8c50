"""Trajectory files of any VO: KITTI (12 or 13 columns) and TUM, one file or a folder of them.

Formats read by :func:`read_trajectory` (one pose a line, blank lines and ``#`` comments skipped):

* KITTI, 12 numbers: the row-major 3x4 ``T_wc``; line i (counting poses) is frame i;
* KITTI, 13 numbers: a leading frame index (increasing integers), then the 3x4;
* TUM, 8 numbers: ``timestamp tx ty tz qx qy qz qw`` (as ORB-SLAM and evo write it,
  quaternion scalar last; a file written scalar first reads as unit quaternions too, but as
  other rotations: nothing in the file tells them apart).  Each pose is given the KITTI frame
  whose ``times.txt`` timestamp is nearest, if it is within ``tolerance`` seconds (default
  :data:`TUM_TOLERANCE_S`, a fifth of KITTI's 0.1 s frame spacing); a pose with no
  frame that close, or two poses on one frame, is an :class:`InputError`.

Every pose is checked: finite numbers, a rotation block with ``|R^T R - I| <``
:data:`~vodrnn.geometry.ROTATION_TOLERANCE` and ``det R > 0`` (KITTI files are read by
:func:`~vodrnn.datasets.kitti.read_pose_file`), a unit quaternion (TUM).

A trajectory may skip frames (13 columns or TUM: a keyframe trajectory such as ORB-SLAM's
``KeyFrameTrajectory.txt``, a VO that dropped frames): the correctors work on per-frame
increments, so the frames between two poses are interpolated at a constant rate
(:meth:`Trajectory.covering`: rotation by spherical interpolation, position linearly), and
a corrected trajectory is written at the input's frames only.  On such frames the VO's
increment is the mean over the gap, so its per-frame noise is lower than a per-frame VO's
and a corrector trained on them learns the gain and bias, not the noise.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vodrnn.datasets.kitti import _data_lines, _parse_floats, _pose_lines, check_position, read_times
from vodrnn.errors import InputError, located
from vodrnn.fileio import write_text_atomic
from vodrnn.geometry import ROTATION_TOLERANCE

PathLike = str | os.PathLike[str]
FloatArray = NDArray[np.float64]

#: Default TUM-to-KITTI association tolerance [s].
TUM_TOLERANCE_S = 0.02


@dataclass(frozen=True)
class Trajectory:
    """Poses of one sequence as a VO wrote them.

    Attributes
    ----------
    poses : (N, 4, 4) T_wc [m].
    frames : (N,) increasing dataset frame indices.
    path : the file read.
    stamps : (N,) the TUM file's own timestamps [s], None for a KITTI file.
    """

    poses: FloatArray
    frames: NDArray[np.int64]
    path: Path
    stamps: FloatArray | None = None

    def covering(self, first: int, stop: int) -> FloatArray:
        """Poses (stop - first, 4, 4) of frames ``first .. stop-1``.

        A frame without a pose between two frames with poses (a keyframe trajectory, a VO that
        skipped frames) gets one interpolated at a constant rate over the gap: the rotation by
        spherical interpolation, the position linearly.  InputError for frames before the first
        pose or after the last (nothing to interpolate between).
        """
        outside = [k for k in (first, stop - 1) if k < self.frames[0] or k > self.frames[-1]]
        if outside:
            missing = [k for k in range(first, stop) if k < self.frames[0] or k > self.frames[-1]]
            raise InputError(f"{self.path}: no pose for frame(s) {_frame_list(missing)}, needed by "
                             f"frames {first}..{stop - 1} (its poses are of frames {self.frames[0]}.."
                             f"{self.frames[-1]}; frames between two poses are interpolated, not beyond)")
        lo, hi = np.searchsorted(self.frames, [first, stop])
        lo = max(lo - 1, 0) if self.frames[lo] != first else lo  # the pose before ``first`` if it has none
        frames, poses = self.frames[lo:hi + 1], self.poses[lo:hi + 1]
        if np.array_equal(frames[:stop - first], np.arange(first, stop)):
            return poses[:stop - first]
        from scipy.spatial.transform import Rotation, Slerp  # 0.5 s to import: only to interpolate

        wanted = np.arange(first, stop)
        out = np.tile(np.eye(4), (len(wanted), 1, 1))
        out[:, :3, :3] = Slerp(frames, Rotation.from_matrix(poses[:, :3, :3]))(wanted).as_matrix()
        for axis in range(3):
            out[:, axis, 3] = np.interp(wanted, frames, poses[:, axis, 3])
        return out

    def interpolated(self, first: int, stop: int) -> int:
        """How many of frames ``first .. stop-1`` :meth:`covering` interpolates (they have no pose)."""
        lo, hi = np.searchsorted(self.frames, [first, stop])
        return (stop - first) - int(hi - lo)

    def check_within(self, n_frames: int, gt_path: PathLike) -> None:
        """InputError if a pose is of a frame beyond the ``n_frames`` ground-truth poses of ``gt_path``
        (another sequence's file, or a VO that wrote more poses than there are images)."""
        if len(self.frames) and self.frames[-1] >= n_frames:
            raise InputError(f"{self.path}: frame {int(self.frames[-1])} is beyond the {n_frames} ground-truth "
                             f"poses of {gt_path}")


def _frame_list(frames: list[int]) -> str:
    shown = ", ".join(str(f) for f in frames[:5])
    return shown + (f" and {len(frames) - 5} more" if len(frames) > 5 else "")


def read_trajectory(path: PathLike, times: PathLike | FloatArray | None = None,
                    tolerance: float = TUM_TOLERANCE_S) -> Trajectory:
    """Read a KITTI (12/13 columns) or TUM (8 columns) trajectory file, checking every line.

    Parameters
    ----------
    path : the trajectory file.
    times : the sequence's ``times.txt`` (or its timestamps [s]); needed for TUM files only.
    tolerance : largest |t_pose - t_frame| [s] of a TUM pose and its KITTI frame.
    """
    lines = _data_lines(path)
    if not lines:
        raise InputError(f"{path}: no poses")
    first = _parse_floats(path, *lines[0])
    if first.size in (12, 13):
        poses = _pose_lines(path, lines)
        return Trajectory(poses.poses, poses.frames, Path(path))
    if first.size != 8:
        raise located(path, lines[0][0], f"{first.size} columns, expected 12 or 13 (KITTI) or 8 (TUM)")
    rows = []
    for lineno, text in lines:
        values = _parse_floats(path, lineno, text)
        if values.size != 8:
            raise located(path, lineno, f"{values.size} columns, earlier lines have 8")
        rows.append(values)
    V = np.asarray(rows)
    linenos = [lineno for lineno, _ in lines]
    norm = np.linalg.norm(V[:, 4:], axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > ROTATION_TOLERANCE)
    if bad.size:
        raise located(path, linenos[bad[0]], f"quaternion norm {norm[bad[0]]:.4f}, expected 1")
    for lineno, t in zip(linenos, V[:, 1:4]):
        check_position(path, lineno, t)
    from scipy.spatial.transform import Rotation  # 0.5 s to import: only for TUM files

    poses = np.tile(np.eye(4), (len(V), 1, 1))
    poses[:, :3, :3] = Rotation.from_quat(V[:, 4:]).as_matrix()
    poses[:, :3, 3] = V[:, 1:4]
    return Trajectory(poses, _associate(path, linenos, V[:, 0], times, tolerance), Path(path), V[:, 0].copy())


def write_tum(path: PathLike, stamps: FloatArray, poses: FloatArray) -> None:
    """Write poses (N, 4, 4) T_wc [m] at timestamps (N,) [s] as a TUM file
    (``timestamp tx ty tz qx qy qz qw``, quaternion scalar last), atomically."""
    from scipy.spatial.transform import Rotation

    poses = np.asarray(poses, dtype=np.float64)
    q = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    rows = np.column_stack([poses[:, :3, 3], q])
    # each timestamp as the shortest text that reads back as the same float: the input's own
    write_text_atomic(path, "".join(np.format_float_positional(t, trim="-") + " "
                                    + " ".join(f"{v:.9e}" for v in row) + "\n" for t, row in zip(stamps, rows)))


def _associate(path: PathLike, linenos: list[int], stamps: FloatArray,
               times: PathLike | FloatArray | None, tolerance: float) -> NDArray[np.int64]:
    """KITTI frame of each TUM timestamp: the nearest of ``times`` within ``tolerance`` [s]."""
    if times is None:
        raise InputError(f"{path}: a TUM trajectory needs the sequence's times.txt to find its frames "
                         "(--times ROOT: the KITTI root with sequences/NN/times.txt)")
    t = read_times(times) if isinstance(times, (str, os.PathLike)) else np.asarray(times, dtype=np.float64)
    where = times if isinstance(times, (str, os.PathLike)) else "times"
    if t.size == 0:
        raise InputError(f"{where}: no timestamps")
    if np.any(np.diff(t) <= 0):  # an array given (a file is checked line by line as it is read)
        raise InputError(f"{where}: timestamps must be increasing")
    right = np.clip(np.searchsorted(t, stamps), 1, len(t) - 1) if len(t) > 1 else np.zeros(len(stamps), int)
    left = np.maximum(right - 1, 0)
    frames = np.where(np.abs(t[left] - stamps) <= np.abs(t[right] - stamps), left, right)
    gap = np.abs(t[frames] - stamps)
    bad = np.flatnonzero(gap > tolerance)
    if bad.size:
        raise located(path, linenos[bad[0]], f"timestamp {stamps[bad[0]]:.6f} s is {gap[bad[0]]:.3f} s "
                                             f"from the nearest frame (tolerance {tolerance} s)")
    bad = np.flatnonzero(np.diff(frames) <= 0)
    if bad.size:
        raise located(path, linenos[bad[0] + 1], f"timestamp {stamps[bad[0] + 1]:.6f} s maps to frame "
                                                 f"{frames[bad[0] + 1]}, not after the previous pose's")
    return frames.astype(np.int64)


def sequence_file(directory: PathLike, sequence: str) -> Path:
    """The trajectory file of ``sequence`` in ``directory``: ``NN.txt`` or ``NN.tum``, exactly one."""
    directory = Path(directory)
    candidates = [directory / f"{sequence}.txt", directory / f"{sequence}.tum"]
    found = [path for path in candidates if path.is_file()]
    if not found:
        folder = next((path for path in candidates if path.is_dir()), None)
        if folder is not None:
            raise InputError(f"{folder}: is a folder, not a trajectory file of sequence {sequence}")
        raise InputError(f"{candidates[0]}: trajectory of sequence {sequence} not found")
    if len(found) > 1:
        raise InputError(f"{found[0]}: {found[1].name} is there too; keep one trajectory of sequence {sequence}")
    return found[0]


def read_sequence(directory: PathLike, sequence: str, times_dir: PathLike | None = None) -> Trajectory:
    """``directory/NN.txt`` (or ``NN.tum``), TUM timestamps from ``times_dir/NN/times.txt``."""
    times = None if times_dir is None else Path(times_dir) / sequence / "times.txt"
    return read_trajectory(sequence_file(directory, sequence), times)


def unnamed_files(directory: Path) -> list[str]:
    """The ``.txt`` and ``.tum`` files of ``directory`` that :func:`sequence_names` does not read
    (their stems are not digits: ``00_pred.txt``, ``s640.txt``, a ``README.txt``), sorted."""
    return sorted(p.name for p in directory.iterdir()
                  if p.suffix in (".txt", ".tum") and not p.stem.isdigit() and p.is_file())


def no_trajectories(directory: Path) -> InputError:
    """The error for a folder without ``NN.txt`` or ``NN.tum`` files, naming files that look like
    misnamed trajectories (``00_pred.txt``)."""
    others = unnamed_files(directory)
    hint = ""
    if others:
        listed = ", ".join(others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
        hint = f"; it holds {listed}: name each trajectory after its sequence (00.txt or 00.tum)"
    return InputError(f"{directory}: no trajectories (NN.txt or NN.tum){hint}")


def sequence_names(directory: Path) -> list[str]:
    """The sequences of a folder of trajectories: the stems of its ``NN.txt`` and ``NN.tum`` files
    (digits only: a README.txt beside them is not a trajectory)."""
    return sorted({p.stem for p in directory.iterdir() if p.suffix in (".txt", ".tum") and p.stem.isdigit()})
