"""Rendering in child processes: the frames of a stream drawn by N processes, handed over in order.

Moderngl holds the GIL while llvmpipe rasterises, so a renderer in a thread would stall its
consumer (the VO, the PNG writer); in a process of its own it runs beside it, on another core.
Frame i of the stream is drawn by child ``i mod N``, and every child steps its world through
every frame of the stream (loading and dropping the chunks, :meth:`StreetRenderer.advance`), so
each frame is drawn from the state a single renderer would have: the images are byte-identical
to rendering in the calling process.

A child runs llvmpipe without rasteriser threads of its own (``LP_NUM_THREADS=0``, unless set
already): the processes are the parallelism, and on the 2-core machine rendering in the calling
thread spent 15 % less CPU a frame than llvmpipe's default two threads (57.5 against 67.6 ms,
default nuisances, KITTI 00 frames 3301-3360), with the same images.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
from collections.abc import Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class RenderTask:
    """What a child needs to build its :class:`~.stream.StreetRenderer` (all picklable).

    ``poses`` (N, 4, 4) T_wc [m] of the whole trajectory, ``image_size`` (width, height) [px],
    ``frames`` the indices of ``poses`` to render, in the order they are handed over.
    """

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


def _picklable(exc: BaseException) -> BaseException:
    try:
        pickle.dumps(exc)
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc


def _child(index: int, count: int, conn: Connection) -> None:
    # The task comes through the pipe, not in the process's arguments: the parent writes those
    # before the child runs, and a child that fails to start (a script without a main guard)
    # would leave that write, and the parent, blocked.  Each send waits until the consumer has
    # taken most of the frame before (a pipe holds less than one frame), so a child renders at
    # most one frame ahead; when the consumer is gone (killed), the send fails and the child ends.
    os.environ.setdefault("LP_NUM_THREADS", "0")  # read by Mesa when the first context is made
    from vodrnn.datasets.synthetic.stream import StreetRenderer

    try:
        task: RenderTask = conn.recv()
        with StreetRenderer(task.poses, task.calibration, task.image_size, task.nuisances, task.seed) as street:
            for i, k in enumerate(task.frames):
                if i % count == index:
                    conn.send(street.frame(k))
                else:
                    street.advance(k)
    except (BrokenPipeError, ConnectionResetError, EOFError):
        return
    except BaseException as exc:  # the consumer raises it (a KeyboardInterrupt included)
        try:
            conn.send(_Failure(_picklable(exc)))
        except (BrokenPipeError, ConnectionResetError):
            return
    finally:
        conn.close()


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
    pipes = [ctx.Pipe() for _ in range(count)]
    children = [ctx.Process(target=_child, args=(i, count, pipes[i][1]), daemon=True) for i in range(count)]
    try:
        for child, (_, theirs) in zip(children, pipes):
            child.start()
            theirs.close()  # the child's alone: the pipe ends (EOFError here) when the child does
        for mine, _ in pipes:
            try:
                mine.send(task)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the child has ended: receiving its first frame says so
        for i in range(len(task.frames)):
            try:
                item = pipes[i % count][0].recv()
            except (EOFError, ConnectionResetError):
                children[i % count].join()
                raise RuntimeError(f"a renderer process ended (exit code {children[i % count].exitcode}) "
                                   "without sending its frame") from None
            if isinstance(item, _Failure):
                raise item.error
            yield item
    finally:
        for child in children:
            if child.is_alive():
                child.terminate()
        for child, (mine, theirs) in zip(children, pipes):
            mine.close()
            theirs.close()
            if child.pid is not None:
                child.join()
