"""Time `vodrnn eval` work on one long sequence: reading files and every metric.

Usage: PYTHONPATH=src python benchmarks/eval_speed.py [--gt GT_FILE --est EST_FILE] [--json FILE]
Default: KITTI 00 ground truth against the published ORB-SLAM2 result in ../shared.
Each figure is the best of 5 repetitions.  Reading both files (``read_poses`` and
``read_pose_file``, which check every pose) is timed once, beside its floor in the same run:
``np.loadtxt`` of the same two files (numbers only, no checks), and their ratio; then the
metrics of every alignment (``total_ms``: the read plus that alignment's metrics).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _harness import SHARED, Bench, run

from vodrnn.datasets.kitti import read_pose_file, read_poses
from vodrnn.evaluation.metrics import Alignment, evaluate

REPEATS = 5


def best_ms(work: Callable[[], object]) -> float:
    """The best wall time of ``REPEATS`` calls of ``work`` [ms]."""
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - t0)
    return 1000 * best


def main() -> None:
    bench = Bench("eval_speed", __doc__)
    bench.parser.add_argument("--gt", type=Path, default=SHARED / "kitti/poses/00.txt",
                              help="ground-truth KITTI pose file (default: ../shared/kitti/poses/00.txt)")
    bench.parser.add_argument("--est", type=Path,
                              default=SHARED / "reference/published_results/orb_kitti00/00.txt",
                              help="estimated KITTI pose file, 12 or 13 columns (default: the published "
                                   "ORB-SLAM2 00 in ../shared/reference/published_results/orb_kitti00)")
    args = bench.parse()
    gt, est = read_poses(args.gt), read_pose_file(args.est)
    read_ms = best_ms(lambda: (read_poses(args.gt), read_pose_file(args.est)))
    floor_ms = best_ms(lambda: (np.loadtxt(args.gt), np.loadtxt(args.est)))
    bench.record("read", {"frames": len(est.frames), "read_ms": read_ms, "loadtxt_floor_ms": floor_ms,
                          "ratio_to_floor": read_ms / floor_ms})
    for alignment in Alignment:
        metrics_ms = best_ms(lambda: evaluate(gt, est.poses, est.frames, alignment))
        bench.record(f"align={alignment.value}", {"frames": len(est.frames), "metrics_ms": metrics_ms,
                                                  "total_ms": read_ms + metrics_ms})
    bench.finish()


if __name__ == "__main__":
    run(main)
