"""Independent jobs in parallel processes, with their progress forwarded to the caller.

Both the VO (one job a sequence) and the training (one job a corrector) use it.
Each worker process limits OpenCV and BLAS to one thread: the processes already
fill the cores, and oversubscribed BLAS threads made LM-BR epochs several times
slower on the 2-core machines.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, TypeVar

from vodrnn.errors import InputError

R = TypeVar("R")
#: ``report(done, total)`` handed to a job.
Report = Callable[[int, int], None]
#: ``progress(name, done, total)`` seen by the caller.
NamedProgress = Callable[[str, int, int], None]


def _single_threaded() -> None:
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(1)


def _run_job(worker: Callable[[Any, Report | None], R], name: str, job: Any, queue: Any) -> R:
    _single_threaded()
    report = None if queue is None else (lambda done, total: queue.put((name, done, total)))
    return worker(job, report)


def run_jobs(worker: Callable[[Any, Report | None], R], jobs: Mapping[str, Any],
             workers: int | None = None, progress: NamedProgress | None = None,
             cluster: str | None = None) -> dict[str, R]:
    """Run ``worker(job, report)`` for every named job; returns name -> result.

    Parameters
    ----------
    worker : a module-level function (it is sent to spawned processes).
    jobs : name -> picklable job description.
    workers : processes (default: one per core); 1 runs in this process.
    progress : ``progress(name, done, total)``, called in this process.
    cluster : None, the local process pool (the only backend of this build).
    """
    if cluster is not None:
        raise InputError(f"--cluster {cluster!r}: not available in this build (only the local process pool)")
    workers = min(len(jobs), workers or os.cpu_count() or 1)
    if workers <= 1:
        return {name: worker(job, None if progress is None else
                             (lambda d, t, n=name: progress(n, d, t))) for name, job in jobs.items()}
    ctx = multiprocessing.get_context("spawn")
    results: dict[str, R] = {}
    with ctx.Manager() as manager:
        queue = manager.Queue() if progress is not None else None

        def drain() -> None:
            while queue is not None and not queue.empty():
                progress(*queue.get())

        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = {pool.submit(_run_job, worker, name, job, queue): name for name, job in jobs.items()}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                drain()
                for future in finished:
                    results[futures[future]] = future.result()
        drain()
    return {name: results[name] for name in jobs}
