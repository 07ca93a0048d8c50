"""The small harness every benchmark shares: a table on stdout, the same figures as JSON.

Usage in a script::

    from _harness import Bench

    bench = Bench("eval_speed", __doc__)
    bench.parser.add_argument("--frames", type=int, default=300)
    args = bench.parse()
    ...
    bench.record("read", {"align": "none", "ms": 12.3})   # one row: printed and kept
    bench.finish()                                         # writes --json FILE if given

The JSON file holds ``{"benchmark", "args", "machine", "rows"}``; ``machine`` has the load
average at the start and at the end of the run, the thread settings (BLAS pools as
threadpoolctl sees them, OpenCV's thread count), versions and the git commit, so that two
runs can be compared side by side and a figure measured on a busy machine is recognised.
It also has a probe of the host's speed at the start and at the end (:func:`host_probe`:
one-core matrix products and memory copies, a fraction of a second each): on a shared
virtual machine the host's speed can change with no load of our own, and two runs are
comparable only where their probes agree.  A benchmark stopped by SIGTERM unwinds as on
Ctrl-C (:func:`vodrnn.cli.interrupt_on_sigterm`), so that its worker processes stop with it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from vodrnn.cli import interrupt_on_sigterm

ROOT = Path(__file__).resolve().parents[1]


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _threads() -> dict[str, Any]:
    """BLAS/OpenMP pools (threadpoolctl) and OpenCV's thread count, where they are loaded."""
    info: dict[str, Any] = {"env": {k: v for k, v in os.environ.items()
                                    if k.endswith("_NUM_THREADS") or k.startswith("OPENBLAS_")}}
    try:
        from threadpoolctl import threadpool_info

        info["pools"] = [{k: p.get(k) for k in ("user_api", "internal_api", "num_threads", "version")}
                         for p in threadpool_info()]
    except ImportError:
        info["pools"] = None
    if "cv2" in sys.modules:
        info["opencv"] = sys.modules["cv2"].getNumThreads()
    return info


def host_probe() -> dict[str, float]:
    """One-core float64 matrix-product rate [GFLOP/s] and memory-copy rate [GB/s], best of 5 each."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    a, big = np.random.default_rng(0).random((400, 400)), np.ones(8_000_000)  # 64 MB: beyond the caches
    out = np.empty_like(big)
    gemm = copy = np.inf
    with threadpool_limits(1):
        a @ a
        for _ in range(5):
            t = time.perf_counter()
            a @ a
            gemm = min(gemm, time.perf_counter() - t)
            t = time.perf_counter()
            np.copyto(out, big)
            copy = min(copy, time.perf_counter() - t)
    return {"dgemm_gflop_s": round(2 * 400 ** 3 / gemm / 1e9, 1), "copy_gb_s": round(2 * big.nbytes / copy / 1e9, 2)}


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


class Bench:
    """Collects a benchmark's rows, prints each, and writes them with the machine's state."""

    def __init__(self, name: str, description: str | None = None) -> None:
        self.name = name
        self.parser = argparse.ArgumentParser(
            description=(description or name).strip().split("\n\n")[0],
            formatter_class=argparse.RawDescriptionHelpFormatter)
        self.parser.add_argument("--json", type=Path, metavar="FILE",
                                 help="also write the figures, load average and thread settings here")
        self.rows: list[dict[str, Any]] = []
        self.args: argparse.Namespace | None = None
        self._load_start = os.getloadavg()
        self._probe_start = host_probe()
        self._t0 = time.time()
        interrupt_on_sigterm()

    def parse(self, argv: list[str] | None = None) -> argparse.Namespace:
        """Parse the command line (the script's own options plus ``--json``)."""
        self.args = self.parser.parse_args(argv)
        return self.args

    def record(self, section: str, figures: dict[str, Any]) -> None:
        """Print one row ``section: key value ...`` and keep it for the JSON file."""
        self.rows.append({"section": section, **figures})
        print(f"{section}: " + "  ".join(f"{k} {_fmt(v)}" for k, v in figures.items()), flush=True)

    def machine(self) -> dict[str, Any]:
        """Load average (start, end), cores, thread settings, versions, commit."""
        import numpy

        return {"load_average_start": list(self._load_start), "load_average_end": list(os.getloadavg()),
                "host_probe_start": self._probe_start, "host_probe_end": host_probe(),
                "cpu_count": os.cpu_count(), "threads": _threads(), "python": platform.python_version(),
                "numpy": numpy.__version__, "platform": platform.platform(), "commit": _git_commit(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(self._t0)),
                "seconds": round(time.time() - self._t0, 2)}

    def finish(self) -> dict[str, Any]:
        """Print the load average; write the JSON file if ``--json`` was given; return the document."""
        doc = {"benchmark": self.name,
               "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(self.args or {}).items()},
               "machine": self.machine(), "rows": self.rows}
        m = doc["machine"]
        start, end = m["host_probe_start"], m["host_probe_end"]
        print(f"load average {m['load_average_start'][0]:.2f} at start, {m['load_average_end'][0]:.2f} "
              f"at end; {m['cpu_count']} cores; host probe {start['dgemm_gflop_s']:.0f} / "
              f"{end['dgemm_gflop_s']:.0f} GFLOP/s, {start['copy_gb_s']:.1f} / {end['copy_gb_s']:.1f} GB/s "
              f"(start / end); commit {m['commit']}", flush=True)
        path = getattr(self.args, "json", None)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(doc, indent=2, default=str) + "\n", encoding="utf-8")
        return doc
