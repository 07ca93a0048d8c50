"""Progress output for the command line (the library reports progress through callbacks).

On a terminal, a tqdm bar per item (with its rate, e.g. frames/s).  Anywhere else (a
log file, a pipe, CI) a plain line when an item starts, at most one every
:data:`LINE_INTERVAL_S` while it runs (when a report arrives), and one when it ends, with the
counts and the time: no carriage returns, no escape codes.  Bars and lines appear on the first
report only, so a command that fails before any work prints none.

A callback may be given a ``message`` (e.g. the optimiser's "stopped in epoch 1094: no step
lowered the objective (mu above 1e10)"): the item ends there and says why, instead of a frozen
"73% 1094/1500".
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from typing import Protocol, TextIO

#: Items shorter than this [s] get no rate in their end line (it would measure the clock, not the work).
MIN_RATE_S = 0.05
#: Without a bar, a long item says how far it is at most this often [s].
LINE_INTERVAL_S = 30.0


class ProgressCallback(Protocol):
    """``progress(done, total, message=None)``: ``message`` ends the item with that reason."""

    def __call__(self, done: int, total: int, message: str | None = None) -> None: ...


def counted(n: int, unit: str, plural: str | None = None) -> str:
    """``n unit`` or ``n units`` (``plural`` where adding an s is wrong)."""
    return f"{n} {unit}" if n == 1 else f"{n} {plural or unit + 's'}"


def _rate(done: int, elapsed: float, unit: str) -> str:
    """``12.5 frame/s``, or below one a second the time each, as tqdm does: ``22.6 s/step``, not
    ``0.0 step/s``."""
    per_second = done / elapsed
    return f"{per_second:.1f} {unit}/s" if per_second >= 1 else f"{1 / per_second:.1f} s/{unit}"


class ItemProgress:
    """The output of one item (a sequence's VO, a corrector's training): a bar or plain lines.

    Parameters
    ----------
    desc : what the item is, e.g. "vo 00".
    unit : what is counted, e.g. "frame".
    stream : where to write (default: ``sys.stderr``).
    bar : draw a bar (default: when ``stream`` is a terminal).
    """

    def __init__(self, desc: str, unit: str = "it", stream: TextIO | None = None,
                 bar: bool | None = None) -> None:
        self.desc, self.unit = desc, unit
        self.stream = sys.stderr if stream is None else stream
        self.bar_wanted = self.stream.isatty() if bar is None else bar
        self.done, self.total = 0, 0
        self.started: float | None = None
        self.closed = False
        self._bar = None  # tqdm, created on the first report
        self._said = 0.0  # when the last plain line was written (time.monotonic)

    def update(self, done: int, total: int, message: str | None = None) -> None:
        """Report ``done`` of ``total``; with ``message``, end the item with that reason.

        Reports after the item ended (late ones from a worker process) are ignored.
        """
        if self.closed:
            return
        if self.started is None:
            self._start(total)
        self.done, self.total = done, total
        if self._bar is not None:
            if self._bar.total != total:
                self._bar.total = total
            self._bar.update(done - self._bar.n)
        if message is not None or done >= total:
            self.close(message)
        elif self._bar is None and (now := time.monotonic()) - self._said >= LINE_INTERVAL_S:
            self._said = now
            elapsed = now - self.started
            rate = f" ({_rate(self.done, elapsed, self.unit)})" if self.done else ""
            self._line(f"{self.done}/{counted(self.total, self.unit)} in {elapsed:.0f} s{rate}")

    def _start(self, total: int) -> None:
        self.started = self._said = time.monotonic()
        if self.bar_wanted:
            from tqdm import tqdm

            self._bar = tqdm(desc=self.desc, total=total, unit=self.unit, file=self.stream,
                             dynamic_ncols=True, leave=True)
        else:
            self._line(f"started, {counted(total, self.unit)}")

    def close(self, message: str | None = None) -> None:
        """End the item (again: nothing); an item never reported prints nothing."""
        if self.closed or self.started is None:
            self.closed = True
            return
        self.closed = True
        if self._bar is not None:
            if message is not None:
                self._bar.total = self._bar.n  # it ended here: not "73%", but the reason
                self._bar.set_postfix_str(message, refresh=False)
            self._bar.close()
            return
        elapsed = time.monotonic() - self.started
        state = "done" if self.total > 0 and self.done >= self.total else "stopped at"
        # not for an item done at once (a trajectory read in: "101604387 frame/s")
        rate = f" ({_rate(self.done, elapsed, self.unit)})" if self.done and elapsed >= MIN_RATE_S else ""
        reason = f": {message}" if message else ""
        self._line(f"{state} {self.done}/{counted(self.total, self.unit)} in {elapsed:.1f} s{rate}{reason}")

    def _line(self, text: str) -> None:
        print(f"{self.desc}: {text}", file=self.stream, flush=True)


@contextlib.contextmanager
def progress_bar(desc: str, unit: str = "frame", stream: TextIO | None = None
                 ) -> Iterator[ProgressCallback]:
    """Yield a ``progress(done, total, message=None)`` callback for one item (see :class:`ItemProgress`)."""
    item = ItemProgress(desc, unit, stream)
    try:
        yield item.update
    finally:
        item.close()
