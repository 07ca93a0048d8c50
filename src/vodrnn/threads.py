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

    ``threads``: the count; None = the default of :func:`configure`; 0 = no limit.
    """
    n = _resolve("blas", threads)
    if n == 0:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=n, user_api="blas"):
        yield


@contextmanager
def opencv_threads(threads: int | None = None) -> Iterator[None]:
    """Set OpenCV's thread count within the block (as :func:`blas_threads`), then restore it."""
    n = _resolve("opencv", threads)
    if n == 0:
        yield
        return
    import cv2

    previous = cv2.getNumThreads()
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(previous)
