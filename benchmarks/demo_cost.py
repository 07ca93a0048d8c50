"""Where the time of ``vodrnn demo`` goes: CPU seconds of rendering, VO and training, and the 2-core floor.

    PYTHONPATH=src python benchmarks/demo_cost.py [--frames 60] [--epochs 300] [--samples 807] [--json FILE]

Streams ``--frames`` frames of the demo's first stretch from a renderer child process into
the demo's VO, as a demo job does (``SyntheticVOJob``), and fits every corrector of the demo
configuration for ``--epochs`` epochs on ``--samples`` VO-like rows in three training parts
(LM-BR's cost per epoch depends on the number of rows, not on their values, but how many epochs
it runs before it converges does: VO-like rows run all of them, as the demo's do; the demo's
training set has about 807),
with one OpenCV and one BLAS thread as in the demo's worker processes.  CPU time is measured
beside wall time: ``process_time`` for this process (the VO), the reaped children's
``getrusage`` for the renderer (its start-up measured alone on one frame, and taken off), so
that a figure taken on a busy machine still says what the work costs.  The projection
multiplies the per-frame CPU costs by the demo's frame count and adds a renderer start-up per
stretch and the trainings: divided by two, it is the demo's wall time on two free cores if
both were kept busy all the time.
"""

from __future__ import annotations

import resource
import time

import numpy as np
from _harness import Bench, positive_int, run
from threadpoolctl import threadpool_limits

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import load_kitti_trajectory, render_sequence
from vodrnn.drnn.correctors import make_corrector
from vodrnn.experiment import load_config
from vodrnn.vo.pipeline import MonocularVO


def _clock() -> tuple[float, float, float]:
    """Wall time, this process's CPU time and the CPU time of its reaped children [s]."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter(), time.process_time(), children.ru_utime + children.ru_stime


def main() -> None:
    bench = Bench("demo_cost", __doc__)
    bench.parser.add_argument("--frames", type=positive_int, default=60,
                              help="frames to render and run the VO on (at least 2; default 60)")
    bench.parser.add_argument("--epochs", type=positive_int, default=None, help="training epochs (default: the demo's)")
    bench.parser.add_argument("--samples", type=positive_int, default=807,
                              help="VO-like training rows (default 807, about the demo's training set)")
    args = bench.parse()
    if args.frames < 2:
        bench.parser.error("--frames: at least 2 (the VO's first frame has no motion)")
    import cv2

    cv2.setNumThreads(1)  # one OpenCV and one BLAS thread, as in the demo's worker processes (vodrnn.parallel)
    threadpool_limits(1)
    config = load_config("demo")
    demo = config.demo
    stretch = demo.stretches[0]
    calibration, size = kitti_camera(stretch.trajectory)
    poses = load_kitti_trajectory(stretch.trajectory)
    frames = range(stretch.frames.start, stretch.frames.start + args.frames)
    w0, _, r0 = _clock()
    for _ in render_sequence(poses, calibration, size, demo.nuisances, demo.seed, frames[:1], processes=1):
        pass
    w1, c1, r1 = _clock()
    startup_cpu = r1 - r0  # the child's imports, textures, renderer set-up and its one frame
    vo = MonocularVO(calibration, config.vo)
    for image, _ in render_sequence(poses, calibration, size, demo.nuisances, demo.seed, frames, processes=1):
        vo.step(image)
    w2, c2, r2 = _clock()
    n = len(frames)
    render_cpu, vo_cpu = (r2 - r1 - startup_cpu) / (n - 1), (c2 - c1) / n
    bench.record("renderer start-up", {"wall_s": w1 - w0, "cpu_s": startup_cpu})
    bench.record("render (child process)", {"frames": n, "ms_per_frame_cpu": 1e3 * render_cpu})
    bench.record("vo (this process)", {"frames": n, "ms_per_frame_cpu": 1e3 * vo_cpu})
    bench.record("stream render -> vo (wall, with the renderer start-up)",
                 {"frames": n, "ms_per_frame_wall": 1e3 * (w2 - w1) / n})
    # VO-like rows: the inputs' increments are the targets with a gain and noise (random targets
    # would let LM-BR stop within a few dozen epochs, where the demo's data runs all of them),
    # in three training parts as the demo's split has (the validated correctors' folds)
    rng = np.random.default_rng(0)
    Y = rng.normal(size=(args.samples, 3)) * 0.01
    X = np.hstack([1.01 * Y + rng.normal(size=Y.shape) * 1e-3, rng.normal(size=(args.samples, 8))])
    parts = np.arange(args.samples) * 3 // args.samples
    epochs = args.epochs or config.training.epochs
    train_cpu = 0.0
    for name in config.correctors:
        model = make_corrector(name, **{**config.training.to_dict(), "epochs": epochs})
        t0, p0, _ = _clock()
        model.fit(X, Y, groups=parts, folds=parts)
        t1, p1, _ = _clock()
        train_cpu += p1 - p0
        bench.record(f"train {name}", {"epochs_run": model.fit_info_.get("epochs"), "wall_s": t1 - t0,
                                       "cpu_s": p1 - p0})
    total_frames = sum(len(s.frames) for s in demo.stretches)
    render_total = total_frames * render_cpu + len(demo.stretches) * startup_cpu
    total = render_total + total_frames * vo_cpu + train_cpu
    bench.record("demo projection", {"frames": total_frames, "render_cpu_s": render_total,
                                     "vo_cpu_s": total_frames * vo_cpu, "train_cpu_s": train_cpu,
                                     "total_cpu_s": total, "two_core_floor_s": total / 2})
    bench.finish()


if __name__ == "__main__":
    run(main)
