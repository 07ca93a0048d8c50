"""``vodrnn experiment``: the paper's protocol on a KITTI-layout dataset, with the report."""

from __future__ import annotations

import argparse
from pathlib import Path

from vodrnn.cli._stages import stage_bars
from vodrnn.evaluation.report import format_table
from vodrnn.experiment import load_config, run_experiment


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "experiment", help="run the paper's protocol: VO, training, correction, evaluation, report",
        description="Run the VO on every sequence of the split (cached), train the correctors on the "
                    "training parts, correct and evaluate the test parts, and write results.json, "
                    "report.md and index.html in OUT. Rerunning reuses what matches.")
    p.add_argument("--dataset", required=True, metavar="ROOT",
                   help="KITTI odometry root with sequences/ and poses/ (real or synthetic)")
    p.add_argument("--config", default="paper", metavar="FILE",
                   help="experiment configuration: a TOML file or a shipped name, 'paper' or 'demo' "
                        "(default: paper)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--workers", type=int, metavar="N", help="VO processes (default: one per core)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    with stage_bars() as progress:
        results = run_experiment(args.dataset, config, args.out, progress, args.workers)
    print(format_table(results))
    print(f"report: {Path(args.out).resolve() / 'index.html'}")
    return 0
