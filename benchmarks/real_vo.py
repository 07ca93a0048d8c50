"""Table I on a real VO's trajectories: every increment-only corrector, the paper split.

Usage (from the repository root)::

    PYTHONPATH=src python benchmarks/real_vo.py [--est DIR] [--gt DIR]
        [--correctors affine,drnn3,...] [--epochs 1500] [--json FILE]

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
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from _harness import SHARED, Bench, positive_int, run

from vodrnn.datasets.kitti import read_poses
from vodrnn.drnn.correctors import CORRECTORS, make_corrector
from vodrnn.evaluation.metrics import evaluate
from vodrnn.geometry import rebase
from vodrnn.splits import PAPER_SPLIT
from vodrnn.datasets.trajectory_files import read_sequence
from vodrnn.trajectories import correct_trajectory, integrate_steps, motion, training_set



def part_metrics(gt: np.ndarray, poses: np.ndarray) -> tuple[float, float]:
    m = evaluate(gt, poses).metrics
    return m["rmse_rot_deg"], m["rmse_trans_m"]


def main() -> None:
    bench = Bench("real_vo", __doc__)
    bench.parser.add_argument("--est", type=Path, default=SHARED / "reference" / "real_vo" / "mono_klt_junqiwu02")
    bench.parser.add_argument("--gt", type=Path, default=SHARED / "kitti" / "poses")
    bench.parser.add_argument("--correctors", default=",".join(CORRECTORS),
                              help="comma-separated registry names (default: all)")
    bench.parser.add_argument("--epochs", type=positive_int, default=1500, help="LM-BR epochs of the networks")
    args = bench.parse()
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
