"""``vodrnn train``: fit a rotation-increment corrector on the VO logs of a run folder."""

from __future__ import annotations

import argparse

from vodrnn.cli._progress import progress_bar
from vodrnn.drnn.correctors import CORRECTORS, make_corrector
from vodrnn.drnn.protocol import train
from vodrnn.splits import get_split


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("train", help="train a drift-reducing corrector on VO logs",
                              description="Train a corrector (default: the paper's DRNN) on "
                              "OUT/logs/NN.npz against ground-truth poses.")
    p.add_argument("--runs", required=True, metavar="OUT", help="run folder holding logs/NN.npz")
    p.add_argument("--gt", required=True, metavar="POSES_DIR", help="folder of ground-truth NN.txt")
    p.add_argument("--split", default="paper", help="'paper' or a TOML/JSON split file")
    p.add_argument("--corrector", default="drnn", choices=sorted(CORRECTORS))
    p.add_argument("--epochs", type=int, default=1500, help="maximum LM epochs (DRNNs)")
    p.add_argument("--seed", type=int, default=0, help="initialisation seed (DRNNs)")
    p.add_argument("--model", required=True, help="output model file (.npz)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    split = get_split(args.split)
    corrector = make_corrector(args.corrector, epochs=args.epochs, seed=args.seed)
    with progress_bar(f"train {args.corrector}", unit="epoch") as progress:
        data = train(args.runs, args.gt, split, corrector, progress)
    corrector.save(args.model)
    info = getattr(corrector, "fit_info_", None)
    detail = "" if not info or "gamma" not in info else (f" ({info['epochs']} epochs, {info['message']}, "
                                      f"effective parameters {info['gamma']:.0f})")
    print(f"trained {corrector.name} on {len(data)} frames of split {split.name!r}{detail}: {args.model}")
    return 0
