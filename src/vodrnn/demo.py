"""``vodrnn demo``: render a small synthetic KITTI and run the experiment on it.

The stretches come from the ``[demo]`` table of the configuration (``configs/demo.toml``):
each ``[[demo.stretch]]`` names a shipped KITTI trajectory and a frame range, rendered
as the sequence of that name (so it gets that sequence's KITTI calibration).  A stretch
whose rendering is already on disk with the same parameters is not rendered again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import (load_kitti_trajectory, load_nuisances, require_renderer,
                                       write_sequence)
from vodrnn.errors import InputError
from vodrnn.experiment import ExperimentConfig, StageProgress, load_config, run_experiment

PathLike = str | os.PathLike[str]


def _rendered(seq_dir: Path, seed: int, frames: range, nuisances: dict[str, Any]) -> bool:
    meta_path = seq_dir / "synth.json"
    if not meta_path.is_file():
        return False
    meta = json.loads(meta_path.read_text())
    return (meta.get("seed") == seed and meta.get("nuisances") == nuisances
            and meta.get("frames", {}).get("start") == frames.start
            and meta.get("frames", {}).get("stop") == frames.stop)


def render_demo_dataset(root: PathLike, config: ExperimentConfig,
                        progress: Callable[[str, int, int], None] | None = None) -> Path:
    """Render the stretches of ``config.extra["demo"]`` under ``root`` (KITTI layout); returns ``root``."""
    demo = config.extra.get("demo")
    if not demo or not demo.get("stretch"):
        raise InputError(f"configuration {config.name!r} has no [[demo.stretch]] tables")
    require_renderer()
    root = Path(root)
    seed = int(demo.get("seed", 0))
    nuisances = load_nuisances(str(demo.get("nuisance", "default")))
    for stretch in demo["stretch"]:
        name = str(stretch["trajectory"])
        poses = load_kitti_trajectory(name)
        frames = range(*stretch["frames"])
        if _rendered(root / "sequences" / name, seed, frames, nuisances.to_dict()):
            continue
        calibration, size = kitti_camera(name)
        report = None if progress is None else (lambda d, t, n=name: progress(n, d, t))
        write_sequence(root, name, poses, calibration, size, nuisances, seed, frames,
                       source=f"KITTI ground truth {name}, frames {frames.start}:{frames.stop}",
                       progress=report)
    return root


def run_demo(out: PathLike, config: PathLike = "demo", progress: StageProgress | None = None,
             workers: int | None = None) -> dict[str, Any]:
    """Render the demo dataset into ``out/dataset`` and run the experiment into ``out``."""
    cfg = load_config(config)
    out = Path(out)
    render_report = None if progress is None else (lambda n, d, t: progress("render", n, d, t))
    root = render_demo_dataset(out / "dataset", cfg, render_report)
    return run_experiment(root, cfg, out, progress, workers)
