"""Signal handling around code that replaces the process's signal handlers."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager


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
