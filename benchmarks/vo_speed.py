"""Speed (and accuracy) of the VO configurations: milliseconds per stage, frames per second.

Usage::

    PYTHONPATH=src python benchmarks/vo_speed.py [--dataset ROOT --seq NN] [--configs default fast ...]

Defaults to the real KITTI snippet in ../shared (sequence 06, 51 frames).  The
frame rate is the wall time of ``MonocularVO.run`` over the sequence, image
decoding included; the stage columns are means per frame.  Accuracy (no
alignment, ground-truth scale, both trajectories start at the ground-truth
first pose) is printed when the sequence has ground truth.  Then: matching
of 2000 SIFT descriptors (ours against OpenCV's brute-force cross-check), and
the resident memory while streaming many frames (it must stay flat).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from vodrnn.datasets.kitti import Sequence
from vodrnn.geometry import rotation_angle
from vodrnn.vo.config import PRESETS
from vodrnn.vo.matching import mutual_nearest
from vodrnn.vo.pipeline import STAGES, MonocularVO

# repo/../shared (a worktree at work/wt/NAME finds it one level further up)
SNIPPET = next((p / "shared" / "kitti" / "real_snippet" for p in Path(__file__).resolve().parents[1:4]
                if (p / "shared" / "kitti" / "real_snippet").is_dir()), Path("../shared/kitti/real_snippet"))


def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def bench_config(seq: Sequence, name: str, repeats: int) -> None:
    best = np.inf
    for _ in range(repeats):
        vo = MonocularVO(seq.calibration, PRESETS[name])
        t0 = time.perf_counter()
        log = vo.run(seq)
        best = min(best, time.perf_counter() - t0)
    stages = "  ".join(f"{s} {v:6.1f}" for s, v in zip(STAGES, log.time_ms.mean(axis=0)))
    line = f"{name:8s} {len(seq) / best:6.1f} frames/s  {1e3 * best / len(seq):6.1f} ms/frame  [{stages}]"
    if seq.poses is not None:
        est, gt = log.trajectory(), seq.poses
        ang = np.degrees(rotation_angle(np.swapaxes(gt[:, :3, :3], 1, 2) @ est[:, :3, :3]))
        pos = np.linalg.norm(gt[:, :3, 3] - est[:, :3, 3], axis=1)
        line += f"  rot RMSE {np.sqrt(np.mean(ang ** 2)):.3f} deg  trans RMSE {np.sqrt(np.mean(pos ** 2)):.3f} m"
    line += f"  inliers {log.n_inliers.mean():.0f}  not OK {int((~log.ok).sum())}"
    print(line, flush=True)


def bench_matching(seq: Sequence) -> None:
    sift = cv2.SIFT_create(nfeatures=2000)
    _, da = sift.detectAndCompute(seq.image(0), None)
    _, db = sift.detectAndCompute(seq.image(1), None)
    da, db = da[:2000], db[:2000]
    bf = cv2.BFMatcher(cv2.NORM_L2, crossCheck=True)
    for label, fn in (("mutual_nearest", lambda: mutual_nearest(da, db, binary=False)),
                      ("mutual_nearest+ratio", lambda: mutual_nearest(da, db, binary=False, ratio=0.8)),
                      ("BFMatcher crossCheck", lambda: bf.match(da, db))):
        fn()
        t0 = time.perf_counter()
        for _ in range(5):
            n = len(fn() if label.startswith("BF") else fn()[0])
        print(f"match {len(da)}x{len(db)} SIFT  {label:22s} {1e3 * (time.perf_counter() - t0) / 5:6.1f} ms  "
              f"{n} matches", flush=True)


def bench_memory(seq: Sequence, frames: int) -> None:
    vo = MonocularVO(seq.calibration, PRESETS["default"])
    images = [seq.image(i) for i in range(len(seq))]
    marks = []
    for k in range(frames):
        vo.step(images[k % len(images)] if (k // len(images)) % 2 == 0 else images[-1 - k % len(images)])
        if (k + 1) % (frames // 5) == 0:
            marks.append(f"{k + 1}: {rss_mb():.0f} MB")
    print("memory (RSS) while streaming frames:", ", ".join(marks), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", default=str(SNIPPET))
    parser.add_argument("--seq", default="06")
    parser.add_argument("--configs", nargs="+", default=list(PRESETS))
    parser.add_argument("--repeats", type=int, default=2, help="runs per configuration (best is shown)")
    parser.add_argument("--memory-frames", type=int, default=1000)
    args = parser.parse_args()
    seq = Sequence(args.dataset, args.seq)
    print(f"{seq}: {seq.image_size[0]}x{seq.image_size[1]}, OpenCV {cv2.__version__}, "
          f"{cv2.getNumThreads()} OpenCV threads", flush=True)
    for name in args.configs:
        bench_config(seq, name, args.repeats)
    bench_matching(seq)
    bench_memory(seq, args.memory_frames)


if __name__ == "__main__":
    main()
