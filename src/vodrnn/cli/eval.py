"""``vodrnn eval``: KITTI devkit metrics of estimated trajectories."""

from __future__ import annotations

import argparse
from pathlib import Path

from vodrnn.evaluation.alignment import Alignment


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate trajectories against ground truth (KITTI devkit metrics)",
                       description="Evaluate estimated trajectories against ground truth. GT and EST "
                       "are two pose files, or two folders of NN.txt files (every trajectory in EST "
                       "is evaluated unless --seqs is given). Estimates may use the 13-column "
                       "indexed format with frames missing, or TUM (NN.tum, with --times).")
    p.add_argument("--gt", required=True, help="ground-truth pose file or folder")
    p.add_argument("--est", required=True, help="estimated pose file or folder")
    p.add_argument("--seqs", nargs="+", metavar="NN",
                   help="sequences to evaluate (folders; default: every NN.txt/NN.tum of --est); with two files, "
                   "the one name to label them")
    p.add_argument("--align", default="none", choices=[a.value for a in Alignment],
                   help="alignment of the estimate before t_rel, r_rel, ATE and RPE (default: none): "
                   "scale = one least-squares scale of the positions; scale_7dof = the scale of a Sim(3) "
                   "fit alone; 6dof = SE(3) (Umeyama); 7dof = Sim(3). RMSE_rot and RMSE_t (the "
                   "paper's) are never aligned")
    p.add_argument("--times", metavar="ROOT",
                   help="KITTI root whose sequences/NN/times.txt date TUM estimates (needed for NN.tum input)")
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    p.add_argument("--plots", metavar="DIR", help="write per sequence a trajectory PNG and the devkit's error plots "
                   "(against segment length and speed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vodrnn.evaluation.files import evaluate_files, format_table, write_json, write_plots
    from vodrnn.errors import InputError
    from vodrnn.fileio import check_not_input, check_writable

    if args.json:  # before the work: a bad output path must not cost the table
        check_writable(args.json, label="--json")
        check_not_input(args.json, {"--est": args.est, "--gt": args.gt}, "--json")
    if args.plots:
        check_writable(args.plots, folder=True, label="--plots")
        if args.json and Path(args.json).resolve() == Path(args.plots).resolve():
            raise InputError(f"--plots {args.plots}: is the --json file; give the figures a folder of their own")
    result = evaluate_files(args.gt, args.est, args.seqs, args.align, args.times)
    print(format_table(result))
    if args.json:
        write_json(args.json, result)
    if args.plots:
        write_plots(args.plots, result)
    return 0
