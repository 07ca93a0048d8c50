"""The headline benchmark: the paper's protocol on synthetic KITTI along the real trajectories.

Every sequence of the split (paper: 00 02 04 05 06 07 08 09 10) is rendered at full length
along its real KITTI ground-truth trajectory and streamed straight into the VO (no PNG on
disk), for several world seeds; every corrector of the configuration is trained on the
training parts; Table I is printed per corrector with the mean and spread over the seeds.

    python benchmarks/synthetic_kitti.py --out runs/bench [--seeds 0 1 2] [--config paper]
        [--detector klt] [--nuisance default] [--epochs N] [--length 1.0] [--workers 2]

``--detector`` replaces the configuration's feature back end by its preset (the paper
configuration uses SIFT, about 2x slower than the KLT default). ``--length`` renders only
that fraction of each trajectory (for quick trials). Everything under ``OUT/seed_N`` is
cached and reused by a rerun; each seed folder holds its own report (``index.html``).
Long: tens of minutes a seed on two cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vodrnn.datasets.kitti import kitti_camera, write_poses
from vodrnn.datasets.synthetic import load_kitti_trajectory, load_nuisances, render_sequence, require_renderer
from vodrnn.evaluation.report import format_table
from vodrnn.experiment import ExperimentConfig, load_config, split_sequences, train_and_report
from vodrnn.geometry import rebase
from vodrnn.parallel import run_jobs
from vodrnn.vo.batch import log_path
from vodrnn.vo.config import VOConfig, detector_preset
from vodrnn.vo.log import VOLog
from vodrnn.vo.pipeline import MonocularVO


def _source(seq: str, seed: int, nuisance: str, n: int) -> dict:
    return {"synthetic": seq, "seed": seed, "nuisance": load_nuisances(nuisance).to_dict(), "frames": [0, n]}


def _stream_vo(job: tuple, report) -> str:
    """Render one sequence and run the VO on the stream; writes its log and ground truth."""
    seq, seed, nuisance, vo_dict, seed_dir, n = job
    poses = load_kitti_trajectory(seq)[:n]
    calibration, size = kitti_camera(seq)
    gt = rebase(poses)
    images = (image for image, _ in render_sequence(poses, calibration, size, load_nuisances(nuisance), seed))
    vo = MonocularVO(calibration, VOConfig.from_dict(vo_dict))
    log = vo.run_stream(images, range(n), seq, _source(seq, seed, nuisance, n), gt, report)
    log.save(log_path(seed_dir, seq))
    write_poses(Path(seed_dir) / "poses" / f"{seq}.txt", gt)
    return seq


def _cached(seed_dir: Path, seq: str, source: dict, vo: VOConfig) -> bool:
    path = log_path(seed_dir, seq)
    if not path.is_file() or not (seed_dir / "poses" / f"{seq}.txt").is_file():
        return False
    header = VOLog.load(path).header
    return header.get("source") == source and header.get("config") == vo.to_dict()


def run_seed(seed: int, config: ExperimentConfig, out: Path, nuisance: str, length: float,
             workers: int | None) -> dict:
    """VO on every sequence of the split for one world seed, then training and the report."""
    seed_dir = out / f"seed_{seed}"
    seqs = split_sequences(config.split)
    lengths = {s: int(round(length * len(load_kitti_trajectory(s)))) for s in seqs}
    jobs = {s: (s, seed, nuisance, config.vo.to_dict(), str(seed_dir), lengths[s])
            for s in sorted(seqs, key=lambda s: -lengths[s])  # longest first: better load balance
            if not _cached(seed_dir, s, _source(s, seed, nuisance, lengths[s]), config.vo)}
    bars: dict[tuple[str, str], tqdm] = {}

    def progress(stage: str, item: str, done: int, total: int) -> None:
        if (stage, item) not in bars:
            bars[(stage, item)] = tqdm(desc=f"seed {seed} {stage} {item}", total=total,
                                       unit="frame" if stage == "vo" else "epoch", leave=False)
        bars[(stage, item)].update(done - bars[(stage, item)].n)

    t0 = time.perf_counter()
    run_jobs(_stream_vo, jobs, workers, lambda s, d, t: progress("vo", s, d, t))
    t1 = time.perf_counter()
    results = train_and_report(seed_dir, config, seed_dir / "poses", progress,
                               notes=[f"Synthetic KITTI, world seed {seed}, nuisances '{nuisance}'."],
                               workers=workers)
    for bar in bars.values():
        bar.close()
    frames = sum(job[-1] for job in jobs.values())
    rate = f" ({frames / (t1 - t0):.1f} frames/s)" if frames else " (all cached)"
    print(f"seed {seed}: {frames} frames rendered + VO in {t1 - t0:.0f} s{rate}, training and report in "
          f"{time.perf_counter() - t1:.0f} s")
    return results


def aggregate(per_seed: dict[int, dict]) -> dict:
    """Mean and spread over seeds of every corrector's figures and reductions."""
    first = next(iter(per_seed.values()))
    correctors = list(first["summary"])
    parts = list(first["test_parts"])
    out: dict = {"seeds": list(per_seed), "summary": {}, "test_parts": {}}
    for c in correctors:
        rot = [r["summary"][c]["mean_rot_reduction_percent"] for r in per_seed.values()]
        tra = [r["summary"][c]["mean_trans_reduction_percent"] for r in per_seed.values()]
        improved = [r["summary"][c]["parts_rot_improved"] for r in per_seed.values()]
        out["summary"][c] = {"rot_reduction_mean": float(np.mean(rot)), "rot_reduction_std": float(np.std(rot)),
                             "trans_reduction_mean": float(np.mean(tra)),
                             "trans_reduction_std": float(np.std(tra)),
                             "parts_rot_improved_per_seed": improved, "parts": len(parts)}
    for p in parts:
        row = {"distance_m": first["test_parts"][p]["distance_m"]}
        for c in ["vo", *correctors]:
            for key in ("rmse_rot_deg", "rmse_trans_m"):
                v = [r["test_parts"][p][c][key] for r in per_seed.values()]
                row[f"{c}.{key}"] = (float(np.mean(v)), float(np.std(v)))
        out["test_parts"][p] = row
    return out


def format_aggregate(agg: dict) -> str:
    """Table I per corrector: mean (standard deviation) over seeds."""
    lines = [f"seeds: {agg['seeds']}"]
    for c, s in agg["summary"].items():
        lines.append(f"\n{c}: rotation RMSE reduction {s['rot_reduction_mean']:+.1f} % "
                     f"(sd {s['rot_reduction_std']:.1f}), translation RMSE reduction "
                     f"{s['trans_reduction_mean']:+.1f} % (sd {s['trans_reduction_std']:.1f}); "
                     f"parts with lower rotation RMSE per seed: {s['parts_rot_improved_per_seed']} of {s['parts']}")
        lines.append(f"  {'seq':>4} {'rot NN [deg]':>16} {'rot VO [deg]':>16} {'trans NN [m]':>16} "
                     f"{'trans VO [m]':>16} {'dist [m]':>9}")
        for p, row in agg["test_parts"].items():
            cells = [row[f"{c}.rmse_rot_deg"], row["vo.rmse_rot_deg"], row[f"{c}.rmse_trans_m"],
                     row["vo.rmse_trans_m"]]
            lines.append(f"  {p:>4} " + " ".join(f"{m:>9.2f} ({sd:4.2f})" for m, sd in cells)
                         + f" {row['distance_m']:>9.0f}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--detector", help="replace the configuration's VO by this detector's preset")
    ap.add_argument("--nuisance", default="default")
    ap.add_argument("--epochs", type=int, help="override the configuration's epochs")
    ap.add_argument("--length", type=float, default=1.0, help="fraction of each trajectory to render")
    ap.add_argument("--workers", type=int)
    args = ap.parse_args()
    require_renderer()
    config = load_config(args.config)
    if args.detector:
        config = dataclasses.replace(config, vo=detector_preset(args.detector))
    if args.epochs:
        config = dataclasses.replace(config, training={**config.training, "epochs": args.epochs})
    per_seed = {}
    for seed in args.seeds:
        per_seed[seed] = run_seed(seed, config, args.out, args.nuisance, args.length, args.workers)
        print(format_table(per_seed[seed]))
        agg = aggregate(per_seed)
        (args.out / "summary.json").write_text(json.dumps(agg, indent=2) + "\n")
    print(f"\nconfig {config.name}, detector {config.vo.detector}, epochs {config.training.get('epochs')}, "
          f"nuisances {args.nuisance}, length {args.length}")
    print(format_aggregate(aggregate(per_seed)))


if __name__ == "__main__":
    main()
