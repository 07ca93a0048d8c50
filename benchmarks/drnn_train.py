"""DRNN benchmarks: LM-BR training speed beside its floor, inference speed, corrector accuracy.

Usage (from the repository root)::

    PYTHONPATH=src python benchmarks/drnn_train.py [--epochs 1500] [--threads default] [--repeats 10]
        [--accuracy-epochs 300] [--seeds 0] [--poses DIR] [--skip-speed] [--skip-accuracy] [--json FILE]

Speed: ``--epochs`` LM-BR epochs of the 11-30-3 DRNN on 10,000 samples in the
default environment (the trainer chooses its BLAS threads; ``--threads 1,2`` also
times other counts through ``vodrnn.threads.configure``), wall and CPU time.
Beside it, in the same run, the floor: the epoch's dominant products timed alone
(mean of ``--repeats`` calls, as the epoch time is a mean) on the trained weights, i.e.
the Jacobian factors (hidden layer and slopes) and the structured Gram and cross
products of the normal equations (``KronGram``, which builds the slopes' pair
products; the inputs' are built once a fit, as in training); the ratio epoch / floor says how much the rest of
the epoch (solves, trace, residual evaluations, assembly) costs.  For reference:
the same two matrix products on prebuilt operands, and the plain ``Z^T Z`` (syrk)
of the first-layer factors that the structured product replaces.  CPU times
(``time.process_time``; the fit is single-threaded) estimate the idle-machine
figures when the machine is shared.  Then batched inference frames/s.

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
import resource
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _harness import SHARED, Bench, positive_int, run

from vodrnn import threads
from vodrnn.datasets.kitti import read_poses
from vodrnn.drnn.correct import corrected_increments, part_pairs, part_trajectory
from vodrnn.drnn.correctors import make_corrector
from vodrnn.drnn.gram import KronGram, pair_products
from vodrnn.drnn.inputs import gt_increments, stack, training_rows
from vodrnn.drnn.model import DRNN, Network
from vodrnn.errors import InputError
from vodrnn.geometry import matrix_to_rotvec, relative_poses, rotation_angle
from vodrnn.splits import PAPER_SPLIT
from vodrnn.vo.log import FrameStatus, VOLog

FOCAL = 718.856  # px, KITTI 00-02 (enough for simulated pixel motions)
N_SAMPLES, HIDDEN = 10_000, 30


def training_data() -> tuple[np.ndarray, np.ndarray]:
    """10,000 synthetic samples (11 inputs, 3 targets)."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(N_SAMPLES, 11))
    Y = np.column_stack([1.016 * X[:, 0], X[:, 1] + 0.01, np.tanh(X[:, 2] + X[:, 3])])
    return X, Y + rng.normal(0, 0.05, Y.shape)


def mean_of(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Mean wall and CPU time [ms] of ``repeats`` calls (after one warm-up call).

    A mean, as the epoch time it is compared with is (a best-of would flatter the floor on a
    shared machine and inflate the ratio).
    """
    fn()
    time.sleep(0.2)  # let BLAS worker threads of earlier multi-threaded calls stop spinning (their CPU time)
    t, c = time.perf_counter(), time.process_time()
    for _ in range(repeats):
        fn()
    return 1e3 * (time.perf_counter() - t) / repeats, 1e3 * (time.process_time() - c) / repeats


def train(X: np.ndarray, Y: np.ndarray, epochs: int) -> tuple[DRNN, dict[str, float]]:
    """One fit in the current thread settings; the model and its timings."""
    t, c = time.perf_counter(), time.process_time()
    model = DRNN(hidden=HIDDEN, epochs=epochs, min_grad=0.0, seed=0).fit(X, Y)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    done = model.fit_info_["epochs"]
    return model, {"epochs": done, "wall_s": wall, "cpu_s": cpu, "ms_epoch": 1e3 * wall / done,
                   "cpu_ms_epoch": 1e3 * cpu / done, "s_per_1500": 1500 * wall / done,
                   "cpu_s_per_1500": 1500 * cpu / done, "gamma": model.fit_info_["gamma"],
                   "stop": model.fit_info_["message"],
                   "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def floor(model: DRNN, X: np.ndarray, repeats: int) -> dict[str, float]:
    """The epoch's dominant products on the trained weights, each timed alone (mean of ``repeats``) [ms]."""
    net: Network = model.network_
    w, Xn = model.weights_, model.x_scaler_.forward(X)
    W1, W2 = net.unpack(w)
    Xt = np.vstack([Xn.T, np.ones(len(Xn))])
    B = np.vstack([net.hidden_layer(w, Xn).T, np.ones(len(Xn))])  # [a; 1], as the normal equations pass it

    def factors() -> np.ndarray:
        return net._act_slope(net._act(W1 @ Xt))

    slope = factors()
    Q, P = pair_products(Xt), pair_products(slope)
    Z = (slope[:, None, :] * Xt[None, :, :]).reshape(-1, len(Xn))
    k, a = Z.shape[0], B.shape[0]
    fig: dict[str, float] = {}
    gram = KronGram(Xt)  # the inputs' pair products: built once a fit, as in training
    for name, fn in (("factors", factors), ("gram_cross", lambda: gram(slope, B)),
                     ("gemm_alone", lambda: (Q @ P.T, Z @ B.T)), ("syrk_ZtZ", lambda: Z @ Z.T)):
        fig[f"{name}_ms"], fig[f"{name}_cpu_ms"] = mean_of(fn, repeats)
    fig["floor_ms"] = fig["factors_ms"] + fig["gram_cross_ms"]
    fig["floor_cpu_ms"] = fig["factors_cpu_ms"] + fig["gram_cross_cpu_ms"]
    fig["gflop_epoch"] = 2 * len(Xn) * (Q.shape[0] * P.shape[0] + k * a) / 1e9
    fig["gemm_gflop_s"] = fig["gflop_epoch"] / fig["gemm_alone_ms"] * 1e3
    fig["syrk_gflop"] = len(Xn) * k * (k + 1) / 1e9
    return fig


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
    # Pixel motion: rotation shifts the image by about f * angle; translation adds a flow
    # that depends on the unknown scene depth (3 px per metre of travel, random), so the
    # mean flow is a much noisier rotation measurement than the VO itself.
    mean_u = -FOCAL * xi_gt[:, 1] + rng.normal(0, 3.0, m) * scale
    mean_v = FOCAL * xi_gt[:, 0] + (2.0 + rng.normal(0, 3.0, m)) * scale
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
    # "drnn_lm" is the paper's DRNN trained by plain LM: does Bayesian regularisation help?
    variants = {"affine": ("affine", {}), "drnn3": ("drnn3", {}), "drnn": ("drnn", {}),
                "drnn_lm": ("drnn", {"regularise": False}), "drnn_robust": ("drnn_robust", {}),
                "drnn_drift": ("drnn_drift", {})}
    for name in ("vo", *variants):
        t0 = time.perf_counter()
        corrector = None
        if name != "vo":
            kind, options = variants[name]
            corrector = make_corrector(kind, epochs=epochs, seed=seed, **options)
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
                         "fit_and_test_s": time.perf_counter() - t0}
    return results


def main() -> None:
    bench = Bench("drnn_train", __doc__)
    p = bench.parser
    p.add_argument("--epochs", type=positive_int, default=1500, help="LM-BR epochs of the speed part (default 1500)")
    p.add_argument("--threads", default="default",
                   help="BLAS thread counts to time, e.g. default,1,2 (default: the library's choice)")
    p.add_argument("--repeats", type=positive_int, default=10,
                   help="repetitions of each floor product (their mean is kept; default 10)")
    p.add_argument("--accuracy-epochs", type=positive_int, default=300,
                   help="training epochs of each corrector in the accuracy part (default 300)")
    p.add_argument("--seeds", default="0", help="noise realisations (seeds) for the accuracy part, e.g. 0,1,2 (default 0)")
    p.add_argument("--poses", type=Path,
                   default=SHARED / "kitti" / "poses",
                   help="KITTI ground-truth folder of the accuracy part (default: repo/../shared/kitti/poses)")
    p.add_argument("--skip-speed", action="store_true", help="leave out the training-speed, floor and inference rows")
    p.add_argument("--skip-accuracy", action="store_true", help="leave out the accuracy part (no --poses needed)")
    args = bench.parse()
    try:
        counts = [None if n == "default" else positive_int(n) for n in args.threads.split(",")]
        seeds = [int(s) for s in args.seeds.split(",")]
    except (ValueError, argparse.ArgumentTypeError) as exc:
        p.error(f"--threads {args.threads} / --seeds {args.seeds}: {exc}")
    if not args.skip_accuracy and not args.poses.is_dir():
        raise InputError(f"{args.poses}: no KITTI ground-truth folder for the accuracy part "
                         "(give --poses DIR or --skip-accuracy)")
    if not args.skip_speed:
        X, Y = training_data()
        library_default = threads.defaults()["blas"]
        for n in counts:
            threads.configure(blas=library_default if n is None else n)
            model, fig = train(X, Y, args.epochs)
            with threads.blas_threads():
                base = floor(model, X, args.repeats)
            fig.update(base)
            fig["ratio"] = fig["ms_epoch"] / base["floor_ms"]
            fig["cpu_ratio"] = fig["cpu_ms_epoch"] / base["floor_cpu_ms"]
            bench.record(f"train 11-{HIDDEN}-3 {N_SAMPLES} samples blas={threads.defaults()['blas']}", fig)
        bench.record("inference 11-30-3", {"M_frames_s": inference_rate() / 1e6})
    if not args.skip_accuracy:
        for seed in seeds:
            res = accuracy(args.poses, args.accuracy_epochs, seed)
            vo = res["vo"]
            for name, r in res.items():
                bench.record(f"accuracy seed={seed} epochs={args.accuracy_epochs} {name}", {
                    **r, "inc_vs_vo_percent": 100 * (r["increment_rmse_deg"] / vo["increment_rmse_deg"] - 1),
                    "rot_vs_vo_percent": 100 * (r["rotation_rmse_deg"] / vo["rotation_rmse_deg"] - 1)})
    bench.finish()


if __name__ == "__main__":
    run(main)
