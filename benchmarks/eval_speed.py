"""Time `vodrnn eval` work on one long sequence: reading files and every metric.

Usage: python benchmarks/eval_speed.py [GT_FILE EST_FILE]
Default: KITTI 00 ground truth against the published ORB-SLAM2 result in ../shared.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from vodrnn.datasets.kitti import read_pose_file, read_poses
from vodrnn.evaluation.metrics import Alignment, evaluate

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


def main() -> None:
    if len(sys.argv) == 3:
        gt_path, est_path = Path(sys.argv[1]), Path(sys.argv[2])
    else:
        gt_path = SHARED / "kitti/poses/00.txt"
        est_path = SHARED / "reference/published_results/orb_kitti00/00.txt"
    for alignment in Alignment:
        best_read, best_eval = float("inf"), float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            gt = read_poses(gt_path)
            est = read_pose_file(est_path)
            t1 = time.perf_counter()
            evaluate(gt, est.poses, est.frames, alignment)
            t2 = time.perf_counter()
            best_read, best_eval = min(best_read, t1 - t0), min(best_eval, t2 - t1)
        print(f"{len(est.frames)} frames, align={alignment.value:<10} read {1000 * best_read:7.1f} ms"
              f"   metrics {1000 * best_eval:7.1f} ms   total {1000 * (best_read + best_eval):7.1f} ms")


if __name__ == "__main__":
    main()
