"""Render a small experiment report from synthetic results and screenshot it in headless Chromium.

No VO runs: the test parts are stretches of the shipped KITTI ground truth, the "VO" is that
ground truth with a rotation gain (a drift), and the correctors are smaller gains or noisy
increments (whose errors cancel when integrated).  The correctors carry the registry's names,
so the labels are the real ones.  Look at the PNGs it writes:

    python benchmarks/report_screenshot.py [--out /tmp/report_shot] [--split paper|demo] [--height 6000]

Writes OUT/seed_N/ (results.json, report.md, index.html, figures/) for seeds 0 1 2, the
report over the seeds in OUT/ (mean and spread), the screenshots OUT/seed_0.png and
OUT/spread.png (whole pages), and prints the time taken with the load average.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from vodrnn.datasets.synthetic.trajectories import load_kitti_trajectory
from vodrnn.evaluation.report import PartResult, format_table, write_report
from vodrnn.evaluation.spread import format_aggregate, write_aggregate_report
from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses
from vodrnn.splits import PAPER_SPLIT, split_table

CHROMIUM = "/usr/bin/chromium"
#: Test parts: sequence, first dataset frame, frame count.
PARTS = (("00", 3570, 180), ("07", 270, 180), ("09", 870, 180), ("10", 680, 120))


def _estimate(gt: np.ndarray, gain: float, noise_rad: float, rng: np.random.Generator) -> np.ndarray:
    """GT directions and lengths, rotation increments times ``gain`` plus Gaussian noise [rad]."""
    rel = relative_poses(gt)
    xi = gain * matrix_to_rotvec(rel[:, :3, :3]) + rng.normal(0.0, noise_rad, (len(rel), 3))
    d = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    return integrate(xi, d, np.linalg.norm(rel[:, :3, 3], axis=1), gt[0])


def synthetic_parts(seed: int = 0) -> list[PartResult]:
    """Four parts with the VO and six correctors (one of them drawing its gain from cancelling errors)."""
    rng = np.random.default_rng(seed)
    # name -> (gain, noise [rad]); the VO's drift is a 3 % rotation gain plus a little noise
    models = {"vo": (1.03, 2e-4), "drnn": (1.0, 1.5e-3), "drnn_robust": (1.01, 3e-4), "drnn3": (1.02, 2e-4),
              "drnn_drift": (1.005, 3e-4), "affine": (1.015, 2e-4), "affine_robust": (1.012, 2e-4)}
    parts = []
    for seq, first, n in PARTS:
        gt = load_kitti_trajectory(seq)[first: first + n]  # world = KITTI's, as in an experiment
        trajectories = {name: _estimate(gt, gain, noise, rng) for name, (gain, noise) in models.items()}
        parts.append(PartResult(seq, np.arange(first, first + n), gt, trajectories,
                                source=f"synthetic, rendered along KITTI {seq}"))
    return parts


def screenshot(html: Path, png: Path, width: int = 1400, height: int = 6000) -> None:
    """Full-page screenshot of ``html`` with headless Chromium."""
    profile = tempfile.mkdtemp(prefix="chromium_profile_")
    try:
        subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                        "--no-first-run", "--disable-background-networking", "--disable-component-update",
                        "--disable-sync", f"--user-data-dir={profile}", "--hide-scrollbars",
                        f"--screenshot={png}", f"--window-size={width},{height}", html.as_uri()],
                       check=True, capture_output=True, timeout=120)
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("/tmp/report_shot"),
                    help="folder of the reports and screenshots (default /tmp/report_shot)")
    ap.add_argument("--split", default="paper", help="split in the configuration ('paper': the paper's "
                                                     "parts, whose Table I is shown beside ours; default paper)")
    ap.add_argument("--height", type=int, default=6000, help="height of the screenshot seed_0.png [px] (default 6000)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    split = split_table(PAPER_SPLIT) if args.split == "paper" else {"name": args.split}
    config = {"name": "screenshot", "split": split, "vo": {"detector": "klt"},
              "scale_source": "ground truth (paper protocol)", "version": "test"}
    runs, links = {}, {}
    for seed in (0, 1, 2):
        links[f"seed {seed}"] = f"seed_{seed}/index.html"
        runs[f"seed {seed}"] = write_report(
            args.out / f"seed_{seed}", synthetic_parts(seed), training={}, config=config,
            title=f"vodrnn report screenshot (synthetic results, seed {seed})",
            notes=[f"Dataset {args.out.resolve() / 'dataset'}."],
            skipped={"drnn_moments": "needs feature moments, which trajectories lack"})
    agg = write_aggregate_report(args.out, runs, links=links)
    t1 = time.perf_counter()
    screenshot(args.out / "seed_0" / "index.html", args.out / "seed_0.png", height=args.height)
    screenshot(args.out / "index.html", args.out / "spread.png", height=2500)
    t2 = time.perf_counter()
    print(format_table(runs["seed 0"]))
    print(format_aggregate(agg))
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"reports in {t1 - t0:.1f} s, screenshots in {t2 - t1:.1f} s (load average {load}): "
          f"{args.out / 'seed_0.png'}, {args.out / 'spread.png'}")


if __name__ == "__main__":
    main()
