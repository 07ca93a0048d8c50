"""The small harness every benchmark shares: a table on stdout, the same figures as JSON.

Usage in a script::

    from _harness import Bench

    def main() -> None:
        bench = Bench("eval_speed", __doc__)
        bench.parser.add_argument("--frames", type=positive_int, default=300)
        args = bench.parse()
        ...
        bench.record("read", {"align": "none", "ms": 12.3})   # one row: printed and kept
        bench.finish()                                         # writes --json FILE if given

    if __name__ == "__main__":
        run(main)   # bad input (an InputError): one line on stderr, exit status 2

The JSON file holds ``{"benchmark", "args", "machine", "rows"}``; ``machine`` has the load
average at the start and at the end of the run, the thread settings (the library's defaults,
:func:`vodrnn.threads.defaults`, which its kernels use; and the process-wide BLAS pools as
threadpoolctl sees them and OpenCV's thread count at the end), versions and the git commit
(with ``dirty`` when the tree has uncommitted changes) and ``measured_is_checkout``: whether
the vodrnn measured is this checkout's ``src/vodrnn`` (a line says so at the start where it is
not), so that two runs can be compared side by side and a figure measured on a busy machine
is recognised.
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

from collections.abc import Callable

from vodrnn import threads
from vodrnn.cli import interrupt_on_sigterm
from vodrnn.datasets.kitti import Sequence
from vodrnn.errors import InputError
from vodrnn.fileio import check_writable, write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
#: The project's shared data: ``repo/../shared`` (a worktree at work/wt/NAME finds it one level further up).
SHARED = next((p / "shared" for p in (ROOT, *ROOT.parents[:2]) if (p / "shared").is_dir()), ROOT.parent / "shared")


#: The real KITTI snippet of ../shared (sequence 06, frames 0-50).
SNIPPET = SHARED / "kitti" / "real_snippet"
#: Its first measured ground-truth pose: the first 12 relative rotations of 06 are identical
#: (-0.039 deg yaw each: the pose at the start is interpolated, not measured), so the figures
#: that compare the VO with that ground truth (also) start at this frame.
SNIPPET_MEASURED_FROM = 12


def _int_at_least(text: str, low: int) -> int:
    """``text`` as an integer >= ``low``, else an :class:`argparse.ArgumentTypeError` saying why."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"{value} is not >= {low}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _int_at_least(text, 0)


def existing(path: Path, what: str) -> Path:
    """``path`` if it exists, else an :class:`InputError` naming it and ``what`` it should hold."""
    if not path.exists():
        raise InputError(f"{path}: not found ({what})")
    return path


def sequence_with_poses(root: str | Path, seq: str, what: str) -> Sequence:
    """The KITTI-layout sequence ``root/sequences/seq`` with its ground truth ``root/poses/seq.txt``.

    Parameters
    ----------
    root, seq : the dataset root and the sequence name.
    what : the option it comes from, for the message (e.g. ``"--real"``).

    Returns
    -------
    Sequence
        Its folder, images and poses checked (images are read later, lazily).

    Raises
    ------
    InputError
        One line naming the missing folder or poses file.
    """
    sequence = Sequence(root, seq)
    if sequence.poses is None:
        raise InputError(f"{Path(root) / 'poses' / f'{seq}.txt'}: not found (the ground truth of {what})")
    return sequence


def run(main: Callable[[], None]) -> None:
    """Run a benchmark's ``main``; bad input (an :class:`InputError`) ends it with one line, status 2."""
    try:
        main()
    except InputError as exc:
        print(f"{Path(sys.argv[0]).name}: error: {exc}", file=sys.stderr)
        sys.exit(2)


def measured_vodrnn() -> tuple[Path, bool]:
    """Where the vodrnn being measured was imported from, and whether it is this checkout's code:
    its ``src/vodrnn``, or a copy of the same files (an install of it); without ``PYTHONPATH=src``
    an editable install of another checkout may be measured."""
    import vodrnn
    from vodrnn.provenance import source_digest

    path, own = Path(vodrnn.__file__).parent, ROOT / "src" / "vodrnn"
    return path, path.resolve() == own.resolve() or (own.is_dir() and source_digest() == source_digest(own))


def _git_commit() -> str | None:
    """The short commit of the checkout, with ``-dirty`` when it has uncommitted changes."""
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=True)
        status = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return (commit + ("-dirty" if status.stdout.strip() else "")) or None


def _threads() -> dict[str, Any]:
    """The library's default thread counts, and the process-wide BLAS/OpenMP pools (threadpoolctl)
    and OpenCV's thread count as they are at the end of the run (outside the library's kernels)."""
    info: dict[str, Any] = {"vodrnn_defaults": threads.defaults(),
                            "env": {k: v for k, v in os.environ.items()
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
        warm = time.perf_counter() + 0.2  # the first products of a process run slower (clock, caches)
        while time.perf_counter() < warm:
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
                                 help="also write the figures, load average and thread settings here (default: none)")
        self.rows: list[dict[str, Any]] = []
        self.args: argparse.Namespace | None = None
        interrupt_on_sigterm()

    def parse(self, argv: list[str] | None = None) -> argparse.Namespace:
        """Parse the command line (the script's own options plus ``--json``, checked writable now),
        note where the vodrnn measured is not this checkout's, then take the machine's state at
        the start (so that ``--help`` costs no probe)."""
        self.args = self.parser.parse_args(argv)
        if self.args.json is not None:
            try:
                check_writable(self.args.json, label="--json")
            except InputError as exc:
                self.parser.error(str(exc))
        path, is_checkout = measured_vodrnn()
        if not is_checkout:
            print(f"note: measuring vodrnn at {path}, not this checkout's {ROOT / 'src'}; "
                  f"run with PYTHONPATH={ROOT / 'src'}", flush=True)
        self._load_start = os.getloadavg()
        self._probe_start = host_probe()
        self._t0 = time.time()
        return self.args

    def record(self, section: str, figures: dict[str, Any]) -> None:
        """Print one row ``section: key value ...`` and keep it for the JSON file."""
        self.rows.append({"section": section, **figures})
        print(f"{section}: " + "  ".join(f"{k} {_fmt(v)}" for k, v in figures.items()), flush=True)

    def machine(self) -> dict[str, Any]:
        """Load average (start, end), cores, thread settings, versions, the scripts' commit and the
        vodrnn measured (its version, source digest and commit, where it was imported from and
        whether that is this checkout's src: PYTHONPATH may point at another checkout than the
        scripts', or its absence leave an editable install elsewhere)."""
        import cv2
        import numpy

        from vodrnn.provenance import describe

        path, is_checkout = measured_vodrnn()
        return {"vodrnn": describe(), "vodrnn_path": str(path), "measured_is_checkout": is_checkout,
                "load_average_start": list(self._load_start), "load_average_end": list(os.getloadavg()),
                "host_probe_start": self._probe_start, "host_probe_end": host_probe(),
                "cpu_count": os.cpu_count(), "threads": _threads(), "python": platform.python_version(),
                "numpy": numpy.__version__, "opencv": cv2.__version__, "platform": platform.platform(),
                "commit": _git_commit(),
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
              f"(start / end); commit {m['commit']}; measured {m['vodrnn']}", flush=True)
        path = getattr(self.args, "json", None)
        if path is not None:
            write_json_atomic(path, json.loads(json.dumps(doc, default=str)))  # NaN -> null
        return doc
