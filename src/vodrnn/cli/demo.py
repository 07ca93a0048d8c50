"""``vodrnn demo``: render a small synthetic KITTI and run the whole experiment on it."""

from __future__ import annotations

import argparse

from vodrnn.cli._args import add_parallel


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="the main job on embedded data: synthetic KITTI, VO, DRNN, report",
        description="Render short stretches of real KITTI trajectories as a synthetic KITTI "
                    "(default nuisances), streamed straight into the VO, run the experiment with the "
                    "demo configuration and print Table I. Needs no data; a few minutes on two cores.")
    p.add_argument("--out", default="vodrnn-demo", metavar="DIR",
                   help="output folder (default: ./vodrnn-demo); rerunning reuses what it holds")
    p.add_argument("--config", default="demo", metavar="FILE",
                   help="configuration with a [demo] table (default: the shipped demo)")
    p.add_argument("--keep-dataset", action="store_true",
                   help="also write the rendered frames as a KITTI dataset in DIR/dataset (PNG) "
                        "and read them back from there")
    add_parallel(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vodrnn.cli._args import notice_printer
    from vodrnn.cli._stages import stage_bars
    from vodrnn.demo import run_demo
    from vodrnn.evaluation.report import format_table

    with stage_bars() as progress:
        results = run_demo(args.out, args.config, progress, args.workers, notice_printer("demo"), args.cluster,
                           args.keep_dataset)
    print(format_table(results))
    print(f"report: {Path(args.out).resolve() / 'index.html'}")
    return 0
