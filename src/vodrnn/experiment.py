"""The paper's protocol end to end: VO (cached), training, correction, evaluation, report.

:func:`run_experiment` runs the stages of :mod:`vodrnn.run` on any source (a KITTI
folder, real or synthetic, or a synthetic stream) into a run folder
(:mod:`vodrnn.run.layout`).  Everything it writes is reused by a rerun with the
same inputs and configuration (:mod:`vodrnn.run.cache`), so an interrupted
experiment resumes and a copied run folder does not redo the VO.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from vodrnn.fileio import utc_timestamp
from vodrnn.run.cache import Notice, takes_message, tell
from vodrnn.run.config import ExperimentConfig, load_config
from vodrnn.run.layout import RunFolder
from vodrnn.splits import Split

if TYPE_CHECKING:
    from vodrnn.run.sources import Source

__all__ = ["ExperimentConfig", "StageProgress", "load_config", "run_experiment", "split_sequences"]

PathLike = str | os.PathLike[str]


class StageProgress(Protocol):
    """``progress(stage, item, done, total[, message])``: stage is "vo" ("read" for another VO's
    trajectories), "train" or "report"; a callback that takes a ``message`` is given one to end an
    item with its reason (a training that stopped before its epochs: why), one of four arguments
    is not (the notices tell it)."""

    def __call__(self, stage: str, item: str, done: int, total: int, message: str | None = None) -> None: ...


def split_sequences(split: Split) -> list[str]:
    """Every sequence a split touches, sorted."""
    return sorted({p.sequence for p in (*split.train, *split.test)})


def _stage(progress: StageProgress | None, stage: str) -> Callable[..., None] | None:
    """``progress(item, done, total[, message])`` of one stage: with ``message`` where ``progress`` takes one."""
    if progress is None:
        return None
    if not takes_message(progress, 5):
        return lambda item, done, total: progress(stage, item, done, total)
    return lambda item, done, total, message=None: progress(stage, item, done, total, message)


def _scale_text(config: ExperimentConfig) -> str:
    """How the VO's step lengths were found, for the report."""
    if config.vo.scale == "camera-height":
        return f"scale from the road and a camera height of {config.vo.camera_height:g} m (no ground truth)"
    return "ground-truth scale (paper protocol)"


def run_experiment(source: Source, config: ExperimentConfig, out: PathLike, progress: StageProgress | None = None,
                   workers: int | None = None, notice: Notice | None = None, cluster: str | None = None,
                   notes: list[str] | None = None) -> dict[str, Any]:
    """Run the whole protocol on ``source`` (:class:`~vodrnn.run.sources.Source`) into ``out``.

    Parameters
    ----------
    source : the opened, checked source of every sequence of ``config.split``.
    config : the experiment configuration.
    out : the run folder.
    progress : ``progress(stage, item, done, total[, message])`` (:class:`StageProgress`).
    workers, cluster : parallel jobs (:func:`vodrnn.parallel.run_jobs`).
    notice : receives one line for every rebuilt artefact, skipped corrector or mostly failed sequence.
    notes : extra lines for the report.

    Returns
    -------
    The results dict written to ``out/results.json``.
    """
    from vodrnn import __version__
    from vodrnn.drnn.correctors import increment_only, make_corrector
    from vodrnn.errors import InputError
    from vodrnn.provenance import describe
    from vodrnn.parallel import cluster_session
    from vodrnn.run.evaluate import evaluate_parts, write_run_report
    from vodrnn.datasets.synthetic.trajectories import KITTI_ATTRIBUTION
    from vodrnn.run.sources import follows_kitti, input_digests, require_sequences
    from vodrnn.run.train import train_correctors, training_set
    from vodrnn.run.vo import run_vo

    started = utc_timestamp()
    folder = RunFolder(out)
    sequences = split_sequences(config.split)
    require_sequences(source, sequences)
    config.split.check_lengths(source.n_frames)
    folder.check_writable(sequences)
    names = tuple(n for n in config.correctors if source.has_moments or not make_corrector(n).needs_moments)
    skipped = {n: f"reads the feature moments, which are not in {source.description}"
               for n in config.correctors if n not in names}
    if not names:
        raise InputError(f"configuration '{config.name}': every corrector ({', '.join(config.correctors)}) "
                         f"reads the feature moments, which are not in {source.description}; list "
                         f"increment-only ones ({', '.join(increment_only())})")
    for name, reason in skipped.items():
        tell(notice, f"corrector {name} {reason}: skipped")
    # held from the first file written to the report; taken before Ray starts, so that a folder
    # another run holds stops this one at once
    with folder.lock(), cluster_session(cluster, workers, notice):  # one Ray start-up for every stage
        logs = run_vo(source, {seq: None for seq in sequences}, config.vo, folder, workers,
                      _stage(progress, "vo" if source.runs_vo else "read"), notice, cluster)
        data = training_set(logs, source, config.split)
        models, records = train_correctors(folder, names, config.training.to_dict(), data, workers,
                                           _stage(progress, "train"), notice, cluster)
        parts = evaluate_parts(logs, source, config.split, models)
        report = _stage(progress, "report")
        if report is not None:
            report("figures", 0, 1)
        results = write_run_report(
            folder, parts, records,
            {**{k: v for k, v in config.to_dict().items() if source.runs_vo or k != "vo"},  # no VO of ours ran
             "version": __version__, "code": describe(),
             "scale_source": _scale_text(config) if source.runs_vo else "the step lengths of the input trajectories (how that VO found them is not recorded)",
             "run": {"source": source.description, "started": started,
                     "cluster": cluster or "local process pool", "workers": workers,
                     "inputs": input_digests(source, sequences)}},
            title=f"vodrnn experiment '{config.name}'",
            notes=(notes or []) + [f"Source: {source.description} (the SHA-256 of each sequence's input and "
                                   "ground truth: results.json, config.run.inputs).",
                                   ("" if source.runs_vo else
                                    "The rotation increments and steps that the other VO's trajectories give; ")
                                   + f"{len(data)} training frames. The corrected trajectories of the whole "
                                   "sequences, from this folder: vodrnn correct --runs . --model "
                                   "models/NAME.npz (NAME: a corrector below) writes NAME_poses/NN.txt.",
                                   *([f"Data: {KITTI_ATTRIBUTION}."] if follows_kitti(source) else [])],
            skipped=skipped)
        if report is not None:
            report("figures", 1, 1)
        return results
