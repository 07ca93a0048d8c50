"""Jobs on a local Ray (2 CPUs, started once for the module) give what the local process pool gives.

The same renderings, VO runs and corrector trainings run on both; their files and results are
compared exactly (the VO logs' ``time_ms``, wall time per stage, excepted).
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason='Ray is not installed (pip install "vodrnn[ray]")')

import vodrnn  # noqa: E402
from vodrnn.datasets.kitti import Sequence, kitti_camera  # noqa: E402
from vodrnn.datasets.synthetic import DEFAULT, load_kitti_trajectory, require_renderer, write_sequence  # noqa: E402
from vodrnn.drnn.correctors import make_corrector  # noqa: E402
from vodrnn.errors import InputError  # noqa: E402
from vodrnn.parallel import cluster_session, run_jobs  # noqa: E402
from vodrnn.vo.config import VOConfig  # noqa: E402
from vodrnn.vo.pipeline import MonocularVO  # noqa: E402

SEQS = {"07": (0, 6), "05": (100, 106)}


# Workers: module-level, so that both the pool's processes and Ray's find them by reference.
def scene_job(job: tuple, report) -> int:
    """Render a few frames of a synthetic sequence, then run the VO on them; inliers of the last pair."""
    root, seq, frames = job
    calibration, size = kitti_camera(seq)
    write_sequence(root, seq, load_kitti_trajectory(seq), calibration, size, DEFAULT, seed=1,
                   frames=range(*frames), progress=report)
    sequence = Sequence(root, seq)
    log = MonocularVO(sequence.calibration, VOConfig()).run(sequence, progress=report)
    log.save(Path(root) / "logs" / f"{seq}.npz")
    return int(log.n_inliers[-1])


def fit_job(job: tuple, report) -> np.ndarray:
    name, X, Y, path = job
    model = make_corrector(name, epochs=15, seed=0).fit(X, Y, progress=report)
    model.save(path)
    return model.predict(X)


def square_job(job: int, report) -> int:
    if report is not None:
        report(1, 1)
    return job * job


def both(worker, jobs_for, tmp_path: Path) -> tuple[dict, dict, list, list]:
    """Run ``jobs_for(folder)`` on the local pool (2 processes) and on Ray; results and progress of each."""
    out = {}
    for where in ("pool", "ray"):
        seen: list[tuple[str, int, int]] = []
        folder = tmp_path / where
        folder.mkdir()
        out[where] = (run_jobs(worker, jobs_for(folder), workers=2, progress=lambda *a: seen.append(a),
                               cluster=None if where == "pool" else "ray"), seen)
    return out["pool"][0], out["ray"][0], out["pool"][1], out["ray"][1]


def per_job(seen: list[tuple[str, int, int]]) -> dict[str, list[tuple[int, int]]]:
    reports: dict[str, list[tuple[int, int]]] = {}
    for name, done, total in seen:
        reports.setdefault(name, []).append((done, total))
    return reports


def npz_arrays(path: Path, root: Path) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file; its JSON header with ``root`` (the run's folder) written ROOT."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    header = bytes(arrays.pop("header")).decode("utf-8").replace(str(root.resolve()), "ROOT")
    return {**arrays, "header": np.frombuffer(header.encode("utf-8"), dtype=np.uint8)}


def assert_same_npz(a: Path, b: Path, roots: tuple[Path, Path], skip: tuple[str, ...] = ()) -> None:
    x, y = npz_arrays(a, roots[0]), npz_arrays(b, roots[1])
    assert x.keys() == y.keys()
    for name in x.keys() - set(skip):
        assert x[name].dtype == y[name].dtype and np.array_equal(x[name], y[name]), f"{a.name}: {name}"


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray of 2 CPUs for the whole module; its gcs address."""
    with cluster_session("ray", workers=2):
        assert ray.cluster_resources().get("CPU") == 2
        yield ray.get_runtime_context().gcs_address
    assert not ray.is_initialized()


def test_renderings_and_vo_logs_are_identical_and_progress_forwarded(local_ray, tmp_path):
    require_renderer()
    pool, ray_out, pool_seen, ray_seen = both(
        scene_job, lambda root: {s: (str(root), s, f) for s, f in SEQS.items()}, tmp_path)
    assert list(ray_out.items()) == list(pool.items()) and list(pool) == list(SEQS)
    root_a, root_b = tmp_path / "pool", tmp_path / "ray"
    files = sorted(p.relative_to(root_a) for p in root_a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(root_b) for p in root_b.rglob("*") if p.is_file())
    assert len([f for f in files if f.suffix == ".png"]) == 12
    for f in files:
        if f.suffix == ".npz":
            assert_same_npz(root_a / f, root_b / f, (root_a, root_b), skip=("time_ms",))
        else:
            assert (root_a / f).read_bytes() == (root_b / f).read_bytes(), f
    # every report, in order: the rendering's 6 frames, then the VO's 6
    assert per_job(ray_seen) == per_job(pool_seen) == {s: 2 * [(i, 6) for i in range(1, 7)] for s in SEQS}


def test_trained_models_are_identical(local_ray, tmp_path):
    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 11))
    Y = np.tanh(X[:, :3] @ rng.normal(size=(3, 3))) + 0.05 * rng.normal(size=(300, 3))
    names = ["drnn", "drnn_robust", "affine"]
    pool, ray_out, pool_seen, ray_seen = both(
        fit_job, lambda out: {n: (n, X, Y, out / f"{n}.npz") for n in names}, tmp_path)
    assert list(ray_out) == list(pool) == names
    for name in names:
        assert np.array_equal(ray_out[name], pool[name]) and ray_out[name].flags.writeable
        assert_same_npz(tmp_path / "pool" / f"{name}.npz", tmp_path / "ray" / f"{name}.npz",
                        (tmp_path / "pool", tmp_path / "ray"))
    assert per_job(ray_seen) == per_job(pool_seen)
    assert [d for d, _ in per_job(ray_seen)["drnn"]] == list(range(1, 16))


def frame_count_job(job: tuple, report) -> int:
    return len(Sequence(*job))


def test_job_error_is_raised_as_the_job_raised_it(local_ray, tmp_path):
    with pytest.raises(InputError, match="sequences/99: sequence folder not found") as info:
        run_jobs(frame_count_job, {"99": (str(tmp_path), "99")}, cluster="ray")
    assert type(info.value) is InputError
    kept = []
    assert run_jobs(square_job, {"a": 3}, cluster="ray",
                    finished=lambda name, result: kept.append((name, result))) == {"a": 9}  # Ray still serves
    assert kept == [("a", 9)]


def key_job(job: int, report) -> int:
    return {}[job]  # a bug


def test_a_bug_in_a_job_keeps_its_remote_traceback(local_ray):
    """An InputError is one line (above); any other exception names where the job raised it."""
    with pytest.raises(KeyError) as info:
        run_jobs(key_job, {"a": 2}, cluster="ray")
    assert isinstance(info.value.__cause__, ray.exceptions.RayTaskError)  # it was `from None`: no trace
    assert "in key_job" in str(info.value.__cause__) and "return {}[job]" in str(info.value.__cause__)


def test_workers_are_refused_beside_a_cluster_address(local_ray):
    with pytest.raises(InputError, match="workers=3: a cluster at an address uses the CPUs its nodes offer"):
        run_jobs(square_job, {"a": 1}, workers=3, cluster=f"ray={local_ray}")


def test_a_ray_that_cannot_be_imported_is_one_line(tmp_path):
    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "__init__.py").write_text('raise ImportError("simulated: a broken dependency")\n')
    code = (f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
            "from vodrnn.errors import InputError; from vodrnn.parallel import run_jobs\n"
            "try:\n    run_jobs(abs, {'a': -1}, cluster='ray')\nexcept InputError as exc:\n    print(exc)\n")
    out = _driver(code, tmp_path)  # a traceback and exit 1 before
    assert ("cluster 'ray' needs Ray, which is installed but cannot be imported (ImportError: simulated: a "
            'broken dependency); reinstall it: pip install "vodrnn[ray]"') in out


def test_a_sigterm_that_ray_turned_into_an_exit_reaches_the_callers_handler(tmp_path):
    """During part of ray.init Ray's own SIGTERM handler is in place (sys.exit(15)): the caller's
    handler (the CLI's: 'terminated', exit 143) gets the signal as at any other time."""
    code = ("import signal, vodrnn.parallel as par\n"
            "class Stop(Exception):\n    pass\n"
            "def handler(n, f):\n    raise Stop()\n"
            "signal.signal(signal.SIGTERM, handler)\n"
            "def init(ray, spec, workers):\n    raise SystemExit(signal.SIGTERM)\n"
            "par._init = init\n"
            "try:\n    with par.cluster_session('ray'):\n        pass\n"
            "except Stop:\n    print('the caller stopped')\n")
    assert _driver(code, tmp_path).strip().splitlines()[-1] == "the caller stopped"


def _driver(code: str, cwd: Path) -> str:
    """Run ``code`` in a second Python process (this vodrnn on its path) in ``cwd``; its stdout."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(vodrnn.__file__).parents[1]),
                                                         os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_attach_to_a_running_cluster_leaves_it_running(local_ray, tmp_path):
    """A second process attaches with ray=ADDRESS, runs its jobs, and disconnects; the cluster lives on."""
    (tmp_path / "tiny.py").write_text(inspect.getsource(square_job))  # a module the driver imports
    code = ("import tiny; from vodrnn.parallel import run_jobs; seen = []; "
            f"print(run_jobs(tiny.square_job, {{'b': 3, 'a': 2}}, cluster='ray={local_ray}', "
            "progress=lambda *a: seen.append(a), notice=print), sorted(seen))")
    # Ray puts the driver's working directory on its workers' import path: tiny.py is found there.
    out = _driver(code, tmp_path)
    assert out.strip().splitlines()[-1] == "{'b': 9, 'a': 4} [('a', 1, 1), ('b', 1, 1)]"
    assert f"connecting to the Ray cluster at {local_ray}\nRay ready in " in out  # the start-up is said
    assert ray.is_initialized() and run_jobs(square_job, {"c": 4}, cluster="ray") == {"c": 16}


def test_a_cluster_running_other_code_is_refused(local_ray, tmp_path):
    """Its results would be cached as this code's: a driver whose code differs from the workers' stops."""
    code = ("import vodrnn.provenance as p; from vodrnn.errors import InputError; from vodrnn.parallel import run_jobs\n"
            "p.source_digest = lambda: 'f' * 64  # as if this driver's code had changed\n"
            f"try:\n    run_jobs(abs, {{'a': -1}}, cluster='ray={local_ray}')\n"
            "except InputError as exc:\n    print(exc)\n")
    out = _driver(code, tmp_path)
    # every node is checked (one pinned task each): a node of other code among others is found too
    assert f"the Ray workers at {local_ray} run other vodrnn code on 1 of 1 nodes: " in out
    assert "here ffffffffffff; install this version on every node" in out


def test_every_node_is_checked_even_two_on_one_address():
    """Raylets of one host, or containers, share an address: each node is checked by its ID."""
    import types

    from vodrnn import parallel
    from vodrnn.provenance import source_digest

    other, this = "a" * 56, "b" * 56  # node IDs; the first runs other vodrnn code
    digest = {other: "0" * 64, this: source_digest()}

    class Task:  # a remote function pinned by options(scheduling_strategy=...)
        def __init__(self, node=None):
            self.node = node

        def options(self, scheduling_strategy):
            return Task(scheduling_strategy.node_id)

        def remote(self):
            return self.node

    fake = types.SimpleNamespace(
        nodes=lambda: [{"NodeID": n, "Alive": True, "Resources": {"CPU": 2}, "NodeManagerAddress": "10.0.0.5"}
                       for n in (other, this)],
        remote=lambda **options: (lambda function: Task()), get=lambda refs, timeout=None: [digest[r] for r in refs],
        exceptions=types.SimpleNamespace(RayError=Exception))
    with pytest.raises(InputError, match=r"other vodrnn code on 1 of 2 nodes: 10.0.0.5 \(node aaaaaaaa, source 0000"):
        parallel._check_worker_code(fake, "10.0.0.5:6379")  # keyed by address, the other node's answer hid it


def test_unreachable_cluster_is_one_line():
    with pytest.raises(InputError, match="cannot reach the Ray cluster at 127.0.0.1:1"):
        run_jobs(square_job, {"a": 1}, cluster="ray=127.0.0.1:1")


def test_an_address_of_another_service_is_one_line_at_once():
    """A port that answers but is no Ray cluster (a web server, the dashboard): Ray would retry for minutes."""
    server = subprocess.Popen([sys.executable, "-u", "-m", "http.server", "0", "--bind", "127.0.0.1"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        port = server.stdout.readline().split("port ")[1].split()[0]  # "Serving HTTP on 127.0.0.1 port N ..."
        with pytest.raises(InputError, match=f"127.0.0.1:{port} answers, but not as a Ray cluster does"):
            run_jobs(square_job, {"a": 1}, cluster=f"ray=127.0.0.1:{port}")
    finally:
        server.terminate()
        server.wait()
    with pytest.raises(InputError, match="give HOST:PORT or ray://HOST:PORT"):
        run_jobs(square_job, {"a": 1}, cluster="ray=http://127.0.0.1:8265")
