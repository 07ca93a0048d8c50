"""Trajectories of any VO as a source for the increment-only correctors.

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

From a trajectory T_k (frames k) the per-frame motion is ``T_rel,k = T_{k-1}^-1 T_k``
(DESIGN.md): the rotation increment ``xi_k = log(R_rel,k)`` [rad] and the translation
step ``d_k = R_rel,k^T t_rel,k`` [m], the displacement expressed in camera k (what
:func:`vodrnn.geometry.integrate` takes).  A pair whose relative pose is exactly the
identity (rotation and step below :data:`HELD_TOLERANCE`) is a frame where the VO did
not update (e.g. the car stood still): legal input, its status is "not OK" (like a VO
fallback in a :class:`~vodrnn.vo.log.VOLog`), so it is left out of training and left
uncorrected.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from vodrnn.datasets.kitti import (_data_lines, _parse_floats, _pose_lines, read_poses,
                                   read_times, write_poses)
from vodrnn.drnn.correct import predict_runs
from vodrnn.drnn.correctors import Corrector
from vodrnn.drnn.inputs import TrainingSet, gt_increments, segment_labels, stack
from vodrnn.errors import InputError, located
from vodrnn.geometry import ROTATION_TOLERANCE, check_poses, integrate, matrix_to_rotvec, relative_poses
from vodrnn.splits import Part, Split

PathLike = str | os.PathLike[str]
FloatArray = NDArray[np.float64]

#: Default TUM-to-KITTI association tolerance [s].
TUM_TOLERANCE_S = 0.02
#: A relative pose whose rotation angle [rad] and step [m] are both below this is "held".
HELD_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Trajectory:
    """Poses of one sequence as a VO wrote them.

    Attributes
    ----------
    poses : (N, 4, 4) T_wc [m].
    frames : (N,) increasing dataset frame indices.
    path : the file read.
    """

    poses: FloatArray
    frames: NDArray[np.int64]
    path: Path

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
    poses = np.tile(np.eye(4), (len(V), 1, 1))
    poses[:, :3, :3] = Rotation.from_quat(V[:, 4:]).as_matrix()
    poses[:, :3, 3] = V[:, 1:4]
    return Trajectory(poses, _associate(path, linenos, V[:, 0], times, tolerance), Path(path))


def _associate(path: PathLike, linenos: list[int], stamps: FloatArray,
               times: PathLike | FloatArray | None, tolerance: float) -> NDArray[np.int64]:
    """KITTI frame of each TUM timestamp: the nearest of ``times`` within ``tolerance`` [s]."""
    if times is None:
        raise InputError(f"{path}: a TUM trajectory needs the sequence's times.txt to find its frames "
                         "(--times ROOT: the KITTI root with sequences/NN/times.txt)")
    t = read_times(times) if isinstance(times, (str, os.PathLike)) else np.asarray(times, dtype=np.float64)
    if t.size == 0 or np.any(np.diff(t) <= 0):
        raise InputError(f"{times if isinstance(times, (str, os.PathLike)) else 'times'}: "
                         f"timestamps must be increasing")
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


def motion(poses: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Per-frame motion of poses (N, 4, 4) T_wc.

    Returns
    -------
    rotvec : (N-1, 3) rotation increments [rad] of ``T_{k-1}^-1 T_k``.
    steps : (N-1, 3) translation steps [m] in camera k, ``R_rel^T t_rel``.
    ok : (N-1,) False where the VO did not update (identity relative pose).
    """
    rel = relative_poses(poses)
    rotvec = matrix_to_rotvec(rel[:, :3, :3])
    steps = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    held = (np.linalg.norm(rotvec, axis=1) < HELD_TOLERANCE) & (np.linalg.norm(steps, axis=1) < HELD_TOLERANCE)
    return rotvec, steps, ~held


def integrate_steps(rotvec: FloatArray, steps: FloatArray, start: FloatArray) -> FloatArray:
    """Poses (N+1, 4, 4) from increments (N, 3) [rad] and camera-k steps (N, 3) [m], from ``start``."""
    return integrate(rotvec, steps, np.linalg.norm(steps, axis=1), start)


def check_corrector(corrector: Corrector, what: str) -> None:
    """InputError unless ``corrector`` runs on rotation increments alone (no feature moments)."""
    if corrector.needs_moments:
        raise InputError(f"{what}: corrector {corrector.name!r} needs the VO's feature-motion moments, "
                         f"which a trajectory does not have; use an increment-only corrector")


def correct_trajectory(poses: FloatArray, corrector: Corrector,
                       start: FloatArray | None = None) -> FloatArray:
    """The corrected trajectory (N, 4, 4): the corrector's rotation increments, the VO's steps.

    Each frame's translation step stays what the VO measured in its own camera frame
    (camera k); the rotation increments of frames where the VO updated are replaced by
    ``corrector.predict`` (one call per run of such frames, in time order, so a causal
    corrector sees each run as one stream), the others are kept.  ``start`` (4, 4) is
    the first pose (default: the VO's).  ``poses`` (N, 4, 4) are T_wc [m] of consecutive
    frames (:meth:`Trajectory.covering` gives them for a trajectory that skips frames).
    """
    check_corrector(corrector, "correct_trajectory")
    poses = check_poses(poses, "correct_trajectory: poses")
    rotvec, steps, ok = motion(poses)
    xi = predict_runs(corrector, rotvec, rotvec, ok)
    return integrate_steps(xi, steps, poses[0] if start is None else start)


def part_rows(est: Trajectory, gt: FloatArray, part: Part) -> TrainingSet:
    """Training rows of one part: X = xi_vo (M, 3), Y = xi_gt (M, 3) of frames the VO updated.

    ``gt`` (N, 4, 4) is the ground truth of every frame of the sequence.
    """
    first, stop = part.frame_range(len(gt))
    rotvec, _, ok = motion(est.covering(first, stop))
    Y = gt_increments(gt[first:stop])
    mask = ok & np.all(np.isfinite(Y), axis=1)
    return TrainingSet(rotvec[mask], Y[mask], segment_labels(mask)[mask])


def read_sequence(directory: PathLike, sequence: str, times_dir: PathLike | None = None) -> Trajectory:
    """``directory/NN.txt`` (or ``NN.tum``), TUM timestamps from ``times_dir/NN/times.txt``."""
    directory = Path(directory)
    found = [directory / name for name in (f"{sequence}.txt", f"{sequence}.tum") if (directory / name).is_file()]
    if not found:
        raise InputError(f"{directory / (sequence + '.txt')}: trajectory of sequence {sequence} not found")
    if len(found) > 1:
        raise InputError(f"{found[0]}: {found[1].name} is there too; keep one trajectory of sequence {sequence}")
    times = None if times_dir is None else Path(times_dir) / sequence / "times.txt"
    return read_trajectory(found[0], times)


def sequence_names(directory: Path) -> list[str]:
    """The sequences of a folder of trajectories: the stems of its ``NN.txt`` and ``NN.tum`` files
    (digits only: a README.txt beside them is not a trajectory)."""
    return sorted({p.stem for p in directory.iterdir() if p.suffix in (".txt", ".tum") and p.stem.isdigit()})


def training_set(est_dir: PathLike, gt_dir: PathLike, split: Split,
                 times_dir: PathLike | None = None) -> TrainingSet:
    """Rows of every training part of ``split``, stacked; ``folds`` numbers the parts.

    Every input is checked (all trajectories and ground truths read) before any row is built.
    """
    parts = [(p, read_sequence(est_dir, p.sequence, times_dir),
              read_poses(Path(gt_dir) / f"{p.sequence}.txt")) for p in split.train]
    for p, est, gt in parts:
        est.check_within(len(gt), Path(gt_dir) / f"{p.sequence}.txt")
    data = stack([part_rows(est, gt, p) for p, est, gt in parts])
    if len(data) == 0:
        raise InputError(f"{est_dir}: no usable training frames for split {split.name!r}")
    return data


def correct_folder(est_dir: PathLike, corrector: Corrector, out_dir: PathLike, gt_dir: PathLike | None = None,
                   times_root: PathLike | None = None) -> list[Path]:
    """Correct every trajectory ``est_dir/NN.txt`` (or ``NN.tum``) into ``out_dir/NN.txt``; returns the paths.

    Every trajectory is read and checked before anything is written.  Frames missing between
    two of its poses (keyframes) are interpolated for the correction
    (:meth:`Trajectory.covering`); the output has one pose per input frame, in the 12-column
    KITTI format when the frames are 0, 1, ... and in the 13-column format (frame index
    first) otherwise.
    Each corrected trajectory starts at the VO's first pose or, with ``gt_dir``, at the
    ground-truth pose of its first frame (``gt_dir/NN.txt``).
    """
    check_corrector(corrector, f"{corrector.name} model")
    est_dir = Path(est_dir)
    if not est_dir.is_dir():
        raise InputError(f"{est_dir}: --est folder not found")
    names = sequence_names(est_dir)
    if not names:
        raise InputError(f"{est_dir}: no trajectories (NN.txt or NN.tum)")
    out_dir = Path(out_dir)
    stale = [n for n in sequence_names(out_dir) if n not in names] if out_dir.is_dir() else []
    if stale:  # they would sit beside this run's output as if this model had made them
        raise InputError(f"{out_dir}: holds {', '.join(f'{n}.txt' for n in stale)} of an earlier run, which "
                         f"this one does not write; give a new or empty --out folder")
    times = None if times_root is None else Path(times_root) / "sequences"
    work = []
    for name in names:
        trajectory = read_sequence(est_dir, name, times)
        poses = trajectory.covering(int(trajectory.frames[0]), int(trajectory.frames[-1]) + 1)
        start = None
        if gt_dir is not None:
            gt_poses = read_poses(Path(gt_dir) / f"{name}.txt")
            trajectory.check_within(len(gt_poses), Path(gt_dir) / f"{name}.txt")
            start = gt_poses[trajectory.frames[0]]
        corrected = correct_trajectory(poses, corrector, start)[trajectory.frames - trajectory.frames[0]]
        work.append((name, trajectory.frames, corrected))
    written = []
    for name, frames, poses in work:
        path = out_dir / f"{name}.txt"
        write_poses(path, poses, None if np.array_equal(frames, np.arange(len(frames))) else frames)
        written.append(path)
    return written
