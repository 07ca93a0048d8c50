"""A run on a local Ray stopped by SIGTERM, or by Ctrl-C while Ray starts, ends as on the local pool:
one exception, no crash dump, and none of the processes Ray started left running (each test starts
Ray in a driver process)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray", reason='Ray is not installed (pip install "vodrnn[ray]")')
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process tree in /proc")

import vodrnn  # noqa: E402
from test_parallel import STOPPED_RUN, alive, kill_left, wait_for  # noqa: E402


def _descendants(pid: int) -> dict[int, str]:
    """The processes ``pid`` started, directly or not, and their command lines."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue  # ended meanwhile
        children.setdefault(parent, []).append(int(stat.parent.name))
    found: dict[int, str] = {}
    todo = list(children.get(pid, []))
    while todo:
        child = todo.pop()
        try:
            found[child] = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        todo.extend(children.get(child, []))
    return found


@pytest.mark.parametrize("how", [
    pytest.param("sigterm", id="sigterm-while-jobs-run"),  # Ray's handlers had replaced ours: a crash dump, exit 1
    pytest.param("ctrl-c", id="ctrl-c-while-ray-starts"),  # the raylet's agents were left running
])
def test_a_stopped_ray_run_ends_in_one_exception_and_leaves_no_ray_process(tmp_path, how):
    script = tmp_path / "run.py"
    script.write_text(STOPPED_RUN)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(vodrnn.__file__).parents[1]),
                                                         os.environ.get("PYTHONPATH", "")])}
    # its own session, as a shell's job: Ctrl-C reaches its whole process group
    run = subprocess.Popen([sys.executable, str(script), str(tmp_path), "ray"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    started: dict[int, str] = {}
    try:
        if how == "sigterm":
            wait_for(lambda: len(list(tmp_path.glob("*.pid"))) == 2, 90)
            assert len(list(tmp_path.glob("*.pid"))) == 2, "the two jobs did not start"
            started = _descendants(run.pid)
            run.send_signal(signal.SIGTERM)  # to the driver alone, as kill PID does
        else:
            # the raylet's agents are up while ray.init still waits for its node
            wait_for(lambda: "ray::RuntimeEnvAgent" in " ".join(_descendants(run.pid).values()), 90)
            started = _descendants(run.pid)
            assert "ray::RuntimeEnvAgent" in " ".join(started.values()), "Ray did not start"
            os.killpg(run.pid, signal.SIGINT)
        out, err = run.communicate(timeout=60)
        expected = "Terminated" if how == "sigterm" else "KeyboardInterrupt"
        assert (run.returncode, out.strip()) == (3, expected), err[-2000:]
        assert "SIGTERM received" not in err and "Traceback" not in err, err[-2000:]
        wait_for(lambda: not any(alive(pid) for pid in started), 20)
        assert not [cmd for pid, cmd in started.items() if alive(pid)]
    finally:
        kill_left([run.pid, *started])
        run.wait()
