"""Speed (and accuracy) of the VO configurations beside the image-decoding floor.

Usage::

    PYTHONPATH=src python benchmarks/vo_speed.py [--dataset ROOT --seq NN] [--configs default fast ...]
        [--repeats 2] [--threads N] [--memory-frames 1000] [--json FILE]

A configuration is a preset name, optionally with ``+camera-height`` (the same preset with its
step lengths from the road: ``default default+camera-height`` gives the scale's extra cost
beside the plain VO in one run).

Defaults to the real KITTI snippet in ../shared (sequence 06, 51 frames).  First the
floor of any VO here: decoding the same PNGs with ``cv2.imread`` (grayscale), in
the same run.  Then, per configuration, the frame rate: the wall time of
``MonocularVO.run`` over the sequence, image decoding included (run() decodes the
next image in a background thread), the CPU time of the process per frame (all
threads; ``1000 / cpu_ms_frame`` is the rate one idle core would give, an estimate
that a shared machine does not spoil), the stage columns (means per frame, wall),
and accuracy (no alignment, both trajectories start at the ground-truth first pose;
the step lengths from the ground truth, or from the camera height in the
``PRESET+camera-height`` rows) when the sequence has ground truth: over all frames
(``rot_rmse_deg``, ``trans_rmse_m``) and from frame 12 on (``rot_rmse_12_51_deg``,
``trans_rmse_12_51_m`` on the snippet: the same run, started at the ground-truth pose
of frame 12; the snippet's ground truth of frames 0-11 is interpolated, see realism.py,
so only these columns compare the VO with measured poses).  ``--threads`` sets the
VO's OpenCV threads (default: the library's choice).  Then: matching of 2000
SIFT descriptors (ours against OpenCV's brute-force cross-check), and the resident
memory while streaming many frames (it must stay flat).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import cv2
import numpy as np
from _harness import SNIPPET, SNIPPET_MEASURED_FROM, Bench, non_negative_int, positive_int, run

from vodrnn.datasets.kitti import Sequence
from vodrnn.geometry import rebase, rotation_angle
from vodrnn.vo.config import PRESETS, VOConfig
from vodrnn.vo.matching import mutual_nearest
from vodrnn.vo.pipeline import STAGES, MonocularVO



def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def bench_decode(bench: Bench, seq: Sequence, repeats: int) -> float:
    """Decoding the sequence's PNGs (the floor): best wall and CPU ms per frame; returns the wall figure."""
    wall = cpu = np.inf
    paths = [str(p) for p in seq.image_paths]
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        for path in paths:
            cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    n = len(paths)
    bench.record("decode (cv2.imread, floor)", {"frames_s": n / wall, "ms_frame": 1e3 * wall / n,
                                                "cpu_ms_frame": 1e3 * cpu / n})
    return 1e3 * wall / n


def config(name: str) -> VOConfig:
    """The preset ``name``, or with ``PRESET+camera-height`` that preset with camera-height scale."""
    preset, _, scale = name.partition("+")
    return dataclasses.replace(PRESETS[preset], scale=scale) if scale else PRESETS[preset]


def config_name(text: str) -> str:
    """``--configs`` item: a preset name, optionally ``+camera-height`` (argparse type)."""
    preset, plus, scale = text.partition("+")
    if preset not in PRESETS or (plus and scale != "camera-height"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected PRESET or PRESET+camera-height, PRESET one of "
                                         f"{', '.join(PRESETS)}")
    return text


def rmse(est: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """Rotation RMSE [deg] and translation RMSE [m] of poses ``est`` (N, 4, 4) against ``gt`` (no alignment)."""
    ang = np.degrees(rotation_angle(np.swapaxes(gt[:, :3, :3], 1, 2) @ est[:, :3, :3]))
    pos = np.linalg.norm(gt[:, :3, 3] - est[:, :3, 3], axis=1)
    return float(np.sqrt(np.mean(ang ** 2))), float(np.sqrt(np.mean(pos ** 2)))


def bench_config(bench: Bench, seq: Sequence, name: str, repeats: int, threads: int | None,
                 decode_ms: float) -> None:
    wall = cpu = np.inf
    for _ in range(repeats):
        vo = MonocularVO(seq.calibration, config(name), threads=threads)
        t, c = time.perf_counter(), time.process_time()
        log = vo.run(seq)
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    n = len(seq)
    fig = {"frames_s": n / wall, "ms_frame": 1e3 * wall / n, "cpu_ms_frame": 1e3 * cpu / n,
           "one_core_frames_s": n / cpu, "ratio_to_decode": 1e3 * wall / n / decode_ms,
           **{f"{s}_ms": float(v) for s, v in zip(STAGES, log.time_ms.mean(axis=0))}}
    if seq.poses is not None:
        est, gt, a = log.trajectory(), seq.poses, SNIPPET_MEASURED_FROM
        fig.update(zip(("rot_rmse_deg", "trans_rmse_m"), rmse(est, gt)))
        if n > a + 1:  # the same run from the first measured pose on, started there (gt[a] @ est[a]^-1 est)
            fig.update(zip((f"rot_rmse_{a}_{n}_deg", f"trans_rmse_{a}_{n}_m"), rmse(gt[a] @ rebase(est[a:]), gt[a:])))
    fig.update(inliers=float(log.n_inliers.mean()), not_ok=int((~log.ok).sum()))
    bench.record(f"vo {name}", fig)


def bench_matching(bench: Bench, seq: Sequence) -> None:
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
        bench.record(f"match {len(da)}x{len(db)} SIFT {label}",
                     {"ms": 1e3 * (time.perf_counter() - t0) / 5, "matches": n})


def bench_memory(bench: Bench, seq: Sequence, frames: int) -> None:
    vo = MonocularVO(seq.calibration, PRESETS["default"])
    images = [seq.image(i) for i in range(len(seq))]
    marks = {}
    for k in range(frames):
        vo.step(images[k % len(images)] if (k // len(images)) % 2 == 0 else images[-1 - k % len(images)])
        if (k + 1) % max(frames // 5, 1) == 0:
            marks[f"rss_mb_after_{k + 1}"] = rss_mb()
    bench.record("memory while streaming frames", marks)


def main() -> None:
    bench = Bench("vo_speed", __doc__)
    p = bench.parser
    p.add_argument("--dataset", default=str(SNIPPET),
                   help="KITTI-layout folder (default: the shared snippet ../shared/kitti/real_snippet)")
    p.add_argument("--seq", default="06", help="sequence of --dataset (default 06)")
    p.add_argument("--configs", nargs="+", default=list(PRESETS), type=config_name, metavar="CONFIG",
                   help="VO presets to time, each optionally PRESET+camera-height (default: every preset)")
    p.add_argument("--repeats", type=positive_int, default=2,
                   help="runs per configuration and of the decoding floor (best is shown; default 2)")
    p.add_argument("--threads", type=non_negative_int, default=None, help="OpenCV threads of the VO (default: the library's)")
    p.add_argument("--memory-frames", type=positive_int, default=1000,
                   help="frames streamed into the default VO for the memory row (default 1000)")
    args = bench.parse()
    seq = Sequence(args.dataset, args.seq)
    print(f"{seq}: {seq.image_size[0]}x{seq.image_size[1]}, OpenCV {cv2.__version__}", flush=True)
    decode_ms = bench_decode(bench, seq, args.repeats)
    for name in args.configs:
        bench_config(bench, seq, name, args.repeats, args.threads, decode_ms)
    bench_matching(bench, seq)
    bench_memory(bench, seq, args.memory_frames)
    bench.finish()


if __name__ == "__main__":
    run(main)
