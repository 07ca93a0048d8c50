"""``vodrnn demo``: the experiment on a small synthetic KITTI, rendered on the fly.

The stretches come from the ``[demo]`` table of the configuration (``configs/demo.toml``):
each ``[[demo.stretch]]`` names a shipped KITTI trajectory and a frame range, rendered
as the sequence of that name (so it gets that sequence's KITTI calibration).  By
default the frames are streamed straight into the VO (:class:`~vodrnn.run.sources.SyntheticSource`),
each job's frames rendered by a child process beside its VO (:mod:`vodrnn.datasets.synthetic.farm`);
with ``keep_dataset`` they are also written as a KITTI folder ``OUT/dataset`` and
the experiment reads them back from there.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vodrnn.errors import InputError
from vodrnn.experiment import StageProgress, run_experiment, split_sequences
from vodrnn.parallel import run_jobs
from vodrnn.run.cache import Notice
from vodrnn.run.config import DemoOptions, ExperimentConfig, load_config
from vodrnn.run.layout import RunFolder

if TYPE_CHECKING:
    from vodrnn.run.sources import SyntheticSource

PathLike = str | os.PathLike[str]


def _demo_options(config: ExperimentConfig) -> DemoOptions:
    if config.demo is None:
        raise InputError(f"configuration {config.name!r} has no [demo] table with [[demo.stretch]] tables")
    return config.demo


def render_worker(job: tuple, report: Callable[[int, int], None] | None) -> str:
    """Render one stretch as a KITTI sequence under a dataset root (in a worker process)."""
    from vodrnn.datasets.kitti import kitti_camera
    from vodrnn.datasets.synthetic import load_kitti_trajectory, write_sequence

    root, name, frames, nuisances, seed = job
    calibration, size = kitti_camera(name)
    write_sequence(root, name, load_kitti_trajectory(name), calibration, size, nuisances, seed, frames,
                   source=f"KITTI ground truth {name}", progress=report,
                   renderers=1)  # one renderer a job: the pool's processes already fill the cores
    return name


def render_demo_dataset(root: PathLike, config: ExperimentConfig, workers: int | None = None,
                        progress: Callable[[str, int, int], None] | None = None,
                        cluster: str | None = None) -> Path:
    """Write the stretches of ``config.demo`` under ``root`` in KITTI layout; returns ``root``.

    A stretch whose ``synth.json`` records the same seed, nuisances and frames is not rendered again.
    """
    import json

    from vodrnn.datasets.synthetic import require_renderer

    demo = _demo_options(config)
    require_renderer()
    root = Path(root).absolute()  # a job may run in another working directory (a Ray worker elsewhere)
    jobs = {}
    for stretch in demo.stretches:
        meta_path = root / "sequences" / stretch.trajectory / "synth.json"
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8")) if meta_path.is_file() else {}
        except (OSError, ValueError):
            meta = {}
        same = (isinstance(meta, dict) and meta.get("seed") == demo.seed
                and meta.get("nuisances") == demo.nuisances.to_dict()
                and meta.get("frames", {}).get("start") == stretch.frames.start
                and meta.get("frames", {}).get("stop") == stretch.frames.stop)
        if not same:
            jobs[stretch.trajectory] = (os.fspath(root), stretch.trajectory, stretch.frames, demo.nuisances, demo.seed)
    run_jobs(render_worker, jobs, workers, progress, cluster=cluster)
    return root


def demo_source(config: ExperimentConfig) -> SyntheticSource:
    """The demo's stretches as a :class:`~vodrnn.run.sources.SyntheticSource` (rendered on the fly)."""
    from vodrnn.run.sources import SyntheticSource

    demo = _demo_options(config)
    return SyntheticSource({s.trajectory: s.frames for s in demo.stretches}, demo.seed, demo.nuisances)


def run_demo(out: PathLike, config: PathLike = "demo", progress: StageProgress | None = None,
             workers: int | None = None, notice: Notice | None = None, cluster: str | None = None,
             keep_dataset: bool = False) -> dict[str, Any]:
    """Run the experiment of ``config`` on its demo stretches into ``out``; returns the results.

    With ``keep_dataset`` the stretches are written to ``out/dataset`` (KITTI layout,
    PNG images) and read back from there; else they are streamed into the VO.
    """
    cfg = load_config(config)
    demo = _demo_options(cfg)
    missing = sorted(set(split_sequences(cfg.split)) - {s.trajectory for s in demo.stretches})
    if missing:
        raise InputError(f"configuration {cfg.name!r}: the split needs sequence(s) {', '.join(missing)} "
                         "that no [[demo.stretch]] renders")
    lengths = {s.trajectory: len(s.frames) for s in demo.stretches}
    cfg.split.check_lengths(lengths.__getitem__)  # before any rendering (--keep-dataset renders first)
    folder = RunFolder(out)
    folder.check_writable(split_sequences(cfg.split))
    from vodrnn.parallel import cluster_session

    # the folder first (another run holding it stops this one before Ray starts), then one Ray
    # start-up that rendering and the experiment share
    with folder.lock(), cluster_session(cluster, workers, notice):
        if keep_dataset:
            from vodrnn.run.sources import KittiSource

            render = None if progress is None else (lambda n, d, t: progress("render", n, d, t))
            root = render_demo_dataset(folder.dataset, cfg, workers, render, cluster)
            source = KittiSource(root, [s.trajectory for s in demo.stretches])
        else:
            source = demo_source(cfg)
        return run_experiment(source, cfg, out, progress, workers, notice, cluster)
