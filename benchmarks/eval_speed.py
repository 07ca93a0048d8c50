"""Time `vodrnn eval` work on one long sequence: reading files and every metric.

Usage: python benchmarks/eval_speed.py [--gt GT_FILE --est EST_FILE] [--json FILE]
Default: KITTI 00 ground truth against the published ORB-SLAM2 result in ../shared.
Each figure is the best of 5 repetitions.
"""

from __future__ import annotations

import time
from pathlib import Path

from _harness import SHARED, Bench, run

from vodrnn.datasets.kitti import read_pose_file, read_poses
from vodrnn.evaluation.metrics import Alignment, evaluate



def main() -> None:
    bench = Bench("eval_speed", __doc__)
    bench.parser.add_argument("--gt", type=Path, default=SHARED / "kitti/poses/00.txt",
                              help="ground-truth KITTI pose file (default: ../shared/kitti/poses/00.txt)")
    bench.parser.add_argument("--est", type=Path,
                              default=SHARED / "reference/published_results/orb_kitti00/00.txt",
                              help="estimated KITTI pose file, 12 or 13 columns (default: the published "
                                   "ORB-SLAM2 00 in ../shared/reference/published_results/orb_kitti00)")
    args = bench.parse()
    for alignment in Alignment:
        best_read, best_eval = float("inf"), float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            gt = read_poses(args.gt)
            est = read_pose_file(args.est)
            t1 = time.perf_counter()
            evaluate(gt, est.poses, est.frames, alignment)
            t2 = time.perf_counter()
            best_read, best_eval = min(best_read, t1 - t0), min(best_eval, t2 - t1)
        bench.record(f"align={alignment.value}", {"frames": len(est.frames), "read_ms": 1000 * best_read,
                                                  "metrics_ms": 1000 * best_eval,
                                                  "total_ms": 1000 * (best_read + best_eval)})
    bench.finish()


if __name__ == "__main__":
    run(main)
