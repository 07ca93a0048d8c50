"""Speed, memory and trackability figures of the synthetic KITTI renderer (prints, never asserts).

Usage: PYTHONPATH=src python benchmarks/synth_speed.py [--frames N] [--skip-tracking] [--json FILE]

- rendering alone at 1241x376 (KITTI 00 calibration) along trajectory 00, nuisances none and default;
- the whole ``write_sequence`` (rendering + PNG writing threads), rendering in this process and in
  one renderer process a core (the default, what ``vodrnn synth`` does);
- PNG encoding of one rendered frame alone: the writer's parameters against level 1 alone
  (the earlier setting) and OpenCV's default (CPU ms, file size, decode ms);
- resident memory and live world chunks early and late in the 3.7 km trajectory 00;
- ORB cross-checked matches and essential-matrix rotation error on KITTI 07 (nuisances none/default).

Rates: frames/s of wall time, the CPU time per frame of all threads and renderer processes,
and the idle 2-core bound 2 / CPU time (on a shared machine the wall rate drops while the CPU time stays).
"""

from __future__ import annotations

import resource
import tempfile
import time

import cv2
import numpy as np

from _harness import Bench, positive_int, run

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import DEFAULT, NONE, StreetRenderer, load_kitti_trajectory, write_sequence
from vodrnn.datasets.synthetic.writer import PNG_PARAMS
from vodrnn.geometry import relative_poses, rotation_angle


#: The frame of trajectory 00 that the rendering rows start at.
FIRST_FRAME = 1000


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def cpu_time() -> float:
    """CPU time of this process (all threads) and of its reaped children, the renderer processes [s]."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def rate(n: int, wall: float, cpu: float) -> dict[str, float]:
    """Frames/s measured, the CPU time per frame of all threads and processes, and the idle 2-core bound."""
    return {"frames_s": n / wall, "cpu_ms_frame": 1000 * cpu / n, "idle_2core_frames_s": 2 * n / cpu}


def render_rate(poses, cal, size, nuisances, frames: range) -> dict[str, float]:
    with StreetRenderer(poses, cal, size, nuisances, seed=0) as street:
        street.frame(frames[0])  # warm up: shaders, first chunks
        t, c = time.perf_counter(), time.process_time()
        for k in frames:
            street.frame(k)
        return rate(len(frames), time.perf_counter() - t, time.process_time() - c)


def png_encoding(bench: Bench, image: np.ndarray, repeats: int = 20) -> None:
    """CPU time of encoding ``image``: the writer's PNG parameters, level 1 alone, OpenCV's default."""
    for label, params in (("writer", PNG_PARAMS), ("level 1 alone", [cv2.IMWRITE_PNG_COMPRESSION, 1]),
                          (f"opencv {cv2.__version__} default", [])):
        c = time.process_time()
        for _ in range(repeats):
            ok, buf = cv2.imencode(".png", image, params)
        encode = (time.process_time() - c) / repeats
        c = time.process_time()
        for _ in range(repeats):
            cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        decode = (time.process_time() - c) / repeats
        bench.record(f"png {label}", {"encode_cpu_ms": 1e3 * encode, "kb": len(buf) / 1024,
                                      "decode_cpu_ms": 1e3 * decode})


def trackability(bench: Bench, nuisances, label: str) -> None:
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
            bench.record(f"07 {label} {name}", {
                "orb_matches_min": min(counts), "orb_matches_median": int(np.median(counts)),
                "rotation_error_median_deg": float(np.median(errors)),
                "rotation_error_max_deg": float(max(errors)), "pairs": len(ks)})


def main() -> None:
    bench = Bench("synth_speed", __doc__)
    bench.parser.add_argument("--frames", type=positive_int, default=300,
                              help=f"frames of trajectory 00 to render and write, from frame {FIRST_FRAME} (default 300)")
    bench.parser.add_argument("--skip-tracking", action="store_true", help="leave out the ORB trackability rows")
    args = bench.parse()
    T = load_kitti_trajectory("00")
    if args.frames > len(T) - FIRST_FRAME:
        bench.parser.error(f"--frames: at most {len(T) - FIRST_FRAME} (trajectory 00 has {len(T)} frames, "
                           f"rendering starts at {FIRST_FRAME})")
    cal, size = kitti_camera("00")
    frames = range(FIRST_FRAME, FIRST_FRAME + args.frames)
    for label, nz in (("none", NONE), ("default", DEFAULT)):
        bench.record(f"render only {size[0]}x{size[1]} nuisances {label}", render_rate(T, cal, size, nz, frames))
    with tempfile.TemporaryDirectory() as tmp:
        for renderers in (0, None):  # in this process; one renderer process a core (the default)
            t, c = time.perf_counter(), cpu_time()
            write_sequence(tmp, "00", T, cal, size, DEFAULT, seed=0, frames=frames, renderers=renderers)
            label = "in this process" if renderers == 0 else "renderer processes (default)"
            bench.record(f"write_sequence with PNGs, nuisances default, {label} (with start-up)",
                         rate(len(frames), time.perf_counter() - t, cpu_time() - c))
        png_encoding(bench, cv2.imread(f"{tmp}/sequences/00/image_0/000000.png", cv2.IMREAD_UNCHANGED))
    with StreetRenderer(T, cal, size, DEFAULT, seed=0) as street:
        for start in (0, 2000, 4400):
            for k in range(start, start + 100):
                street.frame(k)
            bench.record(f"after frames {start}-{start + 99} of 00", {
                "s_m": float(street.path.frame_s[k]), "live_chunks": street.live_chunks, "rss_mb": rss_mb(),
                "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
    if not args.skip_tracking:
        trackability(bench, NONE, "none")
        trackability(bench, DEFAULT, "default")
    bench.finish()


if __name__ == "__main__":
    run(main)
