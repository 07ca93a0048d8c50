"""The paper's protocol end to end: VO (cached), training, correction, evaluation, report.

``run_experiment(root, config, out)`` works unchanged on the real KITTI odometry
dataset and on synthetic KITTI.  Everything it writes under ``out`` is reused by a
rerun with the same configuration, so an interrupted experiment resumes:

``out/logs/NN.npz``, ``out/vo_poses/NN.txt``
    VO logs and trajectories of every sequence the split needs (:mod:`vodrnn.vo.batch`).
``out/models/<corrector>.npz`` and ``.json``
    Trained correctors and their fingerprints (configuration and training data);
    a model is retrained only when its fingerprint changes.
``out/results.json``, ``out/report.md``, ``out/index.html``, ``out/figures/``
    The report (:mod:`vodrnn.evaluation.report`).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vodrnn import __version__
from vodrnn.datasets.kitti import Sequence
from vodrnn.drnn.correct import corrected_increments, part_pairs, part_trajectory
from vodrnn.drnn.correctors import CORRECTORS, Corrector, load_corrector, make_corrector
from vodrnn.drnn.inputs import TrainingSet
from vodrnn.drnn.protocol import load_training_set, log_ground_truth
from vodrnn.errors import InputError
from vodrnn.evaluation.report import PartResult, write_report
from vodrnn.fileio import write_text_atomic
from vodrnn.parallel import run_jobs
from vodrnn.splits import Split, get_split
from vodrnn.vo.batch import log_path, run_many
from vodrnn.vo.config import VOConfig
from vodrnn.vo.log import VOLog

PathLike = str | os.PathLike[str]
#: ``progress(stage, item, done, total)``: stage is "vo", "train" or "report".
StageProgress = Callable[[str, str, int, int], None]
#: Configurations shipped with the package, by name.
CONFIG_DIR = Path(__file__).parent / "configs"


@dataclass(frozen=True)
class ExperimentConfig:
    """What an experiment runs.

    Attributes
    ----------
    name : a label for the report.
    split : the train/test parts (:mod:`vodrnn.splits`).
    vo : the VO configuration.
    correctors : registry names (:data:`vodrnn.drnn.correctors.CORRECTORS`), reported in this order.
    training : options of every network corrector (``epochs``, ``seed``, ...).
    extra : the other tables of the file (e.g. ``demo``), kept for the tools that read them.
    """

    name: str
    split: Split
    vo: VOConfig
    correctors: tuple[str, ...]
    training: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible description (for results.json and fingerprints)."""
        return {"name": self.name, "correctors": list(self.correctors), "training": self.training,
                "vo": self.vo.to_dict(),
                "split": {"name": self.split.name,
                          "train": [vars(p) for p in self.split.train],
                          "test": [vars(p) for p in self.split.test]},
                **self.extra}


def load_config(spec: PathLike) -> ExperimentConfig:
    """Read an experiment configuration: a TOML file, or the name of a shipped one ("paper", "demo").

    The ``split`` key is "paper" or a split file, relative to the configuration file.
    """
    path = Path(spec)
    if not path.suffix and (CONFIG_DIR / f"{spec}.toml").is_file():
        path = CONFIG_DIR / f"{spec}.toml"
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        shipped = ", ".join(p.stem for p in CONFIG_DIR.glob("*.toml") if "split" not in p.stem)
        raise InputError(f"{path}: configuration not found (shipped ones: {shipped})") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: not a readable TOML configuration ({exc})") from None
    split_spec = str(data.pop("split", "paper"))
    split = get_split(split_spec if split_spec == "paper" else str(path.parent / split_spec))
    correctors = tuple(data.pop("correctors", ["drnn"]))
    unknown = [c for c in correctors if c not in CORRECTORS]
    if unknown:
        raise InputError(f"{path}: unknown corrector(s) {unknown}; choose from {sorted(CORRECTORS)}")
    try:
        vo = VOConfig.from_dict(data.pop("vo", {}))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: bad [vo] table ({exc})") from None
    return ExperimentConfig(name=str(data.pop("name", path.stem)), split=split, vo=vo,
                            correctors=correctors, training=dict(data.pop("training", {})), extra=data)


def split_sequences(split: Split) -> list[str]:
    """Every sequence a split touches, sorted."""
    return sorted({p.sequence for p in (*split.train, *split.test)})


def check_dataset(root: PathLike, split: Split) -> dict[str, Sequence]:
    """Open every sequence the split needs; one error naming all that are missing, before any work."""
    sequences, problems = {}, []
    for name in split_sequences(split):
        try:
            seq = Sequence(root, name)
        except InputError as exc:
            problems.append(str(exc))
            continue
        if seq.poses is None:
            problems.append(f"{Path(root) / 'poses' / f'{name}.txt'}: ground truth not found")
        sequences[name] = seq
    if problems:
        raise InputError(f"dataset {root} lacks what split {split.name!r} needs: " + "; ".join(problems))
    return sequences


def _fingerprint(name: str, config: ExperimentConfig, data: TrainingSet) -> str:
    h = hashlib.sha256(json.dumps({"corrector": name, "training": config.training,
                                   "version": __version__}, sort_keys=True).encode())
    for arr in (data.X, data.Y, data.groups):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def _network_options(config: ExperimentConfig) -> dict[str, Any]:
    return {k: v for k, v in config.training.items() if k in ("epochs", "seed", "hidden", "activation")}


def _fit_job(job: tuple, report: Callable[[int, int], None] | None) -> dict[str, Any]:
    """Fit one corrector and save it; returns its training record (runs in a worker process)."""
    name, options, X, Y, groups, model_path = job
    model = make_corrector(name, **options)
    t0 = time.perf_counter()
    model.fit(X, Y, groups=groups, progress=report)
    record: dict[str, Any] = {"samples": len(X), "seconds": round(time.perf_counter() - t0, 2)}
    record.update(getattr(model, "fit_info_", None) or {})
    history = getattr(model, "history_", None)
    if history:
        record["history"] = {k: np.asarray(v).tolist() for k, v in history.items()}
    model.save(model_path)
    return record


def train_correctors(out: Path, config: ExperimentConfig, data: TrainingSet,
                     progress: StageProgress | None = None, workers: int | None = None,
                     ) -> tuple[dict[str, Corrector], dict[str, Any]]:
    """Train (or reuse) every corrector of ``config``, in parallel processes.

    Returns the models (as saved in ``out/models``) and their training records.
    """
    records: dict[str, Any] = {}
    jobs = {}
    fingerprints = {name: _fingerprint(name, config, data) for name in config.correctors}
    for name in config.correctors:
        model_path, meta_path = out / "models" / f"{name}.npz", out / "models" / f"{name}.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        if meta.get("fingerprint") == fingerprints[name] and model_path.is_file():
            records[name] = {**meta["record"], "reused": True}
        else:
            jobs[name] = (name, _network_options(config), data.X, data.Y, data.groups, model_path)
    report = None if progress is None else (lambda n, d, t: progress("train", n, d, t))
    for name, record in run_jobs(_fit_job, jobs, workers, report).items():
        write_text_atomic(out / "models" / f"{name}.json",
                          json.dumps({"fingerprint": fingerprints[name], "record": record},
                                     default=float) + "\n")
        records[name] = record
    models = {name: load_corrector(out / "models" / f"{name}.npz") for name in config.correctors}
    return models, {name: records[name] for name in config.correctors}


def build_test_parts(out: Path, split: Split, gt_dir: Path,
                     models: dict[str, Corrector]) -> list[PartResult]:
    """VO and corrected trajectories of every test part, each starting at the part's GT pose."""
    parts = []
    for part in split.test:
        log = VOLog.load(log_path(out, part.sequence))
        gt_log, n_frames = log_ground_truth(log, gt_dir, part.sequence)
        pairs = part_pairs(log, part, n_frames)
        frames = np.asarray(log.frames[pairs.start: pairs.stop + 1])
        gt = gt_log[pairs.start: pairs.stop + 1]
        trajectories = {"vo": part_trajectory(log, pairs, gt[0])}
        for name, model in models.items():
            trajectories[name] = part_trajectory(log, pairs, gt[0], corrected_increments(log, model))
        parts.append(PartResult(part.sequence, frames, gt, trajectories))
    return parts


def train_and_report(out: PathLike, config: ExperimentConfig, gt_dir: PathLike,
                     progress: StageProgress | None = None, notes: list[str] | None = None,
                     workers: int | None = None) -> dict[str, Any]:
    """Everything after the VO: train the correctors on ``out/logs``, correct, evaluate, report.

    ``gt_dir`` holds the ground truth ``NN.txt`` of every sequence of the split.
    """
    out, gt_dir = Path(out), Path(gt_dir)
    data = load_training_set(out, gt_dir, config.split)
    models, records = train_correctors(out, config, data, progress, workers)
    parts = build_test_parts(out, config.split, gt_dir, models)
    if progress is not None:
        progress("report", "figures", 0, 1)
    results = write_report(out, parts, training=records,
                           config={**config.to_dict(), "version": __version__},
                           title=f"vodrnn experiment '{config.name}'",
                           notes=(notes or []) + [f"VO detector {config.vo.detector}; ground-truth scale "
                                                  f"(paper protocol); {len(data)} training frames."])
    if progress is not None:
        progress("report", "figures", 1, 1)
    return results


def run_experiment(root: PathLike, config: ExperimentConfig, out: PathLike,
                   progress: StageProgress | None = None, workers: int | None = None) -> dict[str, Any]:
    """Run the whole protocol and write the report in ``out``; returns the results dict."""
    out = Path(out)
    sequences = check_dataset(root, config.split)
    vo_report = None if progress is None else (lambda s, d, t: progress("vo", s, d, t))
    run_many(root, list(sequences), config.vo, out, workers=workers, progress=vo_report)
    return train_and_report(out, config, Path(root) / "poses", progress,
                            notes=[f"Dataset {Path(root).resolve()}."], workers=workers)
