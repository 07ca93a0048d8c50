"""Realism of synthetic KITTI: the default VO's per-frame errors on real frames against synthetic ones.

Usage::

    PYTHONPATH=src python benchmarks/realism.py [--real ROOT:SEQ:A:B ...] [--seeds 0 1 2]
        [--nuisances default] [--long SEQ:A:B ...] [--long-seed 0] [--progress] [--worst N]
        [--logs RUN/logs] [--json FILE]

Comparisons (``--real``, default the shared snippet ``../shared/kitti/real_snippet`` 06
frames 12-50): the VO runs on the real frames A..B-1 of a KITTI-layout dataset (ROOT holds
``sequences/SEQ`` and ``poses/SEQ.txt``), and on synthetic frames rendered along the same
frames of the shipped trajectory SEQ, one row per world seed, with the real figure, the
synthetic one and their ratio (bias: the difference) side by side.  Long stretches
(``--long``, synthetic only) give the distribution of the per-frame error: frames above
0.1, 0.2, 0.5 and 1 deg, and the worst frames, per stretch and over all of them (the
paper split is 00, 02, 04-10 whole, e.g. in 501-frame stretches ``00:0:501 00:500:1001``
...).  ``--logs DIR`` scores VO logs already made on streamed synthetic frames instead
(``DIR/NN.npz`` of whole sequences or stretches, e.g. ``benchmarks/synthetic_kitti.py``'s
``OUT/seed_N/logs`` or the demo's ``logs``, for world seed ``--long-seed``; they must come
from the default VO, with the nuisances of ``--nuisances``: a log made otherwise is refused), so that one run of the
paper split gives both the headline tables and this distribution.  Synthetic frames are
streamed (``render_sequence``), nothing is written.  The VO is
the default ``MonocularVO`` with the nominal calibration (for synthetic frames: the one
``vodrnn synth`` would write to calib.txt, not the true rendering camera); the synthetic
ground truth is the one the stream yields (with the GPS/IMU noise of the nuisances).

Figures (per pair (k-1, k), k = A+1..B-1):

- med, p90, max: angle of ``R_gt_rel^T R_vo_rel`` [deg], as the norm of its rotation vector.
  (Not the devkit's ``acos((trace - 1) / 2)``: KITTI's poses files hold 7 significant
  digits, so a real ground-truth rotation is orthonormal only to ~1e-7, and near zero the
  trace formula turns that into up to ~0.03 deg of error that is not the VO's: on the
  shared 06 frames 12-50 it made the real median 0.022 deg instead of 0.015.  The
  streamed synthetic poses are exact, so the trace formula compared unlike with unlike.);
- yaw, pitch, roll: mean signed error, components of the rotation vector of
  ``R_gt_rel^T R_vo_rel`` about the camera y (down), x (right) and z (forward) axes
  [deg/frame]; sd_*: their standard deviations [deg];
- fast, match, inl, motion: FAST corners at the VO's threshold, matches, inliers / matches,
  median over frames of the matches' median displacement [px];
- rot_rmse, tr_rmse: the trajectory integrated with ground-truth scale from the
  ground-truth first pose, against ground truth (no alignment) [deg, m].

Targets of issue 11 (flagged in the ``targets`` column of each comparison): median and p90
within a factor 1.3 of real, max within a factor 2, each axis's bias within 0.005 deg/frame.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from _harness import SNIPPET, SNIPPET_MEASURED_FROM, Bench, positive_int, run
from numpy.typing import NDArray

from vodrnn.datasets.kitti import Calibration, Sequence, kitti_camera
from vodrnn.datasets.synthetic import load_kitti_trajectory, load_nuisances, render_sequence
from vodrnn.errors import InputError
from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses, rotation_angle, rotvec_to_matrix
from vodrnn.run.sources import SyntheticSource
from vodrnn.vo.log import VOLog
from vodrnn.vo.pipeline import MonocularVO

#: The shared comparison starts where the snippet's ground truth is measured, not interpolated.
DEFAULT_REAL = f"{SNIPPET}:06:{SNIPPET_MEASURED_FROM}:51"
AXES = {"yaw": 1, "pitch": 0, "roll": 2}     # camera axis of each angle
THRESHOLDS_DEG = (0.1, 0.2, 0.5, 1.0)


@dataclass
class Run:
    """Per-pair measurements of one VO run against ground truth."""

    rot_err_deg: NDArray[np.float64]     # (M,)
    signed_err_deg: NDArray[np.float64]  # (M, 3) rotation vector of R_gt^T R_vo, camera axes x, y, z
    n_corners: NDArray[np.float64]
    n_matches: NDArray[np.float64]
    n_inliers: NDArray[np.float64]
    motion_px: NDArray[np.float64]
    rot_rmse_deg: float
    trans_rmse_m: float
    frames: NDArray[np.int64]            # frame index k of each pair

    def figures(self) -> dict[str, float]:
        e, s = self.rot_err_deg, self.signed_err_deg
        out = {"med": float(np.median(e)), "p90": float(np.percentile(e, 90)), "max": float(e.max())}
        out |= {name: float(s[:, ax].mean()) for name, ax in AXES.items()}
        out |= {f"sd_{name}": float(s[:, ax].std()) for name, ax in AXES.items()}
        out |= {"fast": float(self.n_corners.mean()), "match": float(self.n_matches.mean()),
                "inl": float(np.sum(self.n_inliers) / max(np.sum(self.n_matches), 1)),
                "motion": float(np.median(self.motion_px)), "rot_rmse": self.rot_rmse_deg,
                "tr_rmse": self.trans_rmse_m}
        return out


def run_vo(images: Iterable[NDArray[np.uint8]], poses: NDArray[np.float64] | list[NDArray[np.float64]],
           calibration: Calibration, first_frame: int) -> Run:
    """Run the default VO over ``images`` and measure it against ``poses`` (N, 4, 4) T_wc.

    ``poses`` may be a list that the image iterator fills as it goes (a rendered stream).
    """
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
    poses = np.asarray(poses)
    rel = relative_poses(poses)
    R_vo = rotvec_to_matrix(np.array([r.rotvec for r in results]))
    err = np.swapaxes(rel[:, :3, :3], 1, 2) @ R_vo
    est = integrate(R_vo, np.array([r.direction for r in results]),
                    np.linalg.norm(rel[:, :3, 3], axis=1), poses[0])
    ang = np.degrees(rotation_angle(np.swapaxes(poses[:, :3, :3], 1, 2) @ est[:, :3, :3]))
    pos = np.linalg.norm(poses[:, :3, 3] - est[:, :3, 3], axis=1)
    signed = np.degrees(matrix_to_rotvec(err))
    return Run(rot_err_deg=np.linalg.norm(signed, axis=1), signed_err_deg=signed,
               n_corners=np.array(corners[-len(results):], float),
               n_matches=np.array([r.n_matches for r in results], float),
               n_inliers=np.array([r.n_inliers for r in results], float),
               motion_px=np.array(motions[-len(results):]),
               rot_rmse_deg=float(np.sqrt(np.mean(ang ** 2))), trans_rmse_m=float(np.sqrt(np.mean(pos ** 2))),
               frames=first_frame + 1 + np.arange(len(results)))


def real(root: Path, seq_id: str, frames: range) -> Run:
    seq = Sequence(root, seq_id)
    if seq.poses is None:
        raise SystemExit(f"{root}/poses/{seq_id}.txt: ground truth not found")
    return run_vo((seq.image(i) for i in frames), seq.poses[frames.start:frames.stop], seq.calibration,
                  frames.start)


def progress_log(label: str, every: int = 250):
    """A ``progress(done, total)`` callback that logs to stderr every ``every`` frames (long runs)."""
    t0 = time.time()

    def progress(done: int, total: int) -> None:
        if done % every == 0 or done == total:
            print(f"[{time.strftime('%H:%M:%S')}] {label}: {done}/{total} frames, {time.time() - t0:.0f} s, "
                  f"load {os.getloadavg()[0]:.1f}", file=sys.stderr, flush=True)
    return progress


def synthetic(seq: str, frames: range, nuisances, seed: int, progress=None) -> Run:
    """The VO on synthetic frames rendered along ``frames`` of the shipped trajectory ``seq`` (streamed)."""
    cal, size = kitti_camera(seq)
    poses: list[NDArray[np.float64]] = []

    def images():
        for image, pose in render_sequence(load_kitti_trajectory(seq), cal, size, nuisances, seed=seed,
                                           frames=frames, progress=progress):
            poses.append(pose)
            yield image

    return run_vo(images(), poses, cal, frames.start)


def compare(real_fig: dict[str, float], synth_fig: dict[str, float]) -> dict[str, object]:
    """Real, synthetic and ratio (bias: difference) of each figure, and the issue-11 target flags."""
    out: dict[str, object] = {}
    for key in ("med", "p90", "max"):
        out |= {f"{key}_real": real_fig[key], f"{key}_syn": synth_fig[key],
                f"{key}_ratio": synth_fig[key] / max(real_fig[key], 1e-12)}
    for key in AXES:
        out |= {f"{key}_real": real_fig[key], f"{key}_syn": synth_fig[key],
                f"{key}_diff": synth_fig[key] - real_fig[key]}
    missed = [k for k in ("med", "p90") if not 1 / 1.3 <= out[f"{k}_ratio"] <= 1.3]
    missed += ["max"] if not 0.5 <= out["max_ratio"] <= 2.0 else []
    missed += [k for k in AXES if abs(out[f"{k}_diff"]) > 0.005]
    out["targets"] = "met" if not missed else "missed:" + ",".join(missed)
    return out


def distribution(r: Run) -> dict[str, object]:
    """Counts of frames above each threshold, and the worst frame."""
    e = r.rot_err_deg
    out: dict[str, object] = {"frames": len(e)}
    out |= {f"above_{t:g}": int(np.sum(e > t)) for t in THRESHOLDS_DEG}
    worst = int(np.argmax(e))
    out |= {"worst_deg": float(e[worst]), "worst_frame": int(r.frames[worst])}
    return out


def log_errors(path: Path, nuisances, seed: int) -> list[tuple[float, int]]:
    """(error [deg], KITTI frame k) of every pair (k-1, k) of a VO log of synthetic frames: a whole
    sequence, or a stretch of one (the demo's), scored against the ground truth of that stretch."""
    log = VOLog.load(path)
    source = log.header.get("source")
    if not (isinstance(source, dict) and source.get("kind") == "synthetic"):
        raise InputError(f"{path}: not a log of streamed synthetic frames (--logs scores those)")
    if source.get("seed") != seed:
        raise InputError(f"{path}: a log of world seed {source.get('seed')}, scored against seed {seed}: "
                         f"give --long-seed {source.get('seed')}")
    if source.get("nuisances") != nuisances.to_dict():
        raise InputError(f"{path}: its frames were rendered with other nuisances than --nuisances gives")
    trajectory = source.get("trajectory", path.stem)
    stretch = range(*source.get("stretch", [0, len(load_kitti_trajectory(trajectory))]))
    gt = SyntheticSource({trajectory: stretch}, seed, nuisances).ground_truth(trajectory)
    rel = relative_poses(gt[log.frames])
    err = np.swapaxes(rel[:, :3, :3], 1, 2) @ rotvec_to_matrix(log.rotvec)
    return list(zip(np.degrees(np.linalg.norm(matrix_to_rotvec(err), axis=1)).tolist(),
                    (stretch.start + log.frames[1:]).tolist()))


def parse_stretch(text: str) -> tuple[str, range]:
    """``SEQ:A:B`` -> (SEQ, frames A..B-1)."""
    try:
        seq, a, b = text.split(":")
        frames = range(int(a), int(b))
    except ValueError:
        raise InputError(f"{text!r}: expected SEQ:A:B with frame numbers A < B (e.g. 06:12:51)") from None
    if len(frames) < 2:
        raise InputError(f"{text!r}: frames {a}..{b} hold fewer than two frames")
    return seq, frames


def parse_real(text: str) -> tuple[Path, str, range]:
    """``ROOT:SEQ:A:B`` -> (ROOT, SEQ, frames A..B-1), ROOT a KITTI-layout folder that exists."""
    parts = text.rsplit(":", 3)
    if len(parts) != 4:
        raise InputError(f"{text!r}: expected ROOT:SEQ:A:B (a KITTI-layout folder, a sequence, frames A..B-1)")
    seq, frames = parse_stretch(":".join(parts[1:]))
    if not Path(parts[0]).is_dir():
        raise InputError(f"{parts[0]}: not found (the real KITTI-layout folder of --real {text})")
    return Path(parts[0]), seq, frames


def worst_list(r: Run, n: int) -> str:
    return ", ".join(f"{r.frames[i]} ({r.rot_err_deg[i]:.2f} deg, {r.n_inliers[i]:.0f}/{r.n_matches[i]:.0f})"
                     for i in np.argsort(r.rot_err_deg)[::-1][:n])


def main() -> None:
    bench = Bench("realism", __doc__)
    p = bench.parser
    p.add_argument("--real", nargs="*", default=[DEFAULT_REAL], metavar="ROOT:SEQ:A:B",
                   help="real KITTI-layout stretches to compare with (default: the shared snippet 06 12:51)")
    p.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2],
                   help="world seeds of the comparisons (default 0 1 2)")
    p.add_argument("--nuisances", default="default", help="default (the default), none or a TOML file")
    p.add_argument("--long", nargs="*", default=[], metavar="SEQ:A:B",
                   help="synthetic-only stretches of shipped trajectory SEQ, frames A..B-1: the distribution "
                        "of the per-frame rotation error [deg] (default: none)")
    p.add_argument("--long-seed", type=int, default=0, help="world seed of --long and --logs (default 0)")
    p.add_argument("--progress", action="store_true", help="log the progress of long stretches to stderr")
    p.add_argument("--worst", type=positive_int, default=5,
                   help="list the N worst frames of each synthetic run (default 5), as frame (error, inliers/matches)")
    p.add_argument("--logs", type=Path, help="score the VO logs NN.npz of streamed synthetic frames here (whole "
                                             "sequences or stretches, e.g. an experiment's OUT/logs; default: none)")
    args = bench.parse()
    nz = load_nuisances(args.nuisances)
    stretches = [parse_real(text) for text in args.real], [parse_stretch(text) for text in args.long]
    logs = sorted(args.logs.glob("*.npz")) if args.logs and args.logs.is_dir() else []
    if args.logs and not logs:
        raise InputError(f"{args.logs}: no VO logs NN.npz here (--logs)")
    t0 = time.process_time()
    for root, seq_id, frames in stretches[0]:
        real_fig = real(root, seq_id, frames).figures()
        bench.record(f"real {seq_id} {frames.start}:{frames.stop}", real_fig)
        for seed in args.seeds:
            synth = synthetic(seq_id, frames, nz, seed)
            bench.record(f"synth {seq_id} {frames.start}:{frames.stop} seed {seed}", synth.figures())
            bench.record(f"compare {seq_id} {frames.start}:{frames.stop} seed {seed}", compare(real_fig, synth.figures()))
            bench.record(f"worst synth {seq_id} {frames.start}:{frames.stop} seed {seed}",
                         {"frames": worst_list(synth, args.worst)})
    errors: list[tuple[float, str]] = []  # (error [deg], "SEQ/frame") of every long-stretch pair
    for seq_id, frames in stretches[1]:
        label = f"{seq_id} {frames.start}:{frames.stop}"
        synth = synthetic(seq_id, frames, nz, args.long_seed, progress_log(label) if args.progress else None)
        fig = synth.figures()
        bench.record(f"long {seq_id} {frames.start}:{frames.stop} seed {args.long_seed}",
                     {**distribution(synth), **{k: fig[k] for k in ("med", "p90", "max", *AXES)}})
        bench.record(f"worst long {seq_id} {frames.start}:{frames.stop} seed {args.long_seed}",
                     {"frames": worst_list(synth, args.worst)})
        errors += [(float(e), f"{seq_id}/{k}") for e, k in zip(synth.rot_err_deg, synth.frames)]
    for path in logs:
        trajectory = VOLog.load(path).header["source"].get("trajectory", path.stem)
        errors += [(float(e), f"{trajectory}/{k}") for e, k in log_errors(path, nz, args.long_seed)]
    if len(args.long) > 1 or args.logs:
        e = np.array([x for x, _ in errors])
        bench.record(f"long total seed {args.long_seed}",
                     {"frames": len(e), **{f"above_{t:g}": int(np.sum(e > t)) for t in THRESHOLDS_DEG}})
        worst = sorted(errors)[::-1][:args.worst]
        bench.record(f"worst long total seed {args.long_seed}",
                     {"frames": ", ".join(f"{name} ({x:.2f} deg)" for x, name in worst)})
    bench.record("cpu", {"seconds": time.process_time() - t0})
    bench.finish()


if __name__ == "__main__":
    run(main)
