"""Speed, memory and trackability figures of the synthetic KITTI renderer (prints, never asserts).

Usage: PYTHONPATH=src python benchmarks/synth_speed.py [--frames N]

- rendering alone at 1241x376 (KITTI 00 calibration) along trajectory 00, nuisances none and default;
- the whole ``write_sequence`` (rendering + PNG writing threads);
- resident memory and live world chunks early and late in the 3.7 km trajectory 00;
- ORB cross-checked matches and essential-matrix rotation error on KITTI 07 (nuisances none/default).
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time

import cv2
import numpy as np

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import DEFAULT, NONE, StreetRenderer, load_kitti_trajectory, write_sequence
from vodrnn.geometry import relative_poses, rotation_angle


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def rate(n: int, wall: float, cpu: float) -> str:
    """Frames/s measured, and the CPU time per frame of all threads (on a shared machine the wall
    rate drops while the CPU time stays: 2 cores / CPU time is the rate on an idle 2-core machine)."""
    return (f"{n / wall:6.1f} frames/s wall, {1000 * cpu / n:6.1f} ms CPU/frame "
            f"(idle 2-core bound {2 * n / cpu:6.1f} frames/s)")


def render_rate(poses, cal, size, nuisances, frames: range) -> str:
    with StreetRenderer(poses, cal, size, nuisances, seed=0) as street:
        street.frame(frames[0])  # warm up: shaders, first chunks
        t, c = time.perf_counter(), time.process_time()
        for k in frames:
            street.frame(k)
        return rate(len(frames), time.perf_counter() - t, time.process_time() - c)


def trackability(nuisances, label: str) -> None:
    T = load_kitti_trajectory("07")
    cal, size = kitti_camera("07")
    rel = relative_poses(T)
    angle = np.degrees(rotation_angle(rel[:, :3, :3]))
    speed = np.linalg.norm(rel[:, :3, 3], axis=1)
    straight = np.flatnonzero((angle < 0.05) & (speed > 0.5))
    groups = {"straight": straight[np.linspace(0, len(straight) - 1, 12).astype(int)] + 1,
              "sharpest turns": np.argsort(angle)[-12:] + 1}
    orb = cv2.ORB_create(nfeatures=3000)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    cv2.setRNGSeed(0)
    with StreetRenderer(T, cal, size, nuisances, seed=3) as street:
        for name, ks in groups.items():
            counts, errors = [], []
            for k in ks:
                ka, da = orb.detectAndCompute(street.frame(k - 1), None)
                kb, db = orb.detectAndCompute(street.frame(k), None)
                m = matcher.match(da, db)
                p1 = np.float64([ka[x.queryIdx].pt for x in m])
                p2 = np.float64([kb[x.trainIdx].pt for x in m])
                E, mask = cv2.findEssentialMat(p1, p2, cal.K, cv2.USAC_MAGSAC, 0.999, 1.0)
                _, R, _, _ = cv2.recoverPose(E, p1, p2, cal.K, mask=mask)
                counts.append(len(m))
                errors.append(np.degrees(rotation_angle(R @ rel[k - 1, :3, :3])))
            print(f"07 {label:8s} {name:15s}: ORB cross-checked matches min {min(counts)} median "
                  f"{int(np.median(counts))}; rotation error median {np.median(errors):.3f} deg, "
                  f"max {max(errors):.3f} deg ({len(ks)} pairs)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    args = parser.parse_args()
    T = load_kitti_trajectory("00")
    cal, size = kitti_camera("00")
    frames = range(1000, 1000 + args.frames)
    print(f"load average before: {open('/proc/loadavg').read().split()[:3]}")
    for label, nz in (("none", NONE), ("default", DEFAULT)):
        print(f"render only {size[0]}x{size[1]}, nuisances {label:8s}: {render_rate(T, cal, size, nz, frames)}")
    with tempfile.TemporaryDirectory() as tmp:
        t, c = time.perf_counter(), time.process_time()
        write_sequence(tmp, "00", T, cal, size, DEFAULT, seed=0, frames=frames)
        print(f"write_sequence with PNGs, nuisances default: "
              f"{rate(len(frames), time.perf_counter() - t, time.process_time() - c)} (with start-up)")
    with StreetRenderer(T, cal, size, DEFAULT, seed=0) as street:
        for start in (0, 2000, 4400):
            for k in range(start, start + 100):
                street.frame(k)
            print(f"after frames {start}-{start + 99} of 00 (s = {street.path.frame_s[k]:6.0f} m): "
                  f"{street.live_chunks} live chunks, RSS {rss_mb():.0f} MB, "
                  f"peak {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    trackability(NONE, "none")
    trackability(DEFAULT, "default")


if __name__ == "__main__":
    main()
