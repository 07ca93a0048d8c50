"""Where the time of ``vodrnn demo`` goes: CPU seconds of rendering, VO and training, and the 2-core floor.

    python benchmarks/demo_cost.py [--frames 60] [--epochs 300] [--samples 805] [--json FILE]

Renders ``--frames`` frames of the demo's first stretch in memory, runs the demo's VO
on them, and fits every corrector of the demo configuration for ``--epochs`` epochs on
``--samples`` random rows (LM-BR's cost per epoch depends on the number of rows, not on
their values; the demo's training set has about 805), with one OpenCV and one BLAS
thread as in the demo's worker processes.  CPU time (``process_time``,
every thread of the process) is measured beside wall time, so that a figure taken on a
busy machine still says what the work costs.  The projection multiplies the per-frame
CPU cost by the demo's frame count and adds the trainings: divided by two, it is the
demo's wall time on two free cores if both were kept busy all the time.
"""

from __future__ import annotations

import time

import numpy as np
from _harness import Bench
from threadpoolctl import threadpool_limits

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import load_kitti_trajectory, render_sequence
from vodrnn.drnn.correctors import make_corrector
from vodrnn.experiment import load_config
from vodrnn.vo.pipeline import MonocularVO


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def main() -> None:
    bench = Bench("demo_cost", __doc__)
    bench.parser.add_argument("--frames", type=int, default=60, help="frames to render and run the VO on")
    bench.parser.add_argument("--epochs", type=int, default=None, help="training epochs (default: the demo's)")
    bench.parser.add_argument("--samples", type=int, default=805, help="training rows")
    args = bench.parse()
    import cv2

    cv2.setNumThreads(1)  # one OpenCV and one BLAS thread, as in the demo's worker processes (vodrnn.parallel)
    threadpool_limits(1)
    config = load_config("demo")
    demo = config.demo
    stretch = demo.stretches[0]
    calibration, size = kitti_camera(stretch.trajectory)
    frames = range(stretch.frames.start, stretch.frames.start + args.frames)
    w0, c0 = _clock()
    images = [image for image, _ in render_sequence(load_kitti_trajectory(stretch.trajectory), calibration, size,
                                                    demo.nuisances, demo.seed, frames)]
    w1, c1 = _clock()
    vo = MonocularVO(calibration, config.vo)
    for image in images:
        vo.step(image)
    w2, c2 = _clock()
    n = len(images)
    render_cpu, vo_cpu = (c1 - c0) / n, (c2 - c1) / n
    bench.record("render", {"frames": n, "ms_per_frame_wall": 1e3 * (w1 - w0) / n, "ms_per_frame_cpu": 1e3 * render_cpu})
    bench.record("vo", {"frames": n, "ms_per_frame_wall": 1e3 * (w2 - w1) / n, "ms_per_frame_cpu": 1e3 * vo_cpu})
    rng = np.random.default_rng(0)
    X, Y = rng.normal(size=(args.samples, 11)) * 0.01, rng.normal(size=(args.samples, 3)) * 0.01
    epochs = args.epochs or config.training.epochs
    train_cpu = 0.0
    for name in config.correctors:
        model = make_corrector(name, **{**config.training.to_dict(), "epochs": epochs})
        t0, p0 = _clock()
        model.fit(X, Y)
        t1, p1 = _clock()
        train_cpu += p1 - p0
        bench.record(f"train {name}", {"epochs_run": model.fit_info_.get("epochs"), "wall_s": t1 - t0,
                                       "cpu_s": p1 - p0})
    total_frames = sum(len(s.frames) for s in demo.stretches)
    vo_total = total_frames * (render_cpu + vo_cpu)
    bench.record("demo projection", {"frames": total_frames, "render_cpu_s": total_frames * render_cpu,
                                     "vo_cpu_s": total_frames * vo_cpu, "train_cpu_s": train_cpu,
                                     "total_cpu_s": vo_total + train_cpu,
                                     "two_core_floor_s": (vo_total + train_cpu) / 2})
    bench.finish()


if __name__ == "__main__":
    main()
