"""Rendering in child processes: the same frames as in this process, failures raised, children stopped."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vodrnn.datasets.kitti import Calibration
from vodrnn.datasets.synthetic import DEFAULT, load_kitti_trajectory, render_sequence
from vodrnn.datasets.synthetic.farm import RenderTask, render_in_processes

SMALL_CAL = Calibration.from_intrinsics(310.0, 308.0, 201.3, 62.7)
SMALL_SIZE = (400, 128)


def test_frames_from_child_processes_are_the_frames_rendered_here() -> None:
    T = load_kitti_trajectory("07")
    frames = range(118, 125)  # chunks load and drop in this stretch
    here = list(render_sequence(T, SMALL_CAL, SMALL_SIZE, DEFAULT, 3, frames))
    for processes in (1, 2):
        done = []
        there = list(render_sequence(T, SMALL_CAL, SMALL_SIZE, DEFAULT, 3, frames,
                                     progress=lambda d, t: done.append((d, t)), processes=processes))
        assert len(there) == len(here) == len(frames)
        for (a, pa), (b, pb) in zip(here, there):
            assert np.array_equal(a, b) and np.array_equal(pa, pb)
            assert b.flags.writeable and b.dtype == np.uint8
        assert done == [(i + 1, len(frames)) for i in range(len(frames))]
    assert not multiprocessing.active_children()


def test_an_error_of_a_child_is_raised_in_the_consumer() -> None:
    T = load_kitti_trajectory("07")
    n = len(T)
    task = RenderTask(T, SMALL_CAL, SMALL_SIZE, DEFAULT, 0, range(n - 1, n + 1))  # frame n does not exist
    images = render_in_processes(task, 2)
    assert next(images).shape == (SMALL_SIZE[1], SMALL_SIZE[0])
    with pytest.raises(IndexError):
        next(images)
    assert not multiprocessing.active_children()


def test_a_consumer_that_stops_early_stops_the_children() -> None:
    T = load_kitti_trajectory("07")
    task = RenderTask(T, SMALL_CAL, SMALL_SIZE, DEFAULT, 0, range(0, 12))
    images = render_in_processes(task, 2)
    next(images)
    images.close()
    assert not multiprocessing.active_children()
    with pytest.raises(ValueError):
        next(render_in_processes(task, 0))


CONSUMER = """
import sys, time
from vodrnn.datasets.kitti import Calibration
from vodrnn.datasets.synthetic import DEFAULT, load_kitti_trajectory
from vodrnn.datasets.synthetic.farm import RenderTask, render_in_processes
if __name__ == "__main__":
    import multiprocessing
    task = RenderTask(load_kitti_trajectory("07"), Calibration.from_intrinsics(310.0, 308.0, 201.3, 62.7),
                      (400, 128), DEFAULT, 0, range(0, 50))
    images = render_in_processes(task, 1)
    next(images)
    print(multiprocessing.active_children()[0].pid, flush=True)
    time.sleep(60)
"""


def _ended(pid: int) -> bool:
    """Whether process ``pid`` has ended (gone, or a zombie waiting to be reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_a_child_ends_when_its_consumer_is_killed(tmp_path: Path) -> None:
    script = tmp_path / "consumer.py"
    script.write_text(CONSUMER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    consumer = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env)
    child = int(consumer.stdout.readline())
    consumer.send_signal(signal.SIGKILL)
    consumer.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if _ended(child):
            return
        time.sleep(0.2)
    os.kill(child, signal.SIGKILL)
    raise AssertionError("the renderer process outlived its killed consumer")


UNGUARDED = """
from vodrnn.datasets.kitti import Calibration
from vodrnn.datasets.synthetic import DEFAULT, load_kitti_trajectory
from vodrnn.datasets.synthetic.farm import RenderTask, render_in_processes
task = RenderTask(load_kitti_trajectory("07"), Calibration.from_intrinsics(310.0, 308.0, 201.3, 62.7),
                  (400, 128), DEFAULT, 0, range(0, 3))
for image in render_in_processes(task, 1):
    pass
"""


def test_a_script_without_a_main_guard_fails_instead_of_hanging(tmp_path: Path) -> None:
    # The child re-runs such a script and cannot start; the task (with the whole trajectory) must not
    # sit in the child's start-up pipe, where the parent would wait for it to be read forever.
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode != 0
    assert "renderer process ended" in done.stderr and "__main__" in done.stderr
