"""``vodrnn correct``: apply a trained corrector to every VO log of a run folder."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("correct", help="write corrected trajectories of a run folder",
                              description="Write OUT/<corrector>_poses/NN.txt for every "
                              "OUT/logs/NN.npz, the same frames as OUT/vo_poses/NN.txt.")
    p.add_argument("--runs", required=True, metavar="OUT", help="run folder holding logs/NN.npz")
    p.add_argument("--model", required=True, help="model file written by 'vodrnn train'")
    p.add_argument("--gt", metavar="POSES_DIR",
                   help="start each trajectory at the ground-truth pose of its first frame")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vodrnn.cli._progress import progress_bar
    from vodrnn.drnn.correctors import load_corrector
    from vodrnn.errors import InputError
    from vodrnn.run.correct import correct_logs, load_logs
    from vodrnn.run.layout import RunFolder
    from vodrnn.run.sources import PoseFolder

    corrector = load_corrector(args.model)
    if args.gt is not None and not Path(args.gt).is_dir():
        raise InputError(f"{args.gt}: ground-truth folder not found (--gt needs a folder of NN.txt)")
    folder = RunFolder(args.runs)
    logs = load_logs(folder)
    with progress_bar(f"correct {corrector.name}", unit="sequence") as progress:
        written = correct_logs(folder, logs, corrector, None if args.gt is None else PoseFolder(Path(args.gt)),
                               progress=progress)
    print(f"wrote {len(written)} trajectories to {written[0].parent}")
    return 0
