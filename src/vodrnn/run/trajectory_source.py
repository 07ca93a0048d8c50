"""Trajectories of another VO as a source: the correctors trained and evaluated on any VO's output.

:class:`TrajectorySource` reads, for every sequence, a trajectory written by some VO
(KITTI 12/13 columns or TUM, :func:`vodrnn.datasets.trajectory_files.read_trajectory`) and the
ground truth, checks them all when it is made (before any work), and turns each
trajectory into a :class:`~vodrnn.vo.log.VOLog` in its "VO" job, so that the stages
of :mod:`vodrnn.run` (training, correction, evaluation, report) run on it unchanged:

* ``rotvec`` = the trajectory's rotation increments ``log(R_{k-1}^T R_k)`` [rad];
* ``direction`` and ``scale`` = the unit and the length [m] of the step
  ``R_rel^T t_rel`` in camera k, so the log integrates back to the trajectory;
* ``status`` OK, or DEGENERATE where the VO did not update (identity relative pose):
  those frames are left out of training and left uncorrected;
* ``moments`` zero: a trajectory has no feature moments (``has_moments`` is False),
  so the stages never hand these logs to a corrector that reads them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vodrnn.errors import InputError
from vodrnn.evaluation.metrics import scale_mismatch
from vodrnn.fileio import require_folder
from vodrnn.run.cache import file_digest
from vodrnn.vo.log import MOMENT_NAMES, FrameStatus, VOLog

PathLike = str | os.PathLike[str]
FloatArray = NDArray[np.float64]


def trajectory_log(poses: FloatArray, frames: range, name: str, identity: dict[str, Any]) -> VOLog:
    """A VO log (M = len(frames) - 1 pairs) of a trajectory's poses (len(frames), 4, 4) T_wc."""
    from vodrnn import __version__
    from vodrnn.trajectories import motion

    rotvec, steps, updated = motion(poses)
    length = np.linalg.norm(steps, axis=1)
    direction = np.divide(steps, length[:, None], out=np.zeros_like(steps), where=length[:, None] > 0)
    m = len(rotvec)
    zeros = np.zeros(m, dtype=np.int64)
    header = {"sequence": name, "source": identity, "config": {}, "versions": {"vodrnn": __version__},
              "start_pose": np.asarray(poses[0]).tolist(), "scale": "trajectory", "stages": [],
              "moments": False}
    return VOLog(header=header, frames=np.asarray(frames, dtype=np.int64), rotvec=rotvec, direction=direction,
                 scale=length, moments=np.zeros((m, len(MOMENT_NAMES))), n_keypoints=zeros, n_matches=zeros,
                 n_inliers=zeros,
                 status=np.where(updated, FrameStatus.OK, FrameStatus.DEGENERATE).astype(np.int64))


@dataclass(frozen=True)
class TrajectoryJob:
    """The "VO" work of a trajectory source: its poses of ``frames`` turned into a log."""

    name: str
    frames: range
    config: dict[str, Any]
    poses: FloatArray
    identity: dict[str, Any]

    def run(self, report: Callable[[int, int], None] | None) -> VOLog:
        """See :meth:`~vodrnn.run.sources.VOJob.run`: :func:`trajectory_log` of ``poses``; one report, at the end."""
        log = trajectory_log(self.poses, self.frames, self.name, self.identity)
        if report is not None:
            report(len(self.frames), len(self.frames))
        return log


class TrajectorySource:
    """A folder of another VO's trajectories ``EST/NN.txt`` (or ``NN.tum``) and a ground-truth folder.

    Parameters
    ----------
    est : folder of trajectories, one file a sequence.
    gt : folder of ground-truth KITTI poses ``NN.txt`` (one pose a frame).
    sequences : the sequences to open (default: every trajectory in ``est``).
    times : KITTI root whose ``sequences/NN/times.txt`` associate TUM timestamps with frames
        (needed for TUM files only).

    Raises
    ------
    InputError
        One line naming every missing file, malformed line or trajectory that does not
        cover the frames of its ground truth.
    """

    has_moments = False
    runs_vo = False

    def __init__(self, est: PathLike, gt: PathLike, sequences: Iterable[str] | None = None,
                 times: PathLike | None = None) -> None:
        from vodrnn.datasets.kitti import read_poses
        from vodrnn.datasets.trajectory_files import no_trajectories, read_sequence, sequence_names

        self.est, self.gt = Path(est), Path(gt)
        require_folder(self.est, "--trajectories", "NN.txt or NN.tum")
        require_folder(self.gt, "--gt", "ground-truth NN.txt")
        if sequences is None:
            sequences = sequence_names(self.est)
            if not sequences:
                raise no_trajectories(self.est)
        # absolute: the report makes them relative to its folder
        self.description = (f"the trajectories of another VO in {self.est.resolve()} against the ground truth "
                            f"in {self.gt.resolve()}")
        times_dir = None if times is None else Path(times) / "sequences"
        self._poses: dict[str, FloatArray] = {}
        self._gt: dict[str, FloatArray] = {}
        self._files: dict[str, Path] = {}
        problems, filled, warnings = [], {}, []
        for seq in sequences:
            try:
                gt_poses = read_poses(self.gt / f"{seq}.txt")
                trajectory = read_sequence(self.est, seq, times_dir)
                trajectory.check_within(len(gt_poses), self.gt / f"{seq}.txt")
                self._poses[seq] = trajectory.covering(0, len(gt_poses))
                n_filled = trajectory.interpolated(0, len(gt_poses))
                if n_filled:
                    filled[seq] = f"{seq}: {n_filled} of {len(gt_poses)}"
            except InputError as exc:
                problems.append(str(exc))
                continue
            self._gt[seq] = gt_poses
            self._files[seq] = next(self.est / f"{seq}{ext}" for ext in (".txt", ".tum")
                                    if (self.est / f"{seq}{ext}").is_file())
            ratio = scale_mismatch(gt_poses[:, :3, 3], self._poses[seq][:, :3, 3])
            if ratio is not None:
                warnings.append((self._files[seq].resolve(), ratio))
        if problems:  # every file's problem, but one line: the first two and how many more
            more = f"; and {len(problems) - 2} more trajectories" if len(problems) > 3 else ""
            raise InputError("; ".join(problems if not more else problems[:2]) + more)
        if filled:
            self.description += f" (frames between their poses interpolated: {', '.join(filled.values())})"
        #: One line naming every trajectory whose path length is far from its ground truth's (none: empty).
        self.warnings = (_scale_warning(warnings),) if warnings else ()

    def sequences(self) -> tuple[str, ...]:
        """See :meth:`~vodrnn.run.sources.Source.sequences`: the opened trajectories."""
        return tuple(self._poses)

    def _get(self, table: dict[str, FloatArray], seq: str) -> FloatArray:
        try:
            return table[seq]
        except KeyError:
            raise InputError(f"{self.description} has no sequence {seq!r} (it has "
                             f"{', '.join(self._poses)})") from None

    def n_frames(self, seq: str) -> int:
        """See :meth:`~vodrnn.run.sources.Source.n_frames`: the ground truth's (the trajectory covers them)."""
        return len(self._get(self._gt, seq))

    def ground_truth(self, seq: str) -> FloatArray:
        """See :meth:`~vodrnn.run.sources.GroundTruth.ground_truth`: ``GT/NN.txt``."""
        return self._get(self._gt, seq)

    def follows_kitti(self) -> bool:
        """See :meth:`~vodrnn.run.sources.Source.follows_kitti`: a ground truth that is KITTI's."""
        from vodrnn.datasets.synthetic.trajectories import is_kitti_ground_truth

        return any(is_kitti_ground_truth(seq, gt) for seq, gt in self._gt.items())

    def identity(self, seq: str, frames: range) -> dict[str, Any]:
        """Sequence, frames and the SHA-256 of the trajectory file (never its path)."""
        self._get(self._poses, seq)
        return {"kind": "trajectory", "sequence": seq, "frames": [frames.start, frames.stop],
                "trajectory": file_digest(self._files[seq])}

    def frames_origin(self, seq: str, first: int, last: int) -> str:
        """See :meth:`~vodrnn.run.sources.Source.frames_origin`: the trajectory file."""
        return f"another VO's trajectory {self._files[seq].name}" if seq in self._files else ""

    def vo_job(self, seq: str, frames: range, config: dict[str, Any]) -> TrajectoryJob:
        """See :meth:`~vodrnn.run.sources.Source.vo_job`: the trajectory's poses of ``frames``, for the log."""
        poses = self._get(self._poses, seq)[frames.start:frames.stop]
        return TrajectoryJob(seq, frames, config, poses, self.identity(seq, frames))


def _scale_warning(mismatches: list[tuple[Path, float]]) -> str:
    """One warning for the trajectories (file, path length over the ground truth's) whose scale is off."""
    if len(mismatches) == 1:
        (path, ratio), = mismatches
        what = f"{path}: its path is {ratio:.2f} times the ground truth's (a trajectory known only up to scale?)"
    else:
        what = (", ".join(f"{path} ({ratio:.2f})" for path, ratio in mismatches)
                + ": their paths are these times the ground truth's (trajectories known only up to scale?)")
    return (f"warning: {what}: the translation figures take the steps as metres; the rotation figures do not "
            "depend on them")


def trajectory_logs(source: TrajectorySource) -> dict[str, VOLog]:
    """The log of every sequence of ``source`` (all its frames), made in this process."""
    return {seq: source.vo_job(seq, range(source.n_frames(seq)), {}).run(None) for seq in source.sequences()}
