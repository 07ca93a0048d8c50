"""The headline benchmark: the paper's protocol on synthetic KITTI along the real trajectories.

Every sequence of the split (paper: 00 02 04 05 06 07 08 09 10) is rendered at full length
along its real KITTI ground-truth trajectory and streamed straight into the VO (no PNG on
disk), for several world seeds; every corrector of the configuration is trained on the
training parts; Table I is printed per corrector with the mean and spread over the seeds.

    PYTHONPATH=src python benchmarks/synthetic_kitti.py --out runs/bench [--seeds 0 1 2] [--config paper]
        [--detector klt] [--nuisance default] [--epochs N] [--length 1.0] [--workers N]
        [--cluster ray[=ADDRESS]] [--json FILE]

Each seed is one call of :func:`vodrnn.experiment.run_experiment` on a
:class:`~vodrnn.run.sources.SyntheticSource`: the same stages and cache as ``vodrnn
experiment``.  The figures go through the benchmark harness (table on stdout, JSON with
the load average and thread settings with ``--json``).

``--detector`` replaces the configuration's feature back end by its preset (the paper
configuration uses SIFT, about 2x slower than the KLT default). ``--length`` renders only
that fraction of each trajectory (for quick trials). Everything under ``OUT/seed_N`` is
cached and reused by a rerun; each seed folder holds its own report (``index.html``), and
``OUT`` the aggregate over the seeds (:mod:`vodrnn.evaluation.spread`: mean and sample
standard deviation, null in JSON and printed n=1 for a single seed; ``summary.json``,
``report.md``, ``index.html``).
Long: tens of minutes a seed on two cores.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from _harness import Bench, positive_int, run

from vodrnn.cli._stages import stage_bars
from vodrnn.datasets.synthetic import load_kitti_trajectory, load_nuisances
from vodrnn.evaluation.report import format_table
from vodrnn.evaluation.spread import format_aggregate, write_aggregate_report
from vodrnn.experiment import ExperimentConfig, load_config, run_experiment, split_sequences
from vodrnn.run.sources import SyntheticSource
from vodrnn.vo.config import DETECTORS, detector_preset


def run_seed(seed: int, config: ExperimentConfig, out: Path, nuisance: str, length: float,
             workers: int | None, cluster: str | None) -> tuple[dict, dict]:
    """The experiment on synthetic KITTI of one world seed (the run layer's stages); results and timings."""
    seqs = split_sequences(config.split)
    stretches = {s: range(int(round(length * len(load_kitti_trajectory(s))))) for s in seqs}
    source = SyntheticSource(stretches, seed, load_nuisances(nuisance))
    stamps: dict[str, float] = {}
    t0 = time.perf_counter()
    with stage_bars() as bars:  # bars on a terminal, plain lines in a log or pipe
        def progress(stage: str, item: str, done: int, total: int, message: str | None = None) -> None:
            stamps.setdefault(stage, time.perf_counter())
            bars(stage, f"{item}, seed {seed}", done, total, message)

        results = run_experiment(source, config, out / f"seed_{seed}", progress, workers,
                                 notice=lambda text: print(f"seed {seed}: {text}", file=sys.stderr),
                                 cluster=cluster,
                                 notes=[f"Synthetic KITTI, world seed {seed}, nuisances '{nuisance}'."])
        t_end = time.perf_counter()
    t_vo = stamps.get("train", stamps.get("report", t_end))
    frames = sum(len(r) for r in stretches.values()) if "vo" in stamps else 0
    return results, {"frames_rendered": frames, "vo_s": round(t_vo - t0, 1),
                     "frames_per_s": round(frames / max(t_vo - t0, 1e-9), 2) if frames else None,
                     "train_report_s": round(t_end - t_vo, 1)}


def main() -> None:
    bench = Bench("synthetic_kitti", __doc__)
    ap = bench.parser
    ap.add_argument("--out", required=True, type=Path,
                    help="results folder: OUT/seed_N a seed, the aggregate over the seeds in OUT (required)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="world seeds (default 0 1 2)")
    ap.add_argument("--config", default="paper",
                    help="experiment configuration: a shipped name (paper, demo) or a TOML file (default paper)")
    ap.add_argument("--detector", choices=DETECTORS,
                    help="replace the configuration's VO by this detector's preset (default: the configuration's)")
    ap.add_argument("--nuisance", default="default", help="default (the default), none or a TOML file")
    ap.add_argument("--epochs", type=positive_int,
                    help="override the configuration's epochs (default: the configuration's)")
    ap.add_argument("--length", type=float, default=1.0,
                    help="fraction of each trajectory to render, from its start (default 1.0)")
    ap.add_argument("--workers", type=positive_int,
                    help="processes of the local pool, or CPUs of a local Ray (default: one per core)")
    ap.add_argument("--cluster", help="'ray' or 'ray=ADDRESS' (default: the local process pool)")
    args = bench.parse()
    config = load_config(args.config)
    if args.detector:
        config = dataclasses.replace(config, vo=detector_preset(args.detector))
    if args.epochs is not None:
        config = dataclasses.replace(config, training=dataclasses.replace(config.training, epochs=args.epochs))
    per_seed = {}
    for seed in args.seeds:
        per_seed[seed], timing = run_seed(seed, config, args.out, args.nuisance, args.length, args.workers,
                                          args.cluster)
        bench.record(f"seed {seed}", timing)
        print(format_table(per_seed[seed]))
        agg = write_aggregate_report(args.out, {f"seed {s}": r for s, r in per_seed.items()},
                                     links={f"seed {s}": f"seed_{s}/index.html" for s in per_seed},
                                     title="vodrnn on synthetic KITTI over world seeds")
    for c, figures in agg["summary"].items():
        rot, tra = figures["mean_rot_reduction_percent"], figures["mean_trans_reduction_percent"]
        bench.record(c, {"rot_reduction_mean_percent": rot["mean"], "rot_reduction_sd_percent": rot["sd"],
                         "trans_reduction_mean_percent": tra["mean"], "trans_reduction_sd_percent": tra["sd"],
                         "parts_rot_improved_per_seed": "/".join(str(r["summary"][c]["parts_rot_improved"])
                                                                 for r in per_seed.values()),
                         "parts": figures["parts"]["mean"], "seeds": rot["n"]})
    print(f"\nconfig {config.name}, detector {config.vo.detector}, epochs {config.training.epochs}, "
          f"nuisances {args.nuisance}, length {args.length}")
    print(format_aggregate(agg))
    bench.finish()


if __name__ == "__main__":
    run(main)
