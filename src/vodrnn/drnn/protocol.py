"""The run-folder side of training and correction (what ``vodrnn train`` / ``correct`` do).

A run folder OUT holds ``OUT/logs/NN.npz`` (VO logs written by ``vodrnn vo``) and
``OUT/vo_poses/NN.txt``; correction adds ``OUT/<corrector name>_poses/NN.txt`` with
one pose per log frame, the same frames as ``vo_poses``.  Ground truth is a KITTI
``poses`` folder (``NN.txt``) indexed by the dataset frame numbers ``log.frames``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vodrnn.datasets.kitti import read_poses, write_poses
from vodrnn.drnn.correct import corrected_increments
from vodrnn.drnn.correctors import Corrector
from vodrnn.drnn.inputs import TrainingSet, stack, training_rows
from vodrnn.drnn.lmbr import Progress
from vodrnn.errors import InputError
from vodrnn.splits import Split
from vodrnn.vo.batch import log_path
from vodrnn.vo.log import VOLog

PathLike = str | os.PathLike[str]


def log_ground_truth(log: VOLog, gt_dir: PathLike, sequence: str) -> tuple[NDArray[np.float64], int]:
    """Ground-truth poses (M+1, 4, 4) of the log's frames and the sequence length N."""
    path = Path(gt_dir) / f"{sequence}.txt"
    gt = read_poses(path)
    frames = np.asarray(log.frames)
    if frames.size and (frames.min() < 0 or frames.max() >= len(gt)):
        raise InputError(f"{path}: {len(gt)} poses, but the VO log covers frames "
                         f"{frames.min()}..{frames.max()}")
    return gt[frames], len(gt)


def load_training_set(runs: PathLike, gt_dir: PathLike, split: Split) -> TrainingSet:
    """The usable training rows of every training part of ``split``, stacked."""
    sets = []
    for part in split.train:
        log = VOLog.load(log_path(runs, part.sequence))
        gt, n_frames = log_ground_truth(log, gt_dir, part.sequence)
        sets.append(training_rows(log, gt, part.pair_mask(log.frames, n_frames)))
    data = stack(sets)
    if len(data) == 0:
        raise InputError(f"{runs}: no usable training frames for split {split.name!r}")
    return data


def train(runs: PathLike, gt_dir: PathLike, split: Split, corrector: Corrector,
          progress: Progress | None = None) -> TrainingSet:
    """Fit ``corrector`` on the training parts of ``split``; returns the training rows used."""
    data = load_training_set(runs, gt_dir, split)
    corrector.fit(data.X, data.Y, groups=data.groups, progress=progress)
    return data


def correct_runs(runs: PathLike, corrector: Corrector, gt_dir: PathLike | None = None,
                 progress: Progress | None = None) -> list[Path]:
    """Write ``runs/<name>_poses/NN.txt`` for every log in ``runs/logs``; returns the paths.

    Each trajectory starts at the log's ``start_pose`` or, with ``gt_dir``, at the
    ground-truth pose of the log's first frame.
    """
    logs = sorted((Path(runs) / "logs").glob("*.npz"))
    if not logs:
        raise InputError(f"{Path(runs) / 'logs'}: no VO logs (*.npz)")
    written = []
    for i, path in enumerate(logs):
        log = VOLog.load(path)
        start = None if gt_dir is None else log_ground_truth(log, gt_dir, path.stem)[0][0]
        poses = log.trajectory(rotvec=corrected_increments(log, corrector), start_pose=start)
        out = Path(runs) / f"{corrector.name}_poses" / f"{path.stem}.txt"
        write_poses(out, poses)
        written.append(out)
        if progress is not None:
            progress(i + 1, len(logs))
    return written
