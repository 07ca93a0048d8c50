"""``vodrnn eval``: KITTI devkit metrics of estimated trajectories."""

from __future__ import annotations

import argparse

from vodrnn.evaluation.files import evaluate_files, write_json, write_plots
from vodrnn.evaluation.metrics import Alignment

_COLUMNS = [("t_rel_percent", "t_rel[%]"), ("r_rel_deg_per_100m", "r_rel[deg/100m]"),
            ("ate_m", "ATE[m]"), ("rpe_trans_m", "RPE_t[m]"), ("rpe_rot_deg", "RPE_r[deg]"),
            ("rmse_rot_deg", "RMSE_rot[deg]"), ("rmse_trans_m", "RMSE_t[m]"),
            ("distance_m", "dist[m]"), ("frames", "frames")]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate trajectories against ground truth (KITTI devkit metrics)",
                       description="Evaluate estimated trajectories against ground truth. GT and EST "
                       "are two KITTI pose files, or two folders of NN.txt files (every file in EST "
                       "is evaluated unless --seqs is given). Estimates may use the 13-column "
                       "indexed format with frames missing.")
    p.add_argument("--gt", required=True, help="ground-truth pose file or folder")
    p.add_argument("--est", required=True, help="estimated pose file or folder")
    p.add_argument("--seqs", nargs="+", metavar="NN", help="sequences to evaluate (folders)")
    p.add_argument("--align", default="none", choices=[a.value for a in Alignment],
                   help="alignment of the estimate before the metrics (default: none)")
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    p.add_argument("--plots", metavar="DIR", help="write trajectory and segment-error PNGs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    result = evaluate_files(args.gt, args.est, args.seqs, args.align)
    table = result.to_dict()
    rows = list(table["sequences"].items()) + [("mean", table["mean"])]
    print(f"alignment: {result.alignment.value}")
    print("seq   " + " ".join(f"{label:>15}" for _, label in _COLUMNS))
    for name, metrics in rows:
        print(f"{name:<5} " + " ".join(f"{metrics[key]:>15.4f}" for key, _ in _COLUMNS))
    if args.json:
        write_json(args.json, result)
    if args.plots:
        write_plots(args.plots, result)
    return 0
