"""Argument types and output helpers shared by several commands."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from vodrnn.errors import InputError
from vodrnn.frames import FrameRange


def parse_frames(text: str) -> FrameRange:
    """``--frames A:B`` as a :class:`~vodrnn.frames.FrameRange` (argparse shows our message)."""
    try:
        return FrameRange.parse(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--frames {text!r}: ")) from None


def _whole_number(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = minimum - 1
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (epochs, workers)."""
    return _whole_number(text, 1)


def non_negative_int(text: str) -> int:
    """A whole number >= 0 (seeds)."""
    return _whole_number(text, 0)


def add_parallel(parser: argparse.ArgumentParser) -> None:
    """``--workers N`` and ``--cluster SPEC``."""
    parser.add_argument("--workers", type=positive_int, metavar="N",
                        help="parallel processes (default: one per core); with --cluster ray the CPUs "
                             "of the local Ray; refused with ray=ADDRESS, whose cluster has its own")
    parser.add_argument("--cluster", metavar="SPEC",
                        help="run the jobs on a cluster: 'ray' (a local Ray) or 'ray=ADDRESS' "
                             "(default: this machine's process pool)")


def notice_printer(command: str) -> Callable[[str], None]:
    """A ``notice(text)`` callback printing ``vodrnn COMMAND: text`` on stderr."""
    def notice(text: str) -> None:
        print(f"vodrnn {command}: {text}", file=sys.stderr, flush=True)
    return notice
