"""DRNN benchmarks: LM-BR training speed, inference speed, and corrector accuracy on simulated VO.

Usage (from the repository root)::

    PYTHONPATH=src python benchmarks/drnn_train.py [--threads 1,2] [--epochs 1500]
        [--accuracy-epochs 300] [--seeds 0] [--poses DIR] [--skip-speed] [--skip-accuracy]

Speed: 1500 LM-BR epochs of the 11-30-3 DRNN on 10,000 samples, once per BLAS
thread count (each in a fresh process, since OpenBLAS reads OPENBLAS_NUM_THREADS at
start); prints s/epoch, the flops the structured normal equations actually do,
the naive J^T J floor (30,000 x 453 residual Jacobian, syrk: n P^2 flops) and peak
memory.  Then batched inference frames/s.

Accuracy: a simulated VO on the real KITTI ground truth (shared/kitti/poses): the
rotation increments get a gain of 1.016, a pitch offset of 1e-4 rad, noise whose
standard deviation grows with the speed (a scene-dependent term), 2 % outliers,
and a small error that depends on the feature-motion moments (so that the
11-input network has something to find).  Each corrector is trained on the
paper split's training parts and evaluated on its test parts: the per-frame
increment error and the integrated rotation RMSE (both trajectories start at the
ground-truth pose of the test part's first frame), against the plain VO.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from vodrnn.datasets.kitti import read_poses
from vodrnn.drnn.correct import corrected_increments, part_pairs, part_trajectory
from vodrnn.drnn.correctors import make_corrector
from vodrnn.drnn.inputs import gt_increments, stack, training_rows
from vodrnn.drnn.model import DRNN
from vodrnn.geometry import matrix_to_rotvec, relative_poses, rotation_angle
from vodrnn.splits import PAPER_SPLIT
from vodrnn.vo.log import FrameStatus, VOLog

FOCAL = 718.856  # px, KITTI 00-02 (enough for simulated pixel motions)
N_SAMPLES, HIDDEN = 10_000, 30


def speed_run(epochs: int) -> dict[str, float]:
    """Train once on 10,000 synthetic samples; the figures as a dict (run in a child process)."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(N_SAMPLES, 11))
    Y = np.column_stack([1.016 * X[:, 0], X[:, 1] + 0.01, np.tanh(X[:, 2] + X[:, 3])])
    Y += rng.normal(0, 0.05, Y.shape)
    t0 = time.perf_counter()
    model = DRNN(hidden=HIDDEN, epochs=epochs, min_grad=0.0, seed=0).fit(X, Y)
    seconds = time.perf_counter() - t0
    done = model.fit_info_["epochs"]
    k, a = HIDDEN * 12, HIDDEN + 1 + 3
    flops = N_SAMPLES * k * (k + 1) + 2 * N_SAMPLES * k * a  # Z^T Z (syrk) + Z^T [A, E]
    floor = 3 * N_SAMPLES * model.weights_.size ** 2  # naive J^T J (syrk) on the 30,000 x 453 Jacobian
    return {"epochs": done, "seconds": seconds, "s_per_epoch": seconds / done,
            "gflop_epoch": flops / 1e9, "floor_gflop_epoch": floor / 1e9,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "gamma": model.fit_info_["gamma"]}


def inference_rate() -> float:
    """Frames per second of DRNN.predict on a batch of 10^6 frames (best of 3)."""
    rng = np.random.default_rng(1)
    X, Y = rng.normal(size=(500, 11)), rng.normal(size=(500, 3))
    model = DRNN(epochs=1).fit(X, Y)
    batch = rng.normal(size=(1_000_000, 11))
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        model.predict(batch)
        best = min(best, time.perf_counter() - t0)
    return len(batch) / best


def simulated_log(gt: np.ndarray, sequence: str, rng: np.random.Generator) -> VOLog:
    """A VO log along ground-truth poses (N, 4, 4) with the errors of the module docstring."""
    rel = relative_poses(gt)
    xi_gt = matrix_to_rotvec(rel[:, :3, :3])
    t = rel[:, :3, 3]
    scale = np.linalg.norm(t, axis=1)
    direction = np.einsum("kji,kj->ki", rel[:, :3, :3], t) / np.maximum(scale, 1e-9)[:, None]
    m = len(rel)
    # Pixel motion: rotation shifts the image by about f * angle; forward motion spreads it.
    mean_u = -FOCAL * xi_gt[:, 1] + rng.normal(0, 0.5, m)
    mean_v = FOCAL * xi_gt[:, 0] + 2.0 * scale + rng.normal(0, 0.5, m)
    var_u = (8.0 * scale) ** 2 * rng.lognormal(0, 0.3, m)
    var_v = (4.0 * scale) ** 2 * rng.lognormal(0, 0.3, m)
    skew_u, skew_v = rng.standard_t(3, m), rng.standard_t(3, m)  # heavy tails
    rms_u, rms_v = np.sqrt(mean_u ** 2 + var_u), np.sqrt(mean_v ** 2 + var_v)
    moments = np.column_stack([mean_u, mean_v, var_u, var_v, skew_u, skew_v, rms_u, rms_v])
    sigma = 5e-4 * (1.0 + scale)  # [rad]: faster driving, blurrier features
    noise = rng.normal(0, 1, (m, 3)) * sigma[:, None]
    outliers = rng.random(m) < 0.02
    noise[outliers] *= 10.0
    scene = np.column_stack([np.zeros(m), 2e-4 * np.tanh(skew_u), np.zeros(m)])  # moment-borne
    xi_vo = 1.016 * xi_gt + np.array([1e-4, 0.0, 0.0]) + scene + noise
    n = np.full(m, 800)
    return VOLog(header={"sequence": sequence, "source": "simulated", "start_pose": gt[0].tolist(),
                         "stages": []},
                 frames=np.arange(m + 1), rotvec=xi_vo, direction=direction, scale=scale,
                 moments=moments, n_keypoints=n, n_matches=n, n_inliers=n,
                 status=np.full(m, FrameStatus.OK))


def rotation_rmse_deg(est: np.ndarray, gt: np.ndarray) -> float:
    """RMSE [deg] of the orientation error angle of poses est vs gt (N, 4, 4)."""
    err = rotation_angle(np.swapaxes(gt[:, :3, :3], 1, 2) @ est[:, :3, :3])
    return float(np.degrees(np.sqrt(np.mean(err ** 2))))


def accuracy(poses_dir: Path, epochs: int, seed: int) -> dict[str, dict[str, float]]:
    """Per corrector (and the plain VO): held-out increment RMSE [deg] and rotation RMSE [deg]."""
    rng = np.random.default_rng(seed)
    seqs = sorted({p.sequence for p in PAPER_SPLIT.train + PAPER_SPLIT.test})
    gts = {s: read_poses(poses_dir / f"{s}.txt") for s in seqs}
    logs = {s: simulated_log(gts[s], s, rng) for s in seqs}
    train = stack([training_rows(logs[p.sequence], gts[p.sequence],
                                 p.pair_mask(logs[p.sequence].frames, len(gts[p.sequence])))
                   for p in PAPER_SPLIT.train])
    results: dict[str, dict[str, float]] = {}
    for name in ("vo", "affine", "drnn3", "drnn", "drnn_robust", "drnn_drift"):
        t0 = time.perf_counter()
        corrector = None
        if name != "vo":
            corrector = make_corrector(name, epochs=epochs, seed=seed)
            corrector.fit(train.X, train.Y, groups=train.groups)
        inc_err, rot = [], []
        for part in PAPER_SPLIT.test:
            log, gt = logs[part.sequence], gts[part.sequence]
            pairs = part_pairs(log, part, len(gt))
            xi = log.rotvec if corrector is None else corrected_increments(log, corrector)
            inc_err.append(np.degrees(xi[pairs] - gt_increments(gt)[pairs]))
            first = pairs.start
            poses = part_trajectory(log, pairs, gt[first], xi)
            rot.append(rotation_rmse_deg(poses, gt[first:first + len(poses)]))
        results[name] = {"increment_rmse_deg": float(np.sqrt(np.mean(np.concatenate(inc_err) ** 2))),
                         "rotation_rmse_deg": float(np.mean(rot)),
                         **{f"rot_{p.sequence}": r for p, r in zip(PAPER_SPLIT.test, rot)},
                         "train_s": time.perf_counter() - t0}
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", default="1,2", help="OpenBLAS thread counts to time")
    parser.add_argument("--epochs", type=int, default=1500)
    parser.add_argument("--accuracy-epochs", type=int, default=300)
    parser.add_argument("--seeds", default="0", help="noise realisations for the accuracy part")
    parser.add_argument("--poses", type=Path,
                        default=Path(__file__).resolve().parents[2] / "shared" / "kitti" / "poses",
                        help="KITTI ground-truth folder (default: repo/../shared/kitti/poses)")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--skip-accuracy", action="store_true")
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(speed_run(args.child)))
        return
    if not args.skip_speed:
        print(f"training: {args.epochs} LM-BR epochs, 11-{HIDDEN}-3, {N_SAMPLES} samples")
        for n in args.threads.split(","):
            env = {**os.environ, "OPENBLAS_NUM_THREADS": n}
            out = subprocess.run([sys.executable, __file__, "--child", str(args.epochs)], env=env,
                                 check=True, capture_output=True, text=True).stdout
            r = json.loads(out.strip().splitlines()[-1])
            print(f"  OPENBLAS_NUM_THREADS={n}: {r['seconds']:.1f} s ({r['s_per_epoch'] * 1e3:.1f} ms/epoch), "
                  f"{r['gflop_epoch']:.2f} GFLOP/epoch done = {r['gflop_epoch'] / r['s_per_epoch']:.1f} GFLOP/s; "
                  f"naive J^T J floor {r['floor_gflop_epoch']:.2f} GFLOP/epoch -> "
                  f"{r['floor_gflop_epoch'] / r['s_per_epoch']:.1f} GFLOP/s equivalent; "
                  f"peak RSS {r['peak_rss_mb']:.0f} MB; gamma {r['gamma']:.0f}")
        print(f"inference: {inference_rate() / 1e6:.2f} M frames/s (batch of 10^6, 11-30-3)")
    if args.skip_accuracy:
        return
    if not args.poses.is_dir():
        print(f"accuracy: skipped, no KITTI ground truth at {args.poses}")
        return
    for seed in (int(s) for s in args.seeds.split(",")):
        res = accuracy(args.poses, args.accuracy_epochs, seed)
        vo = res["vo"]
        print(f"accuracy (seed {seed}, {args.accuracy_epochs} epochs), paper split test parts:")
        print("  corrector    inc RMSE [deg]  vs VO   rot RMSE [deg]  vs VO   train [s]   per-seq rot RMSE")
        for name, r in res.items():
            seq = " ".join(f"{r[k]:.2f}" for k in r if k.startswith("rot_"))
            print(f"  {name:12s} {r['increment_rmse_deg']:.5f}      {100 * (r['increment_rmse_deg'] / vo['increment_rmse_deg'] - 1):+6.1f}%"
                  f"  {r['rotation_rmse_deg']:8.3f}     {100 * (r['rotation_rmse_deg'] / vo['rotation_rmse_deg'] - 1):+6.1f}%"
                  f"  {r['train_s']:8.1f}   {seq}")


if __name__ == "__main__":
    main()
