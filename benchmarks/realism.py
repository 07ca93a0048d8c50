"""Realism of synthetic KITTI: the plain VO on real KITTI frames against synthetic ones (prints only).

Usage::

    PYTHONPATH=src python benchmarks/realism.py [--seeds 0 1 2] [--nuisances default]
        [--long 07:0:200] [--worst N]

Sources: the real KITTI frames of ``../shared/kitti/real_snippet`` (sequence 06,
frames 0-50), synthetic frames rendered along the same stretch of the real
trajectory 06 (one row per world seed), and longer synthetic stretches
(``SEQ:A:B``, e.g. with turns) for the error distribution.  Synthetic frames are
streamed (``render_sequence``), nothing is written.  The VO is the default
``MonocularVO`` with the nominal calibration (for synthetic frames: the one
``vodrnn synth`` would write to calib.txt, not the true rendering camera).

Columns (per-frame figures are over the pairs (k-1, k)):

- rot err med/p90/max: angle of ``R_gt_rel^T R_vo_rel`` [deg];
- yaw/pitch/roll bias: mean signed error per frame, components of the rotation
  vector of ``R_gt_rel^T R_vo_rel`` about the camera y (down), x (right) and z
  (forward) axes [deg/frame]; sd y/p/r: their standard deviations [deg];
- FAST: corners FAST finds at the VO's threshold before bucketing (the VO keeps at most
  ``n_features`` of them, so its keypoint count alone says little); kp, match, inl%:
  keypoints in frame k, matches, inliers / matches (means);
- motion: median over frames of the median displacement of the matched features [px];
- rotRMSE, trRMSE: the integrated trajectory with ground-truth scale, started at
  the ground-truth first pose, against ground truth (no alignment) [deg, m].
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vodrnn.datasets.kitti import Calibration, Sequence, kitti_camera
from vodrnn.datasets.synthetic import load_kitti_trajectory, load_nuisances, render_sequence
from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses, rotation_angle, rotvec_to_matrix
from vodrnn.vo.pipeline import MonocularVO

# repo/../shared (a worktree at work/wt/NAME finds it one level further up)
SNIPPET = next((p / "shared" / "kitti" / "real_snippet" for p in Path(__file__).resolve().parents[1:4]
                if (p / "shared" / "kitti" / "real_snippet").is_dir()), Path("../shared/kitti/real_snippet"))

#: In the real ground truth of 06 the first 12 relative rotations are identical (-0.039 deg yaw
#: each: the pose at the start is interpolated, not measured); the VO's yaw "errors" there
#: (up to 0.14 deg) are ground-truth errors, so the real rows are also given from frame 12 on.
FIRST_MOVING_GT = 12


@dataclass
class Run:
    """Per-pair measurements of one VO run against ground truth."""

    rot_err_deg: NDArray[np.float64]     # (M,)
    signed_err_deg: NDArray[np.float64]  # (M, 3) rotation vector of R_gt^T R_vo, camera axes x, y, z
    n_corners: NDArray[np.float64]
    n_keypoints: NDArray[np.float64]
    n_matches: NDArray[np.float64]
    n_inliers: NDArray[np.float64]
    motion_px: NDArray[np.float64]
    rot_rmse_deg: float
    trans_rmse_m: float
    frames: NDArray[np.int64]            # frame index k of each pair


def run_vo(images: Iterable[NDArray[np.uint8]], poses: NDArray[np.float64], calibration: Calibration,
           first_frame: int) -> Run:
    """Run the default VO over ``images`` (whose ground truth is ``poses`` (N, 4, 4)) and measure it."""
    vo = MonocularVO(calibration)
    track = vo.tracker.process
    motions: list[float] = []
    corners: list[int] = []
    fast = cv2.FastFeatureDetector_create(vo.config.fast_threshold)

    def process(image):  # record the matches' displacement as the VO sees them, and the corners
        corr = track(image)
        corners.append(len(fast.detect(image)))
        if len(corr):
            motions.append(float(np.median(np.linalg.norm(corr.cur - corr.prev, axis=1))))
        elif vo.n_frames > 0:
            motions.append(0.0)
        return corr

    vo.tracker.process = process
    results = [r for r in (vo.step(im) for im in images) if r is not None]
    rel = relative_poses(poses)
    R_vo = rotvec_to_matrix(np.array([r.rotvec for r in results]))
    err = np.swapaxes(rel[:, :3, :3], 1, 2) @ R_vo
    est = integrate(R_vo, np.array([r.direction for r in results]),
                    np.linalg.norm(rel[:, :3, 3], axis=1), poses[0])
    ang = np.degrees(rotation_angle(np.swapaxes(poses[:, :3, :3], 1, 2) @ est[:, :3, :3]))
    pos = np.linalg.norm(poses[:, :3, 3] - est[:, :3, 3], axis=1)
    return Run(rot_err_deg=np.degrees(rotation_angle(err)), signed_err_deg=np.degrees(matrix_to_rotvec(err)),
               n_corners=np.array(corners[-len(results):], float),
               n_keypoints=np.array([r.n_keypoints for r in results], float),
               n_matches=np.array([r.n_matches for r in results], float),
               n_inliers=np.array([r.n_inliers for r in results], float),
               motion_px=np.array(motions[-len(results):]),
               rot_rmse_deg=float(np.sqrt(np.mean(ang ** 2))), trans_rmse_m=float(np.sqrt(np.mean(pos ** 2))),
               frames=first_frame + 1 + np.arange(len(results)))


HEADER = (f"{'source':24s} {'rot err med':>11s} {'p90':>6s} {'max':>6s}  {'yaw':>7s} {'pitch':>7s} "
          f"{'roll':>7s}  {'sd y/p/r':>17s}  {'FAST':>5s} {'kp':>5s} {'match':>5s} {'inl%':>5s} {'motion':>6s}  {'rotRMSE':>7s} {'trRMSE':>6s}")


def row(label: str, r: Run) -> str:
    e = r.rot_err_deg
    bias, sd = r.signed_err_deg.mean(axis=0), r.signed_err_deg.std(axis=0)
    inl = 100 * np.sum(r.n_inliers) / max(np.sum(r.n_matches), 1)
    return (f"{label:24s} {np.median(e):11.3f} {np.percentile(e, 90):6.3f} {e.max():6.3f}  "
            f"{bias[1]:+7.4f} {bias[0]:+7.4f} {bias[2]:+7.4f}  {sd[1]:.3f}/{sd[0]:.3f}/{sd[2]:.3f}  "
            f"{r.n_corners.mean():5.0f} {r.n_keypoints.mean():5.0f} "
            f"{r.n_matches.mean():5.0f} {inl:5.1f} {np.median(r.motion_px):6.1f}  "
            f"{r.rot_rmse_deg:7.3f} {r.trans_rmse_m:6.3f}")


def synthetic(seq: str, frames: range, nuisances, seed: int) -> Run:
    T = load_kitti_trajectory(seq)
    cal, size = kitti_camera(seq)
    stream = list(render_sequence(T, cal, size, nuisances, seed=seed, frames=frames))
    return run_vo((im for im, _ in stream), np.array([p for _, p in stream]), cal, frames.start)


def parse_stretch(text: str) -> tuple[str, range]:
    seq, a, b = text.split(":")
    return seq, range(int(a), int(b))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2],
                        help="world seeds of the synthetic 06 0:51 rows")
    parser.add_argument("--nuisances", default="default", help="default, none or a TOML file")
    parser.add_argument("--long", nargs="*", default=["07:0:200"], help="longer synthetic stretches SEQ:A:B")
    parser.add_argument("--long-seed", type=int, default=0)
    parser.add_argument("--worst", type=int, default=0, help="list the N worst synthetic frames of each source")
    parser.add_argument("--no-real", action="store_true", help="skip the real snippet")
    args = parser.parse_args()
    nz = load_nuisances(args.nuisances)
    print(f"nuisances {args.nuisances}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(HEADER, flush=True)
    t0 = time.perf_counter()
    if not args.no_real:
        seq = Sequence(SNIPPET, "06")
        for a in (0, FIRST_MOVING_GT):
            real = run_vo((seq.image(i) for i in range(a, len(seq))), seq.poses[a:], seq.calibration, a)
            print(row(f"real 06 {a}:{len(seq)}", real), flush=True)
    runs: list[tuple[str, Run]] = []
    for s in args.seeds:
        runs.append((f"synth 06 0:51 seed {s}", synthetic("06", range(0, 51), nz, s)))
        print(row(*runs[-1]), flush=True)
    for text in args.long:
        seq_id, frames = parse_stretch(text)
        runs.append((f"synth {seq_id} {frames.start}:{frames.stop} seed {args.long_seed}",
                     synthetic(seq_id, frames, nz, args.long_seed)))
        print(row(*runs[-1]), flush=True)
    for label, r in runs if args.worst else ():
        worst = np.argsort(r.rot_err_deg)[::-1][:args.worst]
        print(f"worst frames of {label}: " + ", ".join(
            f"{r.frames[i]} ({r.rot_err_deg[i]:.2f} deg, {r.n_inliers[i]:.0f}/{r.n_matches[i]:.0f})"
            for i in worst))
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
