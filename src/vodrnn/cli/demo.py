"""``vodrnn demo``: render a small synthetic KITTI and run the whole experiment on it."""

from __future__ import annotations

import argparse
from pathlib import Path

from vodrnn.cli._stages import stage_bars
from vodrnn.demo import run_demo
from vodrnn.evaluation.report import format_table


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="the main job on embedded data: synthetic KITTI, VO, DRNN, report",
        description="Render short stretches of real KITTI trajectories as a synthetic KITTI "
                    "dataset (default nuisances), run the experiment with the demo configuration "
                    "and print Table I. Needs no data; a few minutes on two cores.")
    p.add_argument("--out", default="vodrnn-demo", metavar="DIR",
                   help="output folder (default: ./vodrnn-demo); rerunning reuses what it holds")
    p.add_argument("--config", default="demo", metavar="FILE",
                   help="configuration with a [demo] table (default: the shipped demo)")
    p.add_argument("--workers", type=int, metavar="N", help="VO processes (default: one per core)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    with stage_bars() as progress:
        results = run_demo(args.out, args.config, progress, args.workers)
    print(format_table(results))
    print(f"report: {Path(args.out).resolve() / 'index.html'}")
    return 0
