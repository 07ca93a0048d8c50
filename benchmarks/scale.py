"""Monocular scale from the camera height against the ground-truth scale, per sequence.

Synthetic KITTI along the real trajectories (rendered on the fly, streamed into the VO)
and real KITTI snippets.  The VO runs once with ``scale = "camera-height"``; its
rotations and directions do not depend on the scale source, so the ground-truth-scale
trajectory is the same log integrated with the ground-truth step lengths.  Per sequence:

* ``path_ratio``: VO path length (sum of step lengths) / ground-truth path length;
* ``step_err_median_pct``, ``step_err_p90_pct``: per-pair |s / s_gt - 1| [%] on pairs
  where the ground truth moves at least 0.2 m (a standstill has no relative error: NaN where
  no pair moves);
* the same with ``_rendered`` and ``t_rel_cam_rendered_pct`` (synthetic): against the camera
  motion the frames were rendered from (:func:`~vodrnn.datasets.synthetic.trajectories.drivable_poses`:
  the ground truth without its GPS altitude glitches, e.g. 08 frames 0-100), which is what
  the images show;
* ``predicted_pct``: pairs whose step is the filter's prediction (no usable road);
* ``t_rel_gt_pct``, ``t_rel_cam_pct``: KITTI t_rel [%] with ground-truth and with
  camera-height scale (NaN on stretches shorter than 100 m);
* ``vo_ms``: the VO's own work a frame (detect + match + motion) and ``scale_ms`` the
  camera-height scale's extra work a frame (road tracking + fit + filter), same run.

    python benchmarks/scale.py [--seqs 00 ... 10] [--frames A:B | --length F] [--seed 0]
        [--nuisance default] [--height 1.65] [--real ROOT SEQ] [--no-real] [--no-synthetic]
        [--workers N] [--json FILE]

The whole of 00-10 is 23,201 frames (render ~30 ms + VO ~40 ms a frame on a free core): one
run gives both scale modes (62 min wall with ``--workers 2`` on a shared 2-core machine, load 4-9).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from _harness import SNIPPET, SNIPPET_MEASURED_FROM, Bench, positive_int, run, sequence_with_poses

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import load_kitti_trajectory, load_nuisances, render_sequence
from vodrnn.datasets.synthetic.trajectories import drivable_poses
from vodrnn.evaluation.metrics import evaluate
from vodrnn.geometry import integrate, rebase, relative_poses
from vodrnn.parallel import run_jobs
from vodrnn.vo.config import VOConfig
from vodrnn.vo.log import VOLog
from vodrnn.vo.pipeline import STAGES, MonocularVO
from vodrnn.vo.scale import ScaleSource

MIN_STEP_M = 0.2


def nan_mean(values: list[float]) -> float:
    """The mean of the values that are not NaN; NaN (without numpy's warning) where all are."""
    kept = [v for v in values if not np.isnan(v)]
    return float(np.mean(kept)) if kept else float("nan")


def step_figures(scale: np.ndarray, truth: np.ndarray, suffix: str = "") -> dict[str, float]:
    """Path ratio and per-pair step error [%] of step lengths ``scale`` against ``truth`` (N-1,) [m].

    The step errors are NaN where no pair moves ``MIN_STEP_M`` (a standstill), the path ratio
    where the ground truth does not move at all.
    """
    moving = truth >= MIN_STEP_M
    err = np.abs(scale[moving] / truth[moving] - 1.0)
    if not len(err):
        median = p90 = float("nan")
    else:
        median, p90 = 100 * float(np.median(err)), 100 * float(np.percentile(err, 90))
    return {f"path_ratio{suffix}": float(scale.sum() / truth.sum()) if truth.sum() > 0 else float("nan"),
            f"step_err_median{suffix}_pct": median, f"step_err_p90{suffix}_pct": p90}


def figures(log: VOLog, gt: np.ndarray, rendered: np.ndarray | None = None) -> dict[str, float]:
    """The benchmark's figures for one log and the ground truth (N, 4, 4) of its frames.

    ``rendered`` : (N, 4, 4) the poses the frames were rendered from (synthetic), or None.
    """
    gt_steps = np.linalg.norm(relative_poses(gt)[:, :3, 3], axis=1)
    cam = integrate(log.rotvec, log.direction, log.scale, gt[0])
    with_gt = integrate(log.rotvec, log.direction, gt_steps, gt[0])
    stage = {name: log.time_ms[:, i] for i, name in enumerate(STAGES)}
    row = {"frames": len(log.frames), "distance_m": float(gt_steps.sum()), **step_figures(log.scale, gt_steps),
           "predicted_pct": 100 * float(np.mean(log.scale_source == ScaleSource.PREDICTED)),
           "t_rel_gt_pct": evaluate(gt, with_gt).metrics["t_rel_percent"],
           "t_rel_cam_pct": evaluate(gt, cam).metrics["t_rel_percent"]}
    if rendered is not None:
        row.update(step_figures(log.scale, np.linalg.norm(relative_poses(rendered)[:, :3, 3], axis=1), "_rendered"))
        row["t_rel_cam_rendered_pct"] = evaluate(rendered, cam).metrics["t_rel_percent"]
    return {**row, "vo_ms": float(np.mean(stage["detect"] + stage["match"] + stage["motion"])),
            "scale_ms": float(np.mean(stage["scale"])), "load": os.getloadavg()[0]}


def synthetic_job(job: tuple, report) -> dict[str, float]:
    """Render a stretch of one synthetic sequence, run the camera-height VO on it, return the figures."""
    seq, start, stop, seed, nuisance, vo_dict = job
    poses = load_kitti_trajectory(seq)
    calibration, size = kitti_camera(seq)
    frames = range(start, stop)
    images = (image for image, _ in render_sequence(poses, calibration, size, load_nuisances(nuisance),
                                                      seed, frames=frames))
    vo = MonocularVO(calibration, VOConfig.from_dict(vo_dict))
    log = vo.run_stream(images, frames, seq, {"synthetic": seq}, progress=report)
    return figures(log, rebase(poses[start:stop]), rebase(drivable_poses(poses)[start:stop]))


def main() -> None:
    bench = Bench("scale", __doc__)
    p = bench.parser
    p.add_argument("--seqs", nargs="+", default=[f"{i:02d}" for i in range(11)],
                   help="synthetic sequences: shipped KITTI trajectories (default 00 ... 10)")
    p.add_argument("--frames", metavar="A:B", help="frames A to B-1 of every sequence (default: --length)")
    p.add_argument("--length", type=float, default=1.0,
                   help="fraction of each sequence (from its start), without --frames (default 1.0)")
    p.add_argument("--seed", type=int, default=0, help="world seed of the synthetic frames (default 0)")
    p.add_argument("--nuisance", default="default", help="default (the default), none or a TOML file")
    p.add_argument("--height", type=float, default=1.65, help="camera height [m] (default 1.65)")
    p.add_argument("--real", nargs=2, metavar=("ROOT", "SEQ"),
                   default=[str(SNIPPET), "06"],
                   help="real KITTI-layout folder and sequence (default: the shared snippet 06)")
    p.add_argument("--no-real", action="store_true", help="leave out the real sequence")
    p.add_argument("--no-synthetic", action="store_true", help="leave out the synthetic sequences")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="processes for the synthetic sequences (default 1: in this process)")
    args = bench.parse()
    frames = None
    if args.frames:
        try:
            frames = tuple(int(x) for x in args.frames.split(":"))
        except ValueError:
            frames = ()
        if len(frames) != 2 or not 0 <= frames[0] < frames[1] - 1:
            p.error(f"--frames {args.frames}: expected A:B with 0 <= A < B - 1")
    real = None if args.no_real else sequence_with_poses(*args.real, what=f"--real {' '.join(args.real)}")
    vo = VOConfig(scale="camera-height", camera_height=args.height)
    rows = {}
    if not args.no_synthetic:
        jobs = {}
        for seq in args.seqs:
            n = len(load_kitti_trajectory(seq))
            if frames:
                a, b = frames
            else:
                a, b = 0, int(round(args.length * n))
            jobs[seq] = (seq, a, min(b, n), args.seed, args.nuisance, vo.to_dict())
        for seq, row in run_jobs(synthetic_job, jobs, args.workers).items():
            rows[seq] = row
            bench.record(f"synthetic {seq} {jobs[seq][1]}:{jobs[seq][2]}", row)
        if rows:
            mean = {k: nan_mean([r[k] for r in rows.values()])
                    for k in ("path_ratio", "step_err_median_pct", "step_err_p90_pct", "predicted_pct",
                              "t_rel_gt_pct", "t_rel_cam_pct", "path_ratio_rendered", "step_err_median_rendered_pct",
                              "t_rel_cam_rendered_pct", "vo_ms", "scale_ms")}
            bench.record("synthetic mean", {"frames": sum(r["frames"] for r in rows.values()), **mean})
    if real is not None:
        root, seq = args.real
        log = MonocularVO(real.calibration, vo).run(real)
        bench.record(f"real {seq} ({root})", figures(log, real.poses))
        start = SNIPPET_MEASURED_FROM  # KITTI 06's first ground-truth poses are interpolated
        if len(real) > start + 1:
            tail = MonocularVO(real.calibration, vo).run(real, frames=range(start, len(real)))
            bench.record(f"real {seq} frames {start}:{len(real)}", figures(tail, real.poses[start:]))
    bench.finish()


if __name__ == "__main__":
    run(main)
