import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import vodrnn
from vodrnn.errors import InputError
from vodrnn.parallel import RayCluster, parse_cluster, run_jobs


def square_with_progress(job, report):
    for i in range(3):
        if report is not None:
            report(i + 1, 3)
    return job * job


def test_run_jobs_in_processes_forwards_progress_and_keeps_order():
    seen = []
    out = run_jobs(square_with_progress, {"b": 3, "a": 2, "c": 4}, workers=2,
                   progress=lambda name, done, total: seen.append((name, done, total)))
    assert list(out.items()) == [("b", 9), ("a", 4), ("c", 16)]
    assert {("a", 3, 3), ("b", 3, 3), ("c", 3, 3)} <= set(seen)


def test_run_jobs_in_process():
    assert run_jobs(square_with_progress, {"x": 5}, workers=1) == {"x": 25}


def square_or_fail_late(job, report):
    value, handed_over = job
    if value < 0:  # fail only once the other job's result has reached the caller (however busy the machine)
        deadline = time.monotonic() + 60
        while not Path(handed_over).exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        raise ValueError("job failed")
    return value * value


@pytest.mark.parametrize("workers", [1, 2])
def test_each_result_is_handed_over_as_it_arrives_even_when_a_later_job_fails(workers, tmp_path):
    kept = []
    flag = tmp_path / "a_handed_over"

    def keep(name, result):
        kept.append((name, result))
        flag.touch()
    with pytest.raises(ValueError, match="job failed"):
        run_jobs(square_or_fail_late, {"a": (3, str(flag)), "b": (-1, str(flag))}, workers=workers, finished=keep)
    assert kept == [("a", 9)]  # the stages write it to disk here, so a stopped run resumes


@pytest.fixture()
def ray_installed(monkeypatch):
    """parse_cluster as it behaves where Ray is installed (only its presence is looked up)."""
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: object() if name == "ray" else find_spec(name, *a))


def test_cluster_specs(ray_installed):
    assert parse_cluster("ray") == RayCluster(None)
    assert parse_cluster("ray=10.0.0.5:6379") == RayCluster("10.0.0.5:6379")
    assert parse_cluster("ray=auto") == RayCluster("auto")
    for bad in ("foo", "Ray", "ray=", "rays", "ray=a b", "", "dask=host:1"):
        with pytest.raises(InputError, match=r"unknown cluster .*; use ray or ray=ADDRESS"):
            parse_cluster(bad)


def test_bad_cluster_fails_before_any_work(ray_installed):
    calls = []
    with pytest.raises(InputError, match="unknown cluster 'foo'"):
        run_jobs(lambda job, report: calls.append(job), {"a": 1}, cluster="foo")
    with pytest.raises(InputError, match="unknown cluster"):
        run_jobs(square_with_progress, {}, cluster="ray=")  # even with nothing to do
    assert calls == []


def test_missing_ray_is_one_line_with_the_install_command(monkeypatch):
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else find_spec(name, *a))
    with pytest.raises(InputError) as info:
        parse_cluster("ray=head:6379")
    assert 'pip install "vodrnn[ray]"' in str(info.value) and "\n" not in str(info.value)


def test_importing_parallel_does_not_import_ray():
    code = "import sys, vodrnn.parallel; print('ray' in sys.modules, 'cv2' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={"PYTHONPATH": str(Path(vodrnn.__file__).parents[1])})
    assert done.stdout.split() == ["False", "False"]


#: A run of three jobs of 2 minutes on two workers (``python run.py FOLDER [CLUSTER]``): each job
#: writes FOLDER/PID.pid when it starts; a KeyboardInterrupt is printed (its type) with exit code 3.
STOPPED_RUN = '''
import os, sys, time
from pathlib import Path
from vodrnn.cli import sigterm_as_interrupt
from vodrnn.parallel import run_jobs

def sleep_long(folder, report):
    Path(folder, f"{os.getpid()}.pid").touch()
    time.sleep(120)

if __name__ == "__main__":
    try:
        with sigterm_as_interrupt():
            run_jobs(sleep_long, dict.fromkeys("abc", sys.argv[1]), workers=2, cluster=(sys.argv[2:] or [None])[0])
    except KeyboardInterrupt as exc:
        print(type(exc).__name__)
        sys.exit(3)
'''


def alive(pid: int) -> bool:
    """Whether the process ``pid`` runs (a zombie does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()


def wait_for(condition, seconds: float) -> None:
    """Return once ``condition()`` holds, or after ``seconds``."""
    deadline = time.monotonic() + seconds
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.1)


def kill_left(pids: list[int]) -> None:
    """SIGKILL those of ``pids`` still running (a test's clean-up)."""
    for pid in pids:
        if alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("how", [
    pytest.param(signal.SIGTERM, id="sigterm"),  # the run stops its workers, then ends
    pytest.param(signal.SIGKILL, id="sigkill", marks=pytest.mark.skipif(  # the kernel ends them
        not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")),
])
def test_a_stopped_or_killed_run_leaves_no_worker_running(tmp_path, how):
    script = tmp_path / "run.py"
    script.write_text(STOPPED_RUN)
    run = subprocess.Popen([sys.executable, str(script), str(tmp_path)], stdout=subprocess.PIPE, text=True)
    workers: list[int] = []
    try:
        wait_for(lambda: len(list(tmp_path.glob("*.pid"))) == 2, 60)
        workers = [int(p.stem) for p in tmp_path.glob("*.pid")]
        assert len(workers) == 2, "the two workers did not start"
        run.send_signal(how)
        out, _ = run.communicate(timeout=30)  # the running jobs (2 minutes) are not waited for
        assert (run.returncode, out.strip()) == ((3, "Terminated") if how == signal.SIGTERM else (-how, ""))
        wait_for(lambda: not any(alive(pid) for pid in workers), 10)
        assert not any(alive(pid) for pid in workers)
    finally:
        kill_left([run.pid] + workers)
        run.wait()
