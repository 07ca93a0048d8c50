"""Rendering in child processes: the frames of a stream drawn by N processes, handed over in order.

Moderngl holds the GIL while llvmpipe rasterises, so a renderer in a thread would stall its
consumer (the VO, the PNG writer); in a process of its own it runs beside it, on another core.
Frame i of the stream is drawn by child ``i mod N``, and every child steps its world through
every frame of the stream (loading and dropping the chunks, :meth:`StreetRenderer.advance`), so
each frame is drawn from the state a single renderer would have: the images are byte-identical
to rendering in the calling process.

A child runs llvmpipe without rasteriser threads of its own (``LP_NUM_THREADS=0``, unless set
already): the processes are the parallelism, and on the 2-core machine one thread spent 15 %
less CPU a frame than llvmpipe's default two (``benchmarks/synth_speed.py``).
"""

from __future__ import annotations

import multiprocessing
import os
import queue as queue_module
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Frames a child may render ahead of the consumer (bounds the memory held in the pipes).
LOOKAHEAD = 4
#: How often the consumer checks that a child it waits for is still alive [s].
_POLL_S = 1.0


@dataclass(frozen=True)
class RenderTask:
    """What a child needs to build its :class:`~.stream.StreetRenderer` (all picklable)."""

    poses: NDArray[np.float64]
    calibration: Any  # vodrnn.datasets.kitti.Calibration
    image_size: tuple[int, int]
    nuisances: Any  # vodrnn.datasets.synthetic.Nuisances
    seed: int
    frames: range


@dataclass(frozen=True)
class _Failure:
    """An exception of a child, sent to the consumer in its place."""

    error: BaseException


def _child(task: RenderTask, index: int, count: int, out: Any) -> None:
    os.environ.setdefault("LP_NUM_THREADS", "0")  # read by Mesa when the first context is made
    from vodrnn.datasets.synthetic.stream import StreetRenderer

    try:
        with StreetRenderer(task.poses, task.calibration, task.image_size, task.nuisances, task.seed) as street:
            for i, k in enumerate(task.frames):
                if i % count == index:
                    out.put(street.frame(k))
                else:
                    street.advance(k)
    except BaseException as exc:  # the consumer raises it (a KeyboardInterrupt included)
        try:
            out.put(_Failure(exc))
        except Exception:  # an exception that does not pickle: its text
            out.put(_Failure(RuntimeError(f"{type(exc).__name__}: {exc}")))
    out.close()
    out.join_thread()


def _take(out: Any, child: Any) -> Any:
    """The next item a child sent; RuntimeError if the child died without sending it."""
    while True:
        try:
            return out.get(timeout=_POLL_S)
        except queue_module.Empty:
            if not child.is_alive():
                try:
                    return out.get(timeout=_POLL_S)  # sent just before it exited
                except queue_module.Empty:
                    raise RuntimeError(f"a renderer process ended (exit code {child.exitcode}) "
                                       "without sending its frame") from None


def render_in_processes(task: RenderTask, processes: int) -> Iterator[NDArray[np.uint8]]:
    """Images (h, w) uint8 of ``task.frames`` in order, rendered by ``processes`` child processes.

    The children start when iteration starts and are stopped when it ends (also when the
    consumer stops early); an exception of a child is raised here as it was raised there.
    """
    if processes < 1:
        raise ValueError("processes must be >= 1")
    if len(task.frames) == 0:
        return
    count = min(processes, len(task.frames))
    ctx = multiprocessing.get_context("spawn")
    pipes = [ctx.Queue(maxsize=LOOKAHEAD) for _ in range(count)]
    children = [ctx.Process(target=_child, args=(task, i, count, pipes[i]), daemon=True) for i in range(count)]
    try:
        for child in children:
            child.start()
        for i in range(len(task.frames)):
            item = _take(pipes[i % count], children[i % count])
            if isinstance(item, _Failure):
                raise item.error
            yield item
    finally:
        for child in children:
            if child.is_alive():
                child.terminate()
        for child, pipe in zip(children, pipes):
            pipe.cancel_join_thread()
            pipe.close()
            if child.pid is not None:
                child.join()
