"""The evaluation and report stages: test parts of the split, VO and corrected, and the report."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from vodrnn.drnn.correct import corrected_increments, part_pairs, part_trajectory
from vodrnn.drnn.correctors import Corrector
from vodrnn.drnn.inputs import correctable
from vodrnn.errors import InputError
from vodrnn.run.layout import RunFolder
from vodrnn.run.sources import Source
from vodrnn.run.train import log_ground_truth, part_log
from vodrnn.splits import Split
from vodrnn.vo.log import VOLog


def evaluate_parts(logs: Mapping[str, VOLog], gt: Source, split: Split,
                   models: Mapping[str, Corrector]) -> list[Any]:
    """One :class:`~vodrnn.evaluation.report.PartResult` per test part: the VO and every corrector,
    each starting at the ground-truth pose of the part's first frame."""
    from vodrnn.evaluation.report import PartResult

    parts = []
    for part in split.test:
        log = part_log(logs, part.sequence, split)
        poses, n_frames = log_ground_truth(log, gt, part.sequence)
        try:
            pairs = part_pairs(log, part, n_frames)
        except ValueError as exc:
            raise InputError(str(exc)) from None
        frames = np.asarray(log.frames[pairs.start: pairs.stop + 1])
        part_gt = poses[pairs.start: pairs.stop + 1]
        trajectories = {"vo": part_trajectory(log, pairs, part_gt[0])}
        for name, model in models.items():
            trajectories[name] = part_trajectory(log, pairs, part_gt[0], corrected_increments(log, model))
        origin = gt.frames_origin(part.sequence, int(frames[0]), int(frames[-1]))
        parts.append(PartResult(part.sequence, frames, part_gt, trajectories, source=origin,
                                uncorrected=int(np.sum(~correctable(log)[pairs]))))
    return parts


def write_run_report(folder: RunFolder, parts: list[Any], records: dict[str, Any], config: dict[str, Any],
                     title: str, notes: list[str], skipped: dict[str, str] | None = None) -> dict[str, Any]:
    """Write the report (results.json, report.md, index.html, figures) into ``folder``; returns the results.

    ``skipped`` names the correctors of the configuration that did not run, with the reason.
    """
    from vodrnn.evaluation.report import write_report

    return write_report(folder.root, parts, training=records, config=config, title=title, notes=notes,
                        skipped=skipped)
