"""Trajectories of any VO as a source for the increment-only correctors.

The trajectory files themselves (KITTI 12/13 columns, TUM with ``times.txt``, frames skipped
and interpolated) are read by :mod:`vodrnn.datasets.trajectory_files`.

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
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vodrnn import __version__
from vodrnn.datasets.kitti import read_poses, write_poses
from vodrnn.datasets.trajectory_files import (Trajectory, no_trajectories, read_sequence, sequence_names,
                                              write_tum)
from vodrnn.drnn.correct import predict_runs
from vodrnn.drnn.correctors import Corrector
from vodrnn.drnn.inputs import TrainingSet, gt_increments, segment_labels, stack
from vodrnn.errors import InputError
from vodrnn.fileio import require_folder, write_json_atomic
from vodrnn.geometry import check_poses, integrate, matrix_to_rotvec, relative_poses
from vodrnn.splits import Part, Split

PathLike = str | os.PathLike[str]
FloatArray = NDArray[np.float64]

#: A relative pose whose rotation angle [rad] and step [m] are both below this is "held".
HELD_TOLERANCE = 1e-9
#: The record :func:`correct_folder` leaves beside the trajectories it wrote (what made them);
#: a folder's ``NN.txt`` files are overwritten only where it is present.
CORRECT_RECORD = "vodrnn_correct.json"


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
    """Correct every trajectory ``est_dir/NN.txt`` (or ``NN.tum``) into ``out_dir/NN.txt``
    (``NN.tum``); returns the paths.

    Every trajectory is read and checked before anything is written.  Frames missing between
    two of its poses (keyframes) are interpolated for the correction
    (:meth:`Trajectory.covering`); the output has one pose per input pose, in the input's
    format: TUM at the input's own timestamps, or KITTI, 12 columns when the frames are
    0, 1, ... and 13 (frame index first) otherwise.
    Each corrected trajectory starts at the VO's first pose or, with ``gt_dir``, at the
    ground-truth pose of its first frame (``gt_dir/NN.txt``).  ``out_dir`` gets
    :data:`CORRECT_RECORD` beside them (``"complete": false`` until the last one is written); it may
    not be ``est_dir``, nor hold trajectories of
    its own unless an earlier ``correct_folder`` wrote them, nor other sequences than this
    run's (:class:`~vodrnn.errors.InputError`, before anything is written).
    """
    check_corrector(corrector, f"{corrector.name} model")
    est_dir = require_folder(est_dir, "--est", "NN.txt or NN.tum")
    names = sequence_names(est_dir)
    if not names:
        raise no_trajectories(est_dir)
    out_dir = Path(out_dir)
    _check_output_folder(est_dir, out_dir, names)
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
        work.append((name, trajectory, corrected))
    # the record first, marked incomplete until the last file is written: a run stopped while writing
    # leaves a folder that the next run may finish, and that says it may hold an earlier run's files
    record = {"written_by": f"vodrnn {__version__} correct", "corrector": corrector.name,
              "est": str(est_dir.resolve()), "gt": None if gt_dir is None else str(Path(gt_dir).resolve()),
              "sequences": names, "complete": False}
    write_json_atomic(out_dir / CORRECT_RECORD, record)
    written = []
    for name, trajectory, poses in work:
        tum = trajectory.stamps is not None
        path = out_dir / f"{name}{'.tum' if tum else '.txt'}"
        out_dir.joinpath(f"{name}{'.txt' if tum else '.tum'}").unlink(missing_ok=True)  # an earlier run's
        if tum:
            write_tum(path, trajectory.stamps, poses)
        else:
            write_poses(path, poses, trajectory.frames)
        written.append(path)
    write_json_atomic(out_dir / CORRECT_RECORD, {**record, "complete": True})
    return written


def _check_output_folder(est_dir: Path, out_dir: Path, names: list[str]) -> None:
    """Refuse an output folder where the corrected files would replace the VO's own, or files that
    ``vodrnn correct`` did not write, or would sit beside an earlier run's other sequences."""
    if not out_dir.is_dir():
        return
    if out_dir.resolve() == est_dir.resolve():
        raise InputError(f"{out_dir}: is the --est folder: the corrected trajectories would replace the VO's "
                         f"own; give another --out folder")
    present = sequence_names(out_dir)
    if present and not (out_dir / CORRECT_RECORD).is_file():
        raise InputError(f"{out_dir}: holds {', '.join(_files(out_dir, present))} but no {CORRECT_RECORD}, the "
                         "record vodrnn correct leaves (files of another program, or of an older vodrnn); "
                         "give a new or empty --out folder")
    stale = [n for n in present if n not in names]
    if stale:  # they would sit beside this run's output as if this model had made them
        raise InputError(f"{out_dir}: holds {', '.join(_files(out_dir, stale))} of an earlier run, which "
                         f"this one does not write; give a new or empty --out folder")


def _files(folder: Path, names: list[str]) -> list[str]:
    """The trajectory file names of ``names`` in ``folder`` (NN.txt or NN.tum)."""
    return [p.name for n in names for p in (folder / f"{n}.txt", folder / f"{n}.tum") if p.exists()]
