"""Independent jobs in parallel processes or on a Ray cluster, with their progress forwarded to the caller.

The VO (one job a sequence), the renderings and the training (one job a corrector) use it.
Each worker limits OpenCV and BLAS to one thread: the processes already fill the cores,
oversubscribed BLAS threads made LM-BR epochs several times slower on the 2-core machines,
and one thread everywhere makes a job's result the same bit for bit wherever it runs.

Where the jobs run is the ``cluster`` of :func:`run_jobs`: None, a local process pool;
``"ray"``, a local Ray started for the run; ``"ray=ADDRESS"``, the running Ray cluster at
ADDRESS (``ray.init(address=ADDRESS)``). Ray is an optional extra (``pip install
"vodrnn[ray]"``), imported only on the Ray path. On a cluster every node needs vodrnn
installed and sees the dataset and output folders at the same paths (jobs hold paths).
"""

from __future__ import annotations

import copy
import importlib.util
import logging
import multiprocessing
import os
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.managers import SyncManager
from typing import Any, TypeVar

from vodrnn.errors import InputError
from vodrnn.signals import deferred, kept

R = TypeVar("R")
#: ``report(done, total)`` handed to a job.
Report = Callable[[int, int], None]
#: ``progress(name, done, total)`` seen by the caller.
NamedProgress = Callable[[str, int, int], None]

#: Object store of a local Ray [bytes]: jobs and results are paths, small arrays and records.
RAY_OBJECT_STORE_BYTES = 128 * 2**20
#: How often the caller's loop collects progress and finished jobs [s].
_POLL_S = 0.2
_PR_SET_PDEATHSIG = 1  # prctl option, <linux/prctl.h>
#: How long to wait for a cluster's address to accept a connection [s].
_CONNECT_TIMEOUT_S = 5.0
#: How long [s] the check of the cluster workers' code may take (a cold worker imports numpy, scipy).
_WORKER_CHECK_S = 120.0


def _single_threaded() -> None:
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(1)


def _end_with_parent(parent: int) -> None:
    """Have Linux send this process SIGTERM when its parent ``parent`` (a pid) ends
    (``prctl(PR_SET_PDEATHSIG)``): a run killed with SIGKILL, which cannot stop its workers
    itself, leaves none computing or writing into its run folder.  Elsewhere, nothing."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != parent:  # the parent ended before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)


def _worker_start(parent: int) -> None:
    """Pool workers leave Ctrl-C to the parent, which stops them (a worker's own KeyboardInterrupt
    printed the start of a traceback under the parent's one-line message), and end with it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _end_with_parent(parent)


def _run_job(worker: Callable[[Any, Report | None], R], name: str, job: Any, queue: Any) -> R:
    _single_threaded()
    report = None if queue is None else (lambda done, total: queue.put((name, done, total)))
    return worker(job, report)


@dataclass(frozen=True)
class RayCluster:
    """Where Ray tasks run: the cluster at ``address``, or (None) a local Ray started for the run."""

    address: str | None = None


def parse_cluster(spec: str) -> RayCluster:
    """Check a ``--cluster`` value, ``ray`` or ``ray=ADDRESS``, without importing Ray.

    Raises
    ------
    InputError : an unknown spec, or Ray not installed.
    """
    kind, sep, address = spec.partition("=")
    if kind != "ray" or (sep and (not address or any(c.isspace() for c in address))):
        raise InputError(f"unknown cluster {spec!r}; use ray or ray=ADDRESS")
    if importlib.util.find_spec("ray") is None:
        raise InputError(f'cluster {spec!r} needs Ray, which is not installed: pip install "vodrnn[ray]"')
    return RayCluster(address or None)


#: The client preface of HTTP/2 and an empty SETTINGS frame: a gRPC server (Ray's GCS and its
#: client server are) answers with a SETTINGS frame of its own.
_HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_SETTINGS_FRAME = 4


def _check_reachable(address: str) -> None:
    """InputError unless ``HOST:PORT`` accepts connections and speaks gRPC, as a Ray cluster's address
    does: Ray itself retries an unreachable address, or one of another service, for minutes."""
    if "://" in address and not address.startswith("ray://"):
        raise InputError(f"cluster address {address!r}: give HOST:PORT or ray://HOST:PORT")
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" and the like: Ray resolves them itself
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=_CONNECT_TIMEOUT_S) as conn:
            conn.sendall(_HTTP2_HELLO)
            reply = conn.recv(9)
    except OSError as exc:
        raise InputError(f"cannot reach the Ray cluster at {address} ({exc.strerror or exc})") from None
    if len(reply) < 4 or reply[3] != _SETTINGS_FRAME:
        raise InputError(f"{address} answers, but not as a Ray cluster does (no gRPC): give the address "
                         "'ray start --head' printed (its GCS port, 6379 by default, or ray://HOST:10001)")


@contextmanager
def cluster_session(cluster: str | None, workers: int | None = None,
                    notice: Callable[[str], None] | None = None) -> Iterator[None]:
    """Ray connected for the block, so that several :func:`run_jobs` calls share one start-up.

    ``cluster`` None does nothing. ``"ray"`` starts a local Ray with ``workers`` CPUs
    (default: one per core) and shuts it down at the end; ``"ray=ADDRESS"`` attaches to the
    running cluster (``workers`` must be None: it has its own CPUs) and only disconnects from
    it at the end. A Ray already initialised in this process (by an outer session or the
    caller) is used as it is and left running.  ``notice(text)`` hears when the start-up begins
    and how long it took (a local Ray takes seconds).

    The caller's SIGTERM handler stays in place (``ray.init`` replaces it with its own, and its
    C++ core worker adds one that prints a crash dump), and a Ctrl-C while a local Ray starts
    takes effect once ``ray.init`` has returned (a second one at once; see :mod:`vodrnn.signals`),
    then shuts Ray down.
    """
    if cluster is None:
        yield
        return
    spec = parse_cluster(cluster)
    if spec.address is not None:
        if workers is not None:
            raise InputError(f"workers={workers}: a cluster at an address uses the CPUs its nodes offer; "
                             "give None (workers set the size of a local Ray)")
        _check_reachable(spec.address)
    try:
        import ray
    except ImportError as exc:  # installed, but broken (a mismatched dependency)
        raise InputError(f"cluster {cluster!r} needs Ray, which is installed but cannot be imported "
                         f"({type(exc).__name__}: {exc}); reinstall it: pip install \"vodrnn[ray]\"") from None

    if ray.is_initialized():
        yield
        return
    started = time.perf_counter()
    if notice is not None:
        notice("starting a local Ray" + (f" of {workers} CPUs" if workers else "") if spec.address is None
               else f"connecting to the Ray cluster at {spec.address}")
    try:
        with kept(signal.SIGTERM):
            _init(ray, spec, workers)
    except SystemExit as exc:  # Ray's own SIGTERM handler, in place during part of ray.init, exits
        ray.shutdown()
        if exc.code == signal.SIGTERM:
            signal.raise_signal(signal.SIGTERM)  # as at any other time: under the caller's handler (kept)
        raise
    except BaseException:  # a failed start, a Ctrl-C held back until Ray was up: stop what it started
        ray.shutdown()
        raise
    if notice is not None:
        notice(f"Ray ready in {time.perf_counter() - started:.1f} s")
    try:
        if spec.address is not None:
            _check_worker_code(ray, spec.address)
        yield
    finally:
        ray.shutdown()  # stops a local Ray; from a cluster it only disconnects this process


def _init(ray: Any, spec: RayCluster, workers: int | None) -> None:
    """``ray.init``: a local Ray of ``workers`` CPUs (default: one per core), or the cluster at ``spec.address``.

    Raises
    ------
    InputError : the cluster cannot be connected to.
    """
    quiet = {"include_dashboard": False, "logging_level": logging.WARNING, "log_to_driver": False}
    if spec.address is None:
        # Workers see this process's import path, as the spawned processes of the local pool do.
        paths = os.pathsep.join(p for p in sys.path if p)
        # cut in the middle, the start-up left processes or crashed (a SIGTERM after Ray has set its
        # own handler reaches that one: see cluster_session)
        with deferred(signal.SIGINT), deferred(signal.SIGTERM):
            ray.init(address="local", num_cpus=workers or os.cpu_count() or 1, num_gpus=0,
                     object_store_memory=RAY_OBJECT_STORE_BYTES,
                     runtime_env={"env_vars": {"PYTHONPATH": paths}}, **quiet)
        return
    try:
        ray.init(address=spec.address, **quiet)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise InputError(f"cannot connect to the Ray cluster at {spec.address}: {exc}") from None


def _worker_code() -> str:
    """The source digest of the vodrnn a Ray worker imports (run as a task)."""
    from vodrnn.provenance import source_digest

    return source_digest()


def _check_worker_code(ray: Any, address: str) -> None:
    """InputError unless the workers of every node of the cluster that offers CPUs run this vodrnn
    code: their results are cached as this code's (the digest in every fingerprint), so other code
    there would pass for it.  One check task is pinned to each node alive now (a node that joins
    later is not checked)."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    from vodrnn.provenance import source_digest

    # by node ID: several nodes may share an address (raylets of one host, containers)
    nodes = {n["NodeID"]: n.get("NodeManagerAddress", n["NodeID"]) for n in ray.nodes()
             if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0}
    check = ray.remote(num_cpus=0)(_worker_code)
    refs = [check.options(scheduling_strategy=NodeAffinitySchedulingStrategy(node, soft=False)).remote()
            for node in nodes]
    try:
        theirs = dict(zip(nodes, ray.get(refs, timeout=_WORKER_CHECK_S)))
    except ray.exceptions.RayError as exc:
        raise InputError(f"the Ray workers at {address} cannot run vodrnn ({_first_line(exc)}); install "
                         "this version on every node") from None
    other = {node: digest for node, digest in theirs.items() if digest != source_digest()}
    if other:
        named = ", ".join(f"{nodes[node]} (node {node[:8]}, source {digest[:12]})" for node, digest in other.items())
        raise InputError(f"the Ray workers at {address} run other vodrnn code on {len(other)} of {len(theirs)} "
                         f"nodes: {named}, here {source_digest()[:12]}; install this version on every node")


def _first_line(exc: BaseException) -> str:
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return f"{type(exc).__name__}: {lines[-1] if lines else ''}"[:300]


class _ProgressBuffer:
    """Progress reports of the Ray tasks, held until the caller collects them (run as a Ray actor)."""

    def __init__(self) -> None:
        self.items: list[tuple[str, int, int]] = []

    def put(self, item: tuple[str, int, int]) -> None:
        self.items.append(item)

    def take(self) -> list[tuple[str, int, int]]:
        items, self.items = self.items, []
        return items

    def sync(self) -> None:
        """Returns once every earlier ``put`` of the calling task is applied (Ray keeps a caller's order)."""


class _ActorQueue:
    """The ``put`` side of a :class:`_ProgressBuffer` actor, as a task sees it."""

    def __init__(self, actor: Any) -> None:
        self.actor = actor

    def put(self, item: tuple[str, int, int]) -> None:
        self.actor.put.remote(item)


def _ray_task(worker: Callable[[Any, Report | None], R], name: str, job: Any, actor: Any) -> R:
    result = _run_job(worker, name, job, None if actor is None else _ActorQueue(actor))
    if actor is not None:
        import ray

        ray.get(actor.sync.remote())  # the caller sees all of this job's progress before its result
    return result


def _discard(ray: Any, refs: list[Any]) -> None:
    """Cancel the jobs still running after one failed, and drop their outcomes (as the local pool does)."""
    for ref in refs:
        ray.cancel(ref)
    for ref in refs:
        try:
            ray.get(ref)
        except ray.exceptions.RayError:
            pass  # cancelled, or a later failure: the first one is the one raised


def _run_on_ray(worker: Callable[[Any, Report | None], R], jobs: Mapping[str, Any],
                progress: NamedProgress | None, finished: Callable[[str, R], None] | None) -> dict[str, R]:
    import ray

    task = ray.remote(num_cpus=1)(_ray_task)
    actor = None if progress is None else ray.remote(num_cpus=0)(_ProgressBuffer).remote()

    def drain() -> None:
        for item in [] if actor is None else ray.get(actor.take.remote()):
            progress(*item)

    names = {task.remote(worker, name, job, actor): name for name, job in jobs.items()}
    pending, results = list(names), {}
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=_POLL_S)
            drain()
            for ref in ready:
                # a copy: Ray hands out read-only arrays, the local pool writable ones
                results[names[ref]] = copy.deepcopy(ray.get(ref))
                if finished is not None:
                    finished(names[ref], results[names[ref]])
    except ray.exceptions.RayTaskError as err:
        _discard(ray, pending)
        # the job's own exception, as the local pool raises it: an InputError alone (its one line),
        # another with the task's remote traceback as its cause (where the bug is)
        cause = err.cause if isinstance(err.cause, BaseException) else err
        if isinstance(cause, InputError) or cause is err:
            raise cause from None
        raise cause from err
    except ray.exceptions.RayError as err:  # the cluster, not a job: a worker or actor that died
        _discard(ray, pending)
        raise InputError(f"the Ray cluster failed: {_first_line(err)}") from None
    drain()
    return results


def _run_in_pool(worker: Callable[[Any, Report | None], R], jobs: Mapping[str, Any], workers: int,
                 progress: NamedProgress | None, finished: Callable[[str, R], None] | None) -> dict[str, R]:
    ctx = multiprocessing.get_context("spawn")
    results: dict[str, R] = {}
    manager = SyncManager(ctx=ctx)
    manager.start(_end_with_parent, (os.getpid(),))  # the progress queue's server
    with manager:
        queue = manager.Queue() if progress is not None else None

        def drain() -> None:
            while queue is not None and not queue.empty():
                progress(*queue.get())

        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_start,
                                   initargs=(os.getpid(),))
        try:
            futures = {pool.submit(_run_job, worker, name, job, queue): name for name, job in jobs.items()}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=_POLL_S, return_when=FIRST_COMPLETED)
                drain()
                for future in done:
                    results[futures[future]] = future.result()
                    if finished is not None:
                        finished(futures[future], results[futures[future]])
        except BaseException:
            _stop_workers(pool)  # a failed job, an interrupt: the running jobs are not waited for
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        drain()
    return results


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes (their own renderer children end with them)."""
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in list((getattr(pool, "_processes", None) or {}).values()):  # no public API before 3.14
        if process.is_alive():
            process.terminate()


def run_jobs(worker: Callable[[Any, Report | None], R], jobs: Mapping[str, Any],
             workers: int | None = None, progress: NamedProgress | None = None,
             cluster: str | None = None, finished: Callable[[str, R], None] | None = None,
             notice: Callable[[str], None] | None = None) -> dict[str, R]:
    """Run ``worker(job, report)`` for every named job; returns name -> result, in the order of ``jobs``.

    Parameters
    ----------
    worker : a module-level function (it is sent to other processes by reference).
    jobs : name -> picklable job description.
    workers : processes of the local pool (default: one per core; 1 runs in this process),
        or the CPUs of a local Ray started for these jobs.
    progress : ``progress(name, done, total)``, called in this process.
    cluster : None, the local pool; ``"ray"`` or ``"ray=ADDRESS"``, every job a Ray task of
        one CPU (see :func:`cluster_session`; :func:`parse_cluster` checks the spec). On Ray,
        every ``report`` of a job reaches ``progress`` through a small actor, and all of them
        before the job's result.
    finished : ``finished(name, result)``, called in this process as each job's result
        arrives (so that a caller can keep it, e.g. on disk, before the other jobs end).
    notice : told when a Ray these jobs start begins and is ready (:func:`cluster_session`).

    Raises
    ------
    InputError : a bad ``cluster``; any exception of a job is raised here as it was raised.
    """
    if cluster is not None:
        parse_cluster(cluster)
    if not jobs:
        return {}
    if cluster is not None:
        with cluster_session(cluster, workers, notice):
            results = _run_on_ray(worker, jobs, progress, finished)
    else:
        processes = min(len(jobs), workers or os.cpu_count() or 1)
        if processes <= 1:
            results = {}
            for name, job in jobs.items():
                results[name] = worker(job, None if progress is None else (lambda d, t, n=name: progress(n, d, t)))
                if finished is not None:
                    finished(name, results[name])
            return results
        results = _run_in_pool(worker, jobs, processes, progress, finished)
    return {name: results[name] for name in jobs}
