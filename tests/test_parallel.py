import importlib.util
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
    if job < 0:
        time.sleep(1.0)  # the other job is long done
        raise ValueError("job failed")
    return job * job


@pytest.mark.parametrize("workers", [1, 2])
def test_each_result_is_handed_over_as_it_arrives_even_when_a_later_job_fails(workers):
    kept = []
    with pytest.raises(ValueError, match="job failed"):
        run_jobs(square_or_fail_late, {"a": 3, "b": -1}, workers=workers,
                 finished=lambda name, result: kept.append((name, result)))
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
