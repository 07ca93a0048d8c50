"""Table I on a real VO's trajectories: every increment-only corrector, the paper split.

Usage (from the repository root)::

    PYTHONPATH=src python benchmarks/real_vo.py [--est DIR] [--gt DIR]
        [--correctors affine,drnn3,...] [--epochs 1500] [--bounds] [--bound-window 500] [--json FILE]

Each corrector is trained on the trajectories' training parts of the paper split
(:func:`vodrnn.trajectories.training_set`, folds = training parts for its
leave-one-sequence-out validation) and corrects every sequence of the test parts from its
first frame, as ``vodrnn correct --est`` and ``vodrnn experiment --trajectories`` do (so a
causal corrector's context has run through the frames before the part); each test part
then starts at the ground-truth pose of its first frame
(:func:`vodrnn.trajectories.correct_trajectory`).
Rows: per test part the rotation RMSE [deg] and translation RMSE [m] of the VO and of
the corrected trajectory and their reductions; per corrector the mean reductions, the
parts better, the fit time, the time to correct the whole of sequence 00 and the
validation figures of ``fit_info_``.  Correctors that need feature moments are skipped.

``--bounds`` (instead of the correctors): what a map of the increments could reach at best,
with the integrated orientation itself as the objective (the RMSE of
:func:`vodrnn.drnn.drift.integrated_rmse`, minimised by Powell's method).  Per test part, fitted
on that part's own ground truth (not a corrector: a bound): a constant bias added to the
increments, and an affine map ``xi = A xi_vo + b``; and the affine map fitted on the training
parts (over windows of ``--bound-window`` frames, half overlapping) and applied to the test
parts, which says whether what the training sequences teach carries over.  Frames where the VO
did not update keep their increment throughout.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from _harness import SHARED, Bench, positive_int, run

from scipy.optimize import minimize

from vodrnn.datasets.kitti import read_poses
from vodrnn.datasets.trajectory_files import read_sequence
from vodrnn.drnn.correctors import CORRECTORS, make_corrector
from vodrnn.drnn.drift import integrated_rmse
from vodrnn.drnn.inputs import gt_increments
from vodrnn.evaluation.metrics import evaluate
from vodrnn.geometry import rebase
from vodrnn.splits import PAPER_SPLIT
from vodrnn.trajectories import correct_trajectory, integrate_steps, motion, training_set



def part_metrics(gt: np.ndarray, poses: np.ndarray) -> tuple[float, float]:
    m = evaluate(gt, poses).metrics
    return m["rmse_rot_deg"], m["rmse_trans_m"]


def _stretch(est_dir: Path, gt_dir: Path, part) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """VO increments, ground-truth increments and the VO's updated frames (M,) of one part."""
    gt = read_poses(gt_dir / f"{part.sequence}.txt")
    first, stop = part.frame_range(len(gt))
    rotvec, _, ok = motion(read_sequence(est_dir, part.sequence).covering(first, stop))
    return rotvec, gt_increments(gt[first:stop]), ok


def _mapped(coef: np.ndarray, xi: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """``A xi + b`` on the updated frames, coef = [A (3x3, row-major), b (3)]."""
    out = xi.copy()
    out[ok] = xi[ok] @ coef[:9].reshape(3, 3) + coef[9:]
    return out


def _fit(loss, x0: np.ndarray) -> np.ndarray:
    return minimize(loss, x0, method="Powell", options={"maxiter": 40_000, "xtol": 1e-7, "ftol": 1e-10}).x


def bounds(bench: Bench, est_dir: Path, gt_dir: Path, window: int) -> None:
    """Rows of ``--bounds`` (module docstring): integrated rotation RMSE [deg] and reductions [%]."""
    identity = np.r_[np.eye(3).ravel(), np.zeros(3)]
    train = [_stretch(est_dir, gt_dir, p) for p in PAPER_SPLIT.train]

    def windowed(coef: np.ndarray) -> float:  # mean square over windows of every training part
        total, frames = 0.0, 0
        for xi, y, ok in train:
            for s in range(0, max(len(xi) - window // 4, 1), window // 2):
                rows = slice(s, min(s + window, len(xi)))
                n = rows.stop - rows.start
                total += n * integrated_rmse(_mapped(coef, xi[rows], ok[rows]), y[rows]) ** 2
                frames += n
        return total / frames

    t0 = time.perf_counter()
    learnt = _fit(windowed, identity)
    fit_s = time.perf_counter() - t0
    found: dict[str, list[float]] = {"bias_own": [], "affine_own": [], "affine_trained": []}
    for part in PAPER_SPLIT.test:
        xi, y, ok = _stretch(est_dir, gt_dir, part)
        vo = integrated_rmse(xi, y)
        fits = {"bias_own": _fit(lambda b: integrated_rmse(_mapped(np.r_[np.eye(3).ravel(), b], xi, ok), y),
                                 np.zeros(3)),
                "affine_own": _fit(lambda c: integrated_rmse(_mapped(c, xi, ok), y), identity),
                "affine_trained": learnt}
        row = {"vo_deg": np.degrees(vo)}
        for name, coef in fits.items():
            coef = coef if len(coef) == 12 else np.r_[np.eye(3).ravel(), coef]
            after = integrated_rmse(_mapped(coef, xi, ok), y)
            found[name].append(100 * (1 - after / vo))
            row.update({f"{name}_deg": np.degrees(after), f"{name}_reduction_percent": found[name][-1]})
        bench.record(f"bounds {part.sequence}", row)
    bench.record("bounds mean", {**{f"{k}_reduction_percent": float(np.mean(v)) for k, v in found.items()},
                                 **{f"{k}_parts_better": int(np.sum(np.array(v) > 0)) for k, v in found.items()},
                                 "window": window, "fit_s": fit_s})


def main() -> None:
    bench = Bench("real_vo", __doc__)
    bench.parser.add_argument("--est", type=Path, default=SHARED / "reference" / "real_vo" / "mono_klt_junqiwu02",
                              help="folder of the VO's trajectories NN.txt "
                                   "(default: ../shared/reference/real_vo/mono_klt_junqiwu02)")
    bench.parser.add_argument("--gt", type=Path, default=SHARED / "kitti" / "poses",
                              help="KITTI ground-truth folder NN.txt (default: ../shared/kitti/poses)")
    bench.parser.add_argument("--correctors", default=",".join(CORRECTORS),
                              help="comma-separated registry names (default: all)")
    bench.parser.add_argument("--epochs", type=positive_int, default=1500,
                              help="LM-BR epochs of the networks (default 1500)")
    bench.parser.add_argument("--bounds", action="store_true", help="the objective's bounds, not the correctors")
    bench.parser.add_argument("--bound-window", type=positive_int, default=500,
                              help="window of the training parts' fit of --bounds, half overlapping [frames] (default 500)")
    args = bench.parse()
    if args.bounds:
        bounds(bench, args.est, args.gt, args.bound_window)
        bench.finish()
        return
    unknown = [n for n in args.correctors.split(",") if n not in CORRECTORS]
    if unknown:
        bench.parser.error(f"--correctors: unknown {', '.join(map(repr, unknown))}; choose from {', '.join(CORRECTORS)}")
    data = training_set(args.est, args.gt, PAPER_SPLIT)
    tests = []
    for part in PAPER_SPLIT.test:
        gt = read_poses(args.gt / f"{part.sequence}.txt")
        first, stop = part.frame_range(len(gt))
        est = read_sequence(args.est, part.sequence).covering(0, stop)
        rotvec, steps, _ = motion(est[first:])
        tests.append((part.sequence, gt[first:stop], est, first, part_metrics(
            gt[first:stop], integrate_steps(rotvec, steps, gt[first]))))
    full_00 = read_sequence(args.est, "00").poses
    for name in args.correctors.split(","):
        corrector = make_corrector(name, epochs=args.epochs)
        if corrector.needs_moments:
            print(f"{name}: skipped (needs the VO's feature-motion moments, which trajectories lack)")
            continue
        t0 = time.perf_counter()
        corrector.fit(data.X, data.Y, groups=data.groups, folds=data.folds)
        fit_s = time.perf_counter() - t0
        rot, trans = [], []
        for seq, gt, est, first, (r0, t_vo) in tests:
            r1, t1 = part_metrics(gt, gt[0] @ rebase(correct_trajectory(est, corrector)[first:]))
            rot.append(1 - r1 / r0)
            trans.append(1 - t1 / t_vo)
            bench.record(f"{name} {seq}", {"rot_vo_deg": r0, "rot_deg": r1, "rot_reduction_percent": 100 * rot[-1],
                                           "trans_vo_m": t_vo, "trans_m": t1,
                                           "trans_reduction_percent": 100 * trans[-1]})
        t1 = time.perf_counter()
        correct_trajectory(full_00, corrector)
        correct_ms = 1000 * (time.perf_counter() - t1)
        info = corrector.fit_info_
        bench.record(f"{name} mean", {
            "rot_reduction_percent": 100 * float(np.mean(rot)), "rot_parts_better": int(np.sum(np.array(rot) > 0)),
            "trans_reduction_percent": 100 * float(np.mean(trans)),
            "trans_parts_better": int(np.sum(np.array(trans) > 0)), "parts": len(rot),
            "fit_s": fit_s, "correct_00_ms": correct_ms, "load": os.getloadavg()[0],
            "shrink": info.get("shrink", 1.0), "epochs": info.get("epochs"), "samples": len(data)})
        validation = info.get("validation")
        for row in validation if isinstance(validation, list) else [{"table": validation}] if validation else []:
            table = row.get("fold_reductions", row.get("table"))
            bench.record(f"{name} LOSO", {"folds": " ".join(p.sequence for p in PAPER_SPLIT.train),
                **{k: v for k, v in row.items() if k not in ("fold_reductions", "table")},
                **{f"{what}_s{s}_percent": 100 * value for (s, v), score in zip(table.items(), table["score"])
                   if s != "score" for what, value in (("score", score), ("mean", np.mean(v)), ("min", np.min(v)))}})
    bench.finish()


if __name__ == "__main__":
    run(main)
