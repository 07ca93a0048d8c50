"""How many threads the numerical kernels use: chosen by the library, not by environment variables.

Each kernel limits its libraries' thread pools for the time it runs and restores
them afterwards: the LM-BR trainer the BLAS pools (through threadpoolctl), the VO
OpenCV's.  The defaults were measured on a 2-core machine: the LM-BR epoch's
products (a few 453 x 453 and 10,000 x 465 problems) ran 2-7 times faster on one
BLAS thread than on two, and many times faster when other processes shared the
cores (a multi-threaded OpenBLAS spins while it waits for a core); the VO's
OpenCV calls (FAST, pyramidal Lucas-Kanade on ~1500 points) gain little from a
second thread and lose much when the cores are shared.  Both defaults are one
thread; :func:`configure` changes them for the process, and the kernels take a
``threads`` argument for one call.  ``0`` means "leave the library's own setting"
(usually one thread a core).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

_defaults = {"blas": 1, "opencv": 1}


def thread_count(value: Any, name: str) -> int:
    """``value`` as a thread count, an integer >= 0 (0 = the library's own setting); ValueError
    naming ``name`` otherwise."""
    try:
        n = int(value)
    except (TypeError, ValueError, OverflowError):
        n = -1
    if isinstance(value, bool) or n != value or n < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return n


def configure(*, blas: int | None = None, opencv: int | None = None) -> None:
    """Set the process-wide default thread counts (None keeps one; 0 = the library's own)."""
    for key, value in (("blas", blas), ("opencv", opencv)):
        if value is not None:
            _defaults[key] = thread_count(value, f"{key} threads")


def defaults() -> dict[str, int]:
    """The current default thread counts, ``{"blas": n, "opencv": n}``."""
    return dict(_defaults)


def _resolve(kind: str, threads: int | None) -> int:
    return _defaults[kind] if threads is None else thread_count(threads, "threads")


@contextmanager
def blas_threads(threads: int | None = None) -> Iterator[None]:
    """Limit the BLAS pools (numpy's, scipy's, OpenCV's OpenBLAS) within the block.

    ``threads``: the count; None = the default of :func:`configure`; 0 = no limit.  Blocks in
    several threads at once leave the pools as they were: threadpoolctl lets one thread at a time
    control OpenBLAS's process-wide pool (another's limits are ignored meanwhile).
    """
    n = _resolve("blas", threads)
    if n == 0:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=n, user_api="blas"):
        yield


#: opencv_threads blocks running now, in any thread, and OpenCV's setting before the first of them.
_opencv_users = {"count": 0, "saved": 0}
_opencv_lock = threading.Lock()


@contextmanager
def opencv_threads(threads: int | None = None) -> Iterator[None]:
    """Set OpenCV's thread count within the block (as :func:`blas_threads`), then restore it.

    Safe to use from several threads at once: the first block to enter saves the process-wide
    setting and the last to leave restores it; a block that leaves while others run puts back the
    count it found (so a nested block in one thread restores the outer block's; while blocks of
    different counts overlap in several threads, the count is one of theirs).  (A save and restore
    per block let two VOs in two threads leave the process at 1 thread: one block restored the
    count the other had set.)
    """
    n = _resolve("opencv", threads)
    if n == 0:
        yield
        return
    import cv2

    with _opencv_lock:
        found = cv2.getNumThreads()
        if _opencv_users["count"] == 0:
            _opencv_users["saved"] = found
        _opencv_users["count"] += 1
        cv2.setNumThreads(n)
    try:
        yield
    finally:
        with _opencv_lock:
            _opencv_users["count"] -= 1
            cv2.setNumThreads(_opencv_users["saved"] if _opencv_users["count"] == 0 else found)
