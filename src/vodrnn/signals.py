"""Signal handling around code that must not be cut in the middle or that replaces handlers.

A local Ray's start-up (``ray.init``) starts its processes one after the other and waits for
each: cut by Ctrl-C while its node was being built, ``ray.shutdown()`` did not know the node,
and the raylet's two agents were left running (for a minute, until their wait for the GCS
timed out); cut while its core worker was being built, the process crashed at exit
(SIGSEGV).  :func:`deferred` lets such a start-up finish and delivers the signal after it;
:func:`kept` puts back the handlers that it replaced.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


@contextmanager
def deferred(signum: int) -> Iterator[None]:
    """Hold back the signal ``signum`` within the block, then deliver it once to this process.

    Within the block the first such signal is only recorded; at the end it is raised again
    (``signal.raise_signal``) under the handler that was in place before, so that it has its
    usual effect there (Ctrl-C: ``KeyboardInterrupt`` at the end of the block), unless the
    block raised an exception of its own.  A second one is not held back (a start-up that
    hangs can still be stopped).  Outside the main thread, where Python runs no signal
    handler, and for a signal whose handler was not set from Python (which could not be put
    back), nothing is held back.

    Parameters
    ----------
    signum : the signal, e.g. ``signal.SIGINT``.
    """
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signum) is None:
        yield
        return
    arrived: list[int] = []

    def hold(number: int, frame: FrameType | None) -> None:
        arrived.append(number)
        signal.signal(signum, previous)

    previous = signal.signal(signum, hold)
    try:
        yield
    finally:
        signal.signal(signum, previous)
    if arrived:
        signal.raise_signal(signum)


@contextmanager
def kept(signum: int) -> Iterator[None]:
    """The handler of the signal ``signum`` at the start of the block is put back at its end.

    For code that replaces it: ``ray.init`` sets a SIGTERM handler of its own (``sys.exit``),
    and the C++ core worker it starts one that prints a crash dump, in the place of the
    caller's (the CLI's, which stops a run as Ctrl-C does).  A handler not set from Python
    cannot be put back, and none is outside the main thread.

    Parameters
    ----------
    signum : the signal, e.g. ``signal.SIGTERM``.
    """
    previous = signal.getsignal(signum)
    try:
        yield
    finally:
        if previous is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signum, previous)
