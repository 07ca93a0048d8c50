"""The ``vodrnn`` command: argument parsing only; the work is done by the modules it calls.

Each sub-command lives in its own module ``vodrnn.cli.<name>`` exposing
``register(subparsers)``, which adds its parser and sets ``func`` to a function
``(args) -> int`` (the exit code).  Registering imports nothing heavy (the work
modules are imported by ``func``), so ``vodrnn --help`` is quick.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any, NoReturn

from vodrnn import __version__
from vodrnn.errors import InputError

#: Sub-command modules, in the order ``vodrnn --help`` lists them.
COMMANDS = ["demo", "experiment", "synth", "vo", "train", "correct", "eval"]
#: Failures of the storage rather than of vodrnn (a full disk or quota, a read-only or locked file):
#: one line and exit code 1 instead of a traceback.
STORAGE_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM)
#: Options whose value may start with "-" (so that "--frames -5:10" reaches our own check).
_DASH_VALUES = ("--frames",)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that a run stops as it does on Ctrl-C."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


def interrupt_on_sigterm() -> Any:
    """From now on, SIGTERM (``kill``, a job scheduler) unwinds the main thread like Ctrl-C.

    Python's default for SIGTERM ends the process at once: the worker and renderer processes
    it started would be left running and temporary files behind.  Raised as
    :class:`Terminated` (a ``KeyboardInterrupt``), it runs the same clean-up as Ctrl-C: the
    pools stop their workers, partial outputs are not left in place.  Must be called from the
    main thread; returns the previous handler.
    """
    return signal.signal(signal.SIGTERM, _raise_terminated)


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """:func:`interrupt_on_sigterm` within the block (nothing outside the main thread).

    A ``KeyboardInterrupt`` that leaves the block after a SIGTERM is raised as
    :class:`Terminated`: Ray's blocking calls (``ray.wait``, ``ray.get``) check for signals
    themselves and raise a ``KeyboardInterrupt`` of their own in place of the handler's.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []

    def terminated(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        _raise_terminated(signum, frame)

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    except KeyboardInterrupt as exc:
        if received and not isinstance(exc, Terminated):
            raise Terminated() from exc
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, as every other error of the CLI: argparse
    prints its usage block first (the options of a command can fill the screen), this parser says
    where the options are listed instead. Its sub-command parsers are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (options: {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every sub-command."""
    parser = OneLineParser(
        prog="vodrnn",
        description="Monocular visual odometry on KITTI-style data with learned drift reduction.",
    )
    parser.add_argument("--version", action="version", version=f"vodrnn {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"vodrnn.cli.{name}").register(sub)
    for command in sub.choices.values():
        command.set_defaults(command_parser=command)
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
    gives exit code 2, as argparse does for bad arguments; a storage failure
    (:data:`STORAGE_ERRORS`) one line and exit code 1.
    """
    parser = build_parser()
    tokens = _join_dash_values(sys.argv[1:] if argv is None else list(argv))
    try:
        args, extra = parser.parse_known_args(tokens)
        if extra:  # said by the command they were given to (vodrnn's own or a sub-command's), with its --help
            given_to_vodrnn = tokens.index(extra[0]) < tokens.index(args.command)
            (parser if given_to_vodrnn else args.command_parser).error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # --help, --version, or argparse's own usage error (exit 2)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        with sigterm_as_interrupt():
            if "=" in (getattr(args, "cluster", None) or "") and getattr(args, "workers", None) is not None:
                raise InputError(f"--workers {args.workers}: a cluster at an address uses the CPUs its nodes "
                                 "offer; leave --workers out (it sets the local pool or a local Ray)")
            code = int(args.func(args) or 0)
            if sys.stdout is not None:  # None when the shell closed it (>&-)
                sys.stdout.flush()  # a reader that left shows here (BrokenPipeError), not at exit
            return code
    except InputError as exc:
        print(f"vodrnn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"vodrnn {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"vodrnn {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of our output left (vodrnn eval ... | head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing more to flush at exit
        return 128 + signal.SIGPIPE
    except OSError as exc:
        if exc.errno not in STORAGE_ERRORS:
            raise  # a bug's traceback stays
        print(f"vodrnn {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
