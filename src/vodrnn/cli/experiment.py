"""``vodrnn experiment``: the paper's protocol on a KITTI-layout dataset, with the report."""

from __future__ import annotations

import argparse

from vodrnn.cli._args import add_parallel


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "experiment", help="run the paper's protocol: VO, training, correction, evaluation, report",
        description="Run the VO on every sequence of the split (cached), train the correctors on the "
                    "training parts, correct and evaluate the test parts, and write results.json, "
                    "report.md and index.html in OUT. Rerunning reuses what matches.")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--dataset", metavar="ROOT",
                       help="KITTI odometry root with sequences/ and poses/ (real or synthetic)")
    where.add_argument("--trajectories", metavar="EST_DIR",
                       help="folder of another VO's trajectories NN.txt (KITTI 12/13 columns) or NN.tum (TUM, "
                            "with --times), one a sequence of the split: the increment-only correctors are "
                            "trained and evaluated on them (needs --gt)")
    p.add_argument("--gt", metavar="GT_DIR", help="with --trajectories: folder of ground-truth NN.txt")
    p.add_argument("--times", metavar="ROOT", help="with --trajectories: KITTI root whose sequences/NN/times.txt "
                   "date TUM files (needed for NN.tum input)")
    p.add_argument("--config", default="paper", metavar="FILE",
                   help="experiment configuration: a TOML file or a shipped name, 'paper' or 'demo' "
                        "(default: paper)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_parallel(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vodrnn.cli._args import notice_printer
    from vodrnn.cli._stages import stage_bars
    from vodrnn.evaluation.report import format_table
    from vodrnn.experiment import load_config, run_experiment, split_sequences
    from vodrnn.run.sources import KittiSource

    from vodrnn.errors import InputError

    if args.trajectories is not None and args.gt is None:
        raise InputError("--trajectories needs --gt GT_DIR (the ground-truth poses NN.txt of its sequences)")
    if args.gt is not None and args.trajectories is None:
        raise InputError("--gt goes with --trajectories (a dataset root has its own poses/)")
    if args.times is not None and args.trajectories is None:
        raise InputError("--times goes with --trajectories (it dates TUM trajectories)")
    config = load_config(args.config)
    notice, notes = notice_printer("experiment"), []
    if args.trajectories is not None:
        from vodrnn.run.trajectory_source import TrajectorySource

        est = Path(args.trajectories).resolve()
        for sub in ("vo_poses", "logs", "models"):  # the run writes there: its input would change under it
            written = (Path(args.out) / sub).resolve()
            if est == written or written in est.parents:
                raise InputError(f"--trajectories {args.trajectories}: is in --out's {sub}/, which the run "
                                 "writes; copy the trajectories elsewhere or give another --out")

        source = TrajectorySource(args.trajectories, args.gt, split_sequences(config.split), args.times)
        notes = list(source.warnings)
        for line in notes:
            notice(line)
    else:
        source = KittiSource(args.dataset, split_sequences(config.split))
    with stage_bars() as progress:
        results = run_experiment(source, config, args.out, progress, args.workers, notice, args.cluster, notes)
    print(format_table(results))
    print(f"report: {Path(args.out).resolve() / 'index.html'}")
    return 0
