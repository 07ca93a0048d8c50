"""``vodrnn train``: fit a rotation-increment corrector on the VO logs of a run folder."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from vodrnn.cli._args import non_negative_int, positive_int

#: The registry's names (``vodrnn.drnn.correctors.CORRECTORS``, kept equal by a test), for the help
#: text: importing the registry costs a second (scipy), which ``vodrnn --help`` does not pay.
CORRECTOR_NAMES = ("drnn", "drnn_robust", "drnn3", "drnn3_drift", "drnn_drift", "affine", "affine_robust",
                   "affine_drift")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("train", help="train a drift-reducing corrector on VO logs",
                              description="Train a corrector (default: the paper's DRNN) on "
                              "OUT/logs/NN.npz against ground-truth poses.")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--runs", metavar="OUT", help="run folder holding logs/NN.npz")
    where.add_argument("--est", metavar="EST_DIR",
                       help="folder of another VO's trajectories NN.txt (KITTI 12/13 columns) or NN.tum "
                            "(TUM, with --times); increment-only correctors")
    p.add_argument("--times", metavar="ROOT",
                   help="with --est: KITTI root whose sequences/NN/times.txt date TUM files (needed for NN.tum input)")
    p.add_argument("--gt", required=True, metavar="POSES_DIR", help="folder of ground-truth NN.txt")
    p.add_argument("--split", default="paper", help="'paper' (the default) or a TOML/JSON split file")
    p.add_argument("--corrector", default="drnn", metavar="NAME",
                   help=f"the corrector to train, one of {', '.join(CORRECTOR_NAMES)} (default drnn; with --est an "
                   "increment-only one)")
    p.add_argument("--epochs", type=positive_int, help="maximum LM epochs (the networks; default 1500)")
    p.add_argument("--seed", type=non_negative_int, help="initialisation seed (the networks; default 0)")
    p.add_argument("--model", required=True, metavar="FILE", help="output model file (.npz)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vodrnn.cli._progress import progress_bar
    from vodrnn.drnn.correctors import CORRECTORS, increment_only, make_corrector
    from vodrnn.errors import InputError
    from vodrnn.fileio import check_not_input, check_writable, require_folder
    from vodrnn.run.config import TrainingOptions
    from vodrnn.run.correct import load_logs
    from vodrnn.run.layout import RunFolder
    from vodrnn.run.sources import PoseFolder
    from vodrnn.run.train import fit_worker, progress_label, training_set
    from vodrnn.splits import get_split
    from vodrnn.tables import unknown_key_message

    if args.corrector not in CORRECTORS:
        raise InputError(f"--corrector: {unknown_key_message(args.corrector, CORRECTORS)}"
                         .replace("unknown key", "unknown corrector"))
    model_path = check_writable(args.model, label="--model")  # before any work
    check_not_input(model_path, {"--est": args.est, "--gt": args.gt}, "--model")
    if args.times is not None and args.est is None:
        raise InputError("--times goes with --est (it dates TUM trajectories)")
    require_folder(args.gt, "--gt", "ground-truth NN.txt")
    split = get_split(args.split)
    corrector = make_corrector(args.corrector)
    given = {k: v for k, v in (("epochs", args.epochs), ("seed", args.seed)) if v is not None}
    unused = [f"--{k}" for k in given if k not in corrector.get_params()]
    if unused:
        raise InputError(f"{' and '.join(unused)}: corrector {args.corrector!r} has no such option (an affine map "
                         "is fitted by least squares, reweighted or not, not by LM epochs from a random start); "
                         "leave it out")
    options = TrainingOptions(**given)
    with contextlib.ExitStack() as held:
        if args.est is not None:
            from vodrnn.run.trajectory_source import TrajectorySource, trajectory_logs

            require_folder(args.est, "--est", "NN.txt or NN.tum")

            source = TrajectorySource(args.est, args.gt, sorted({p.sequence for p in split.train}), args.times)
            logs, gt = trajectory_logs(source), source
        else:
            folder = RunFolder(args.runs)
            # no other run writes the logs meanwhile; a folder we cannot write is read as it is
            held.enter_context(folder.lock(read_only=True))
            logs, gt = load_logs(folder), PoseFolder(Path(args.gt))
        if corrector.needs_moments and not all(log.header.get("moments", True) for log in logs.values()):
            raise InputError(f"corrector {args.corrector!r} reads the VO's feature moments, which trajectories "
                             f"lack; choose an increment-only corrector ({', '.join(increment_only())})")
        data = training_set(logs, gt, split)
        label = progress_label(args.corrector, corrector.get_params(), data.folds)
        with progress_bar(f"train {label}", unit="epoch") as progress:
            corrector, record = fit_worker((args.corrector, options.to_dict(), data.X, data.Y, data.groups,
                                            data.folds), progress)
        corrector.save(model_path)
    print(f"trained {corrector.name} on {len(data)} frames of split {split.name!r} ({record['stop']}): {model_path}")
    return 0
