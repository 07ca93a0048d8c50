"""The ``vodrnn`` command: argument parsing only; the work is done by the modules it calls.

Each sub-command lives in its own module ``vodrnn.cli.<name>`` exposing
``register(subparsers)``, which adds its parser and sets ``func`` to a function
``(args) -> int`` (the exit code).  Registering imports nothing heavy (the work
modules are imported by ``func``), so ``vodrnn --help`` is quick.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from vodrnn import __version__
from vodrnn.errors import InputError

#: Sub-command modules, in the order ``vodrnn --help`` lists them.
COMMANDS = ["demo", "experiment", "synth", "vo", "train", "correct", "eval"]
#: Options whose value may start with "-" (so that "--frames -5:10" reaches our own check).
_DASH_VALUES = ("--frames",)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="vodrnn",
        description="Monocular visual odometry on KITTI-style data with learned drift reduction.",
    )
    parser.add_argument("--version", action="version", version=f"vodrnn {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"vodrnn.cli.{name}").register(sub)
    return parser


def _join_dash_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    for token in argv:
        if out and out[-1] in _DASH_VALUES and token.startswith("-") and not token.startswith("--"):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``vodrnn`` console script; returns the exit code.

    A user error (:class:`~vodrnn.errors.InputError`) is printed on one line and
    gives exit code 2, as argparse does for bad arguments.
    """
    try:
        args = build_parser().parse_args(_join_dash_values(sys.argv[1:] if argv is None else list(argv)))
    except SystemExit as exc:  # --help, --version, or argparse's own usage error (exit 2)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"vodrnn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vodrnn {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
