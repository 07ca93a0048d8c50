"""The same small job set on the local process pool and on a local Ray: wall times, start-up, identical results.

Usage: PYTHONPATH=src python benchmarks/ray_speed.py [--seqs 07 05 06 04] [--frames 40] [--epochs 100]
           [--samples 3000] [--workers 2] [--json FILE]

Jobs, as an experiment has them: one job a sequence renders ``--frames`` frames of its KITTI
trajectory and streams them into the VO (log written to disk), then one job a corrector trains
it on ``--samples`` simulated samples (model written to disk). Both run first on the local pool,
then on a local Ray of ``--workers`` CPUs; the logs (but their wall-time column ``time_ms``),
the models and the returned results are compared exactly.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from _harness import Bench, positive_int, run

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import DEFAULT, load_kitti_trajectory, render_sequence, require_renderer
from vodrnn.drnn.correctors import make_corrector
from vodrnn.geometry import rebase
from vodrnn.parallel import cluster_session, run_jobs
from vodrnn.vo.config import VOConfig
from vodrnn.vo.pipeline import MonocularVO

CORRECTORS = ("drnn", "drnn_robust")


def stream_vo_job(job: tuple, report) -> int:
    """Render ``n`` frames of trajectory ``seq`` into the VO; saves the log; returns its inliers in total."""
    seq, n, out = job
    poses = load_kitti_trajectory(seq)[:n]
    calibration, size = kitti_camera(seq)
    images = (image for image, _ in render_sequence(poses, calibration, size, DEFAULT, 0))
    log = MonocularVO(calibration, VOConfig()).run_stream(images, range(n), seq, {"synthetic": seq},
                                                         rebase(poses), report)
    log.save(Path(out) / f"{seq}.npz")
    return int(log.n_inliers.sum())


def fit_job(job: tuple, report) -> list[float]:
    """Train one corrector; saves the model; returns its predictions' first row."""
    name, epochs, X, Y, out = job
    model = make_corrector(name, epochs=epochs, seed=0).fit(X, Y, progress=report)
    model.save(Path(out) / f"{name}.npz")
    return model.predict(X[:1])[0].tolist()


def samples(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Simulated DRNN inputs (n, 11) and targets (n, 3): a smooth map plus noise."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(n, 11))
    return X, np.tanh(X[:, :3] @ rng.normal(size=(3, 3)) + 0.1 * X[:, 3:6]) + 0.02 * rng.normal(size=(n, 3))


def npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files if k != "time_ms"}  # time_ms: wall time, differs by nature


def same_files(a: Path, b: Path) -> bool:
    files = sorted(p.name for p in a.iterdir())
    if files != sorted(p.name for p in b.iterdir()):
        return False
    pairs = [(npz(a / f), npz(b / f)) for f in files]
    return all(x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x) for x, y in pairs)


def main() -> None:
    bench = Bench("ray_speed", __doc__)
    bench.parser.add_argument("--seqs", nargs="+", default=["07", "05", "06", "04"],
                              help="KITTI trajectories to render, one VO job each (default 07 05 06 04)")
    bench.parser.add_argument("--frames", type=positive_int, default=40,
                              help="frames rendered a sequence, from its first (default 40)")
    bench.parser.add_argument("--epochs", type=positive_int, default=100,
                              help="training epochs of each corrector (default 100)")
    bench.parser.add_argument("--samples", type=positive_int, default=3000,
                              help="simulated training samples (default 3000)")
    bench.parser.add_argument("--workers", type=positive_int, default=2,
                              help="processes of the local pool and CPUs of the local Ray (default 2)")
    args = bench.parse()
    for seq in args.seqs:  # an unknown name: one line now, not from inside the first job
        load_kitti_trajectory(seq)
    require_renderer()
    tmp = Path(tempfile.mkdtemp(prefix="ray_speed_"))
    try:
        compare(bench, args, tmp)
    finally:  # also when a job fails or the run is interrupted
        shutil.rmtree(tmp, ignore_errors=True)
    bench.finish()


def compare(bench: Bench, args: argparse.Namespace, tmp: Path) -> None:
    """Run the job set on the local pool, then on a local Ray, in ``tmp``; record the rows.

    Parameters
    ----------
    bench : the benchmark's rows.
    args : its parsed options (``seqs``, ``frames``, ``epochs``, ``samples``, ``workers``).
    tmp : an empty folder for the logs and models of both runs.
    """
    X, Y = samples(args.samples)
    results: dict[str, dict[str, Any]] = {}

    def run_set(where: str, cluster: str | None) -> dict[str, float]:
        logs, models = tmp / where / "logs", tmp / where / "models"
        logs.mkdir(parents=True)
        models.mkdir()
        t0 = time.perf_counter()
        vo = run_jobs(stream_vo_job, {s: (s, args.frames, str(logs)) for s in args.seqs}, args.workers,
                      lambda *a: None, cluster)
        t1 = time.perf_counter()
        fits = run_jobs(fit_job, {n: (n, args.epochs, X, Y, str(models)) for n in CORRECTORS}, args.workers,
                        lambda *a: None, cluster)
        t2 = time.perf_counter()
        results[where] = {"vo": vo, "fits": fits}
        return {"vo_s": t1 - t0, "vo_frames_per_s": len(args.seqs) * args.frames / (t1 - t0),
                "train_s": t2 - t1, "total_s": t2 - t0}

    pool = run_set("pool", None)
    bench.record("pool", {**pool, "load_1min": os.getloadavg()[0]})
    t0 = time.perf_counter()
    with cluster_session("ray", args.workers):
        startup = time.perf_counter() - t0
        on_ray = run_set("ray", "ray")
        t1 = time.perf_counter()
    bench.record("ray", {"startup_s": startup, **on_ray, "shutdown_s": time.perf_counter() - t1,
                         "load_1min": os.getloadavg()[0]})
    bench.record("ray/pool", {"total": on_ray["total_s"] / pool["total_s"],
                              "total_with_startup": (on_ray["total_s"] + startup) / pool["total_s"]})
    files = all(same_files(tmp / "pool" / d, tmp / "ray" / d) for d in ("logs", "models"))
    bench.record("identical", {"results": results["pool"] == results["ray"], "logs_and_models": files,
                               "jobs": len(args.seqs) + len(CORRECTORS)})


if __name__ == "__main__":
    run(main)
