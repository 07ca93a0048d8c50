"""The correction stage: corrected trajectories of VO logs, written in the run folder.

A corrected trajectory keeps the VO's translation steps and replaces the rotation
increments the corrector may change (:func:`vodrnn.drnn.correct.corrected_increments`);
it has one pose per log frame, the same frames as ``vo_poses/NN.txt``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from vodrnn.datasets.kitti import write_poses
from vodrnn.drnn.correct import corrected_increments
from vodrnn.drnn.correctors import Corrector
from vodrnn.errors import InputError
from vodrnn.run.layout import RunFolder
from vodrnn.run.sources import GroundTruth
from vodrnn.run.train import log_ground_truth
from vodrnn.vo.log import VOLog


def load_logs(folder: RunFolder) -> dict[str, VOLog]:
    """Every VO log of ``folder/logs``, by sequence; one error if there is none."""
    names = folder.logged_sequences()
    if not names:
        raise InputError(f"{folder.root / 'logs'}: no VO logs (*.npz); run 'vodrnn vo' first")
    return {seq: VOLog.load(folder.log(seq)) for seq in names}


def correct_logs(folder: RunFolder, logs: Mapping[str, VOLog], corrector: Corrector,
                 gt: GroundTruth | None = None, has_moments: bool = True,
                 progress: Callable[[int, int], None] | None = None) -> list[Path]:
    """Write ``folder/<name>_poses/NN.txt`` for every log; returns the paths.

    Each trajectory starts at the log's ``start_pose`` or, with ``gt``, at the
    ground-truth pose of the log's first frame.  A corrector that reads the feature
    moments cannot correct logs without them (``has_moments=False``).
    """
    if corrector.needs_moments and not has_moments:
        raise InputError(f"corrector {corrector.name!r} reads the feature moments, which these logs lack")
    written = []
    with folder.lock():
        for i, (seq, log) in enumerate(logs.items()):
            start = None if gt is None else log_ground_truth(log, gt, seq)[0][0]
            path = folder.corrected_poses(corrector.name, seq)
            write_poses(path, log.trajectory(rotvec=corrected_increments(log, corrector), start_pose=start),
                        log.frames)
            written.append(path)
            if progress is not None:
                progress(i + 1, len(logs))
    return written
