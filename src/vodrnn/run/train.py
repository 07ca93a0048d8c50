"""The training stage: training rows from the VO logs and ground truth, correctors trained or reused.

Ground truth comes from the source (or a :class:`~vodrnn.run.sources.PoseFolder`),
indexed by the dataset frames of each log.  A model in ``models/NAME.npz`` is reused
when its record ``models/NAME.json`` holds the fingerprint of the corrector's
hyper-parameters and the training rows, and the SHA-256 of the model file, and the
file loads as that corrector; anything else (no record, a garbage record, another
corrector's model copied over it, a truncated file) is retrained with a notice.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from vodrnn.drnn.correctors import Corrector, describe_fit, load_corrector, make_corrector
from vodrnn.drnn.inputs import TrainingSet, stack, training_rows
from vodrnn.errors import InputError
from vodrnn.fileio import write_json_atomic
from vodrnn.parallel import run_jobs
from vodrnn.provenance import source_digest
from vodrnn.run.cache import Notice, changes_text, file_digest, fingerprint, stale_reason, takes_message, tell
from vodrnn.run.layout import RunFolder
from vodrnn.run.sources import GroundTruth
from vodrnn.splits import Split
from vodrnn.vo.log import VOLog


class TrainProgress(Protocol):
    """``progress(label, done, total[, message])``: epochs done (label: :func:`progress_label` of the
    corrector); a callback that takes a ``message`` is given one to end the item with why the fit
    stopped before its epochs (one of three arguments is told that through the notices instead)."""

    def __call__(self, label: str, done: int, total: int, message: str | None = None) -> None: ...


def log_ground_truth(log: VOLog, gt: GroundTruth, seq: str) -> tuple[NDArray[np.float64], int]:
    """Ground-truth poses (M+1, 4, 4) of the log's frames and the sequence length N."""
    poses = gt.ground_truth(seq)
    if poses is None:
        raise InputError(f"sequence {seq}: no ground truth, which training and evaluation need")
    frames = np.asarray(log.frames)
    if frames.size and (frames.min() < 0 or frames.max() >= len(poses)):
        raise InputError(f"sequence {seq}: {len(poses)} ground-truth poses, but the VO log covers frames "
                         f"{frames.min()}..{frames.max()}")
    return poses[frames], len(poses)


def part_log(logs: Mapping[str, VOLog], seq: str, split: Split) -> VOLog:
    """The log of ``seq``, which ``split`` needs; an :class:`InputError` if there is none."""
    if seq not in logs:
        raise InputError(f"no VO log of sequence {seq}, which split {split.name!r} needs")
    return logs[seq]


def training_set(logs: Mapping[str, VOLog], gt: GroundTruth, split: Split) -> TrainingSet:
    """The usable training rows of every training part of ``split``, stacked."""
    sets = []
    for part in split.train:
        log = part_log(logs, part.sequence, split)
        poses, n_frames = log_ground_truth(log, gt, part.sequence)
        sets.append(training_rows(log, poses, part.pair_mask(log.frames, n_frames)))
    data = stack(sets)
    if len(data) == 0:
        raise InputError(f"no usable training frames for split {split.name!r}: the VO lost every frame "
                         "of the training parts, or the logs do not cover them")
    return data


def progress_label(name: str, params: Mapping[str, Any], folds: NDArray[np.int64] | None) -> str:
    """The name a training's progress goes by: a network validated by leave-one-sequence-out over
    ``folds`` (None: blocks of rows) counts its folds' epochs before the fit's (2300 = 8 folds x 100
    + 1500 in the paper's), and says so; with one fold nothing is held out."""
    validated = params.get("validate") and "validation_epochs" in params
    several = folds is None or len(np.unique(folds)) > 1
    return f"{name} (validation folds, then the fit)" if validated and several else name


def fit_worker(job: tuple, report: Callable[[int, int], None] | None) -> tuple[Corrector, dict[str, Any]]:
    """Fit one corrector (in a worker process); returns it and its training record."""
    name, options, X, Y, groups, folds = job
    model = make_corrector(name, **options)
    t0 = time.perf_counter()
    model.fit(X, Y, groups=groups, progress=report, folds=folds)
    record = {"samples": len(X), "seconds": round(time.perf_counter() - t0, 2), **model.fit_info_,
              "stop": describe_fit(model.fit_info_)}
    return model, record


def _cached(folder: RunFolder, name: str, key: str, params: dict[str, Any],
            notice: Notice | None) -> tuple[Corrector, dict[str, Any]] | None:
    model_path, record_path = folder.model(name), folder.model_record(name)
    if not model_path.exists() and not record_path.exists():
        return None
    redo = f"; training {name} again"
    try:
        saved = json.loads(record_path.read_text(encoding="utf-8"))
        if not (isinstance(saved, dict) and isinstance(saved.get("record"), dict)):
            raise ValueError
    except FileNotFoundError:
        tell(notice, f"{record_path}: missing{redo}")
        return None
    except (OSError, ValueError, UnicodeDecodeError):
        tell(notice, f"{record_path}: not a training record{redo}")
        return None
    if saved.get("fingerprint") != key:
        tell(notice, f"{model_path}: {stale_reason(saved.get('code'), _other_training(model_path, name, params))}"
                     f"{redo}")
        return None
    if not model_path.is_file() or file_digest(model_path) != saved.get("sha256"):
        tell(notice, f"{model_path}: missing or changed since it was trained (another model copied over "
                     f"it, or a truncated file){redo}")
        return None
    try:
        model = load_corrector(model_path, expected=name)
    except InputError as exc:
        tell(notice, f"{exc}{redo}")
        return None
    if model.get_params() != params:
        tell(notice, f"{model_path}: holds a {name} of other hyper-parameters{redo}")
        return None
    return model, {**saved["record"], "reused": True}


def _other_training(model_path: Path, name: str, params: dict[str, Any]) -> str:
    """How a model of the same code but another fingerprint was trained: the options that differ
    from ``params`` (as its file holds them), else other training rows."""
    try:
        changed = changes_text(load_corrector(model_path, expected=name).get_params(), params)
    except (InputError, OSError):
        return "trained on other data or with other options"
    return f"trained with {changed}" if changed else "trained on other training rows"


def train_correctors(folder: RunFolder, names: tuple[str, ...], options: dict[str, Any], data: TrainingSet,
                     workers: int | None = None, progress: TrainProgress | None = None,
                     notice: Notice | None = None, cluster: str | None = None,
                     ) -> tuple[dict[str, Corrector], dict[str, dict[str, Any]]]:
    """Train (or reuse) the correctors ``names`` with ``options`` on ``data``; saves them in ``folder``.

    Returns the models and their training records (``stop`` says in words why each fit stopped).
    """
    params = {name: make_corrector(name, **options).get_params() for name in names}
    keys = {name: fingerprint({"corrector": name, "params": params[name]}, data.X, data.Y, data.groups,
                               *(() if data.folds is None else (data.folds,)))
            for name in names}
    with folder.lock():
        done = {name: _cached(folder, name, keys[name], params[name], notice) for name in names}
        reused = [name for name in names if done[name] is not None]
        if reused:
            tell(notice, f"{'model' if len(reused) == 1 else 'models'} {', '.join(reused)} reused from "
                         f"{folder.root / 'models'} (trained on the same rows with the same options)")
        jobs = {name: (name, options, data.X, data.Y, data.groups, data.folds) for name in names if done[name] is None}
        labels = {name: progress_label(name, params[name], data.folds) for name in names}
        last: dict[str, tuple[int, int]] = {}  # the last (done, total) each training reported
        shows_stop = progress is not None and takes_message(progress, 4)

        def keep(name: str, result: tuple[Corrector, dict[str, Any]]) -> None:  # on disk as soon as it is done
            model, record = result
            stale = folder.corrected_folder(name)  # written by `vodrnn correct` with the model replaced here
            if stale.is_dir():
                shutil.rmtree(stale)
                tell(notice, f"{stale.name}/ removed: corrected by the {name} model that this training replaces")
            model.save(folder.model(name))
            write_json_atomic(folder.model_record(name), {"fingerprint": keys[name], "code": source_digest(),
                                                          "sha256": file_digest(folder.model(name)), "record": record})
            done[name] = (model, record)
            if record.get("status") not in (1, 2):
                return
            if shows_stop and name in last:  # stopped before its epochs: end its line there, saying why
                progress(labels[name], *last[name], record["stop"])
            else:
                tell(notice, f"{name}: {record['stop']}")

        def report(name: str, epochs: int, total: int) -> None:
            last[name] = (epochs, total)
            progress(labels[name], epochs, total)

        run_jobs(fit_worker, jobs, workers, None if progress is None else report, cluster=cluster, finished=keep)
        return {n: done[n][0] for n in names}, {n: done[n][1] for n in names}
