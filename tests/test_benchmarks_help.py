"""Every option of every script in benchmarks/ has a help text that states its default (or is a flag)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import vodrnn

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))

# Runs ``SCRIPT --help`` as ``python SCRIPT`` would, and writes the parser's options (with their help
# texts expanded as argparse prints them) to OUT as JSON, beside the ordinary help on stdout.
CAPTURE = """
import argparse, json, os, runpy, sys
script, out = sys.argv[1:3]
print_help = argparse.ArgumentParser.print_help

def dump(self, file=None):
    print_help(self, file)
    fmt = self._get_formatter()
    options = [{"flags": a.option_strings or [a.dest], "help": fmt._expand_help(a) if a.help else None,
                "flag": a.nargs == 0, "required": a.required, "default": a.default}
               for a in self._actions if not isinstance(a, argparse._HelpAction) and a.help != argparse.SUPPRESS]
    with open(out, "w") as fh:
        json.dump(options, fh, default=str)

argparse.ArgumentParser.print_help = dump
sys.argv = [script, "--help"]
sys.path.insert(0, os.path.dirname(script))
runpy.run_path(script, run_name="__main__")
"""


def literals(default: object) -> list[str] | None:
    """How a help text writes ``default``, where it is a plain value; None where words describe it
    (None, a path, a long or empty list)."""
    if isinstance(default, bool) or default is None:
        return None
    if isinstance(default, (int, float)):
        return [str(default), f"{default:g}"]
    if isinstance(default, str):
        return [default] if re.fullmatch(r"[\w.-]+", default) else None
    if isinstance(default, list) and 0 < len(default) <= 5:
        forms = [literals(x) for x in default]
        return None if None in forms else [" ".join(f[0] for f in forms)]
    return None


def test_benchmarks_are_found() -> None:
    assert len(SCRIPTS) >= 10, SCRIPTS


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_every_benchmark_option_has_help_stating_its_default(script: Path, tmp_path: Path) -> None:
    out = tmp_path / "options.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(vodrnn.__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", CAPTURE, str(script), str(out)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    options = json.loads(out.read_text())
    assert options, f"{script.name}: no options found"
    bad = []
    for opt in options:
        name, text = "/".join(opt["flags"]), " ".join((opt["help"] or "").split())
        assert opt["flags"][0] in proc.stdout
        if not text:
            bad.append(f"{name}: no help text")
        elif opt["flag"] or opt["required"]:
            continue
        elif "default" not in text:
            bad.append(f"{name}: the help does not state the default ({opt['default']!r}): {text!r}")
        elif (forms := literals(opt["default"])) and not any(
                re.search(rf"(?<![\w.]){re.escape(f)}(?![\w.])", text[text.index("default"):]) for f in forms):
            bad.append(f"{name}: the help does not state the default {opt['default']!r}: {text!r}")
    assert not bad, f"{script.name}:\n" + "\n".join(bad)


def run_benchmark(script: str, *args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """``python benchmarks/SCRIPT ARGS...`` with this checkout's vodrnn first on the path."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(vodrnn.__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(BENCHMARKS / script), *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def assert_refused(proc: subprocess.CompletedProcess, *words: str) -> None:
    """Exit 2 with one error line naming ``words``, no traceback, and no row printed (no work done)."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "error:" in lines[-1], proc.stderr
    assert all(w in lines[-1] for w in words), lines[-1]
    assert ": " not in proc.stdout, proc.stdout  # a row is "section: key value ..."


def renderer_or_skip() -> None:
    """Skip, saying why, where the synthetic frames cannot be rendered (no EGL)."""
    from vodrnn.datasets.synthetic import RendererUnavailableError, require_renderer

    try:
        require_renderer()
    except RendererUnavailableError as exc:
        pytest.skip(f"needs the synthetic renderer: {exc}")


def test_scale_checks_real_folder_before_the_synthetic_part(tmp_path: Path) -> None:
    proc = run_benchmark("scale.py", "--seqs", "07", "--frames", "0:3", "--real", str(tmp_path / "none"), "06")
    assert_refused(proc, str(tmp_path / "none"))


def test_scale_checks_real_poses_before_the_synthetic_part(tmp_path: Path, kitti_snippet: Path) -> None:
    (tmp_path / "sequences").mkdir()
    (tmp_path / "sequences" / "06").symlink_to(kitti_snippet / "sequences" / "06")
    proc = run_benchmark("scale.py", "--seqs", "07", "--frames", "0:3", "--real", str(tmp_path), "06")
    assert_refused(proc, str(tmp_path / "poses" / "06.txt"))


def test_scale_standstill_gives_nan_step_errors_without_warnings() -> None:
    renderer_or_skip()
    proc = run_benchmark("scale.py", "--seqs", "07", "--frames", "0:3", "--no-real")  # 07 starts standing
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    assert "step_err_median_pct nan" in proc.stdout, proc.stdout


def test_vo_speed_refuses_negative_threads_before_any_work(tmp_path: Path) -> None:
    proc = run_benchmark("vo_speed.py", "--threads", "-3", "--dataset", str(tmp_path / "none"))
    assert_refused(proc, "--threads", "-3")


class Rows:
    """A stand-in for the harness's Bench that keeps the recorded rows (no probe, no signal handler)."""

    def __init__(self) -> None:
        self.rows: dict[str, dict] = {}

    def record(self, section: str, figures: dict) -> None:
        self.rows[section] = figures


def test_vo_speed_scores_the_snippet_also_from_its_first_measured_pose(
        real_snippet: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    import vo_speed
    from vodrnn.datasets.kitti import Sequence

    rows = Rows()
    vo_speed.bench_config(rows, Sequence(real_snippet, "06"), "fast", 1, None, 1.0)
    fig = rows.rows["vo fast"]
    assert {"rot_rmse_deg", "trans_rmse_m", "rot_rmse_12_51_deg", "trans_rmse_12_51_m"} <= fig.keys()
    assert fig["rot_rmse_12_51_deg"] < fig["rot_rmse_deg"]  # frames 0-11: interpolated ground truth


def test_synth_speed_refuses_frames_beyond_trajectory_00_before_any_work() -> None:
    proc = run_benchmark("synth_speed.py", "--frames", "3542", "--skip-tracking")
    assert_refused(proc, "--frames", "at most 3541")


def test_harness_tells_whether_the_vodrnn_measured_is_this_checkouts(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    import _harness

    checkout = BENCHMARKS.parent / "src" / "vodrnn"
    monkeypatch.setattr(vodrnn, "__file__", str(checkout / "__init__.py"))
    assert _harness.measured_vodrnn() == (checkout, True)
    monkeypatch.setattr(vodrnn, "__file__", "/elsewhere/src/vodrnn/__init__.py")
    # an install of the checkout's files elsewhere (CI's venv) is its code
    assert _harness.measured_vodrnn() == (Path("/elsewhere/src/vodrnn"), True)
    from vodrnn import provenance

    monkeypatch.setattr(provenance, "source_digest", lambda package=None: "mine" if package else "other")
    assert _harness.measured_vodrnn() == (Path("/elsewhere/src/vodrnn"), False)  # other code


NOTE_RUN = """
import sys
import vodrnn
import vodrnn.provenance
vodrnn.__file__ = "/elsewhere/src/vodrnn/__init__.py"
vodrnn.provenance.source_digest = lambda package=None: "mine" if package else "other"  # other code there
sys.path.insert(0, sys.argv[1])
from _harness import Bench
bench = Bench("note")
bench.parse(["--json", sys.argv[2]])
bench.finish()
"""


def test_harness_notes_a_vodrnn_from_elsewhere_on_stdout_and_in_the_json(tmp_path: Path) -> None:
    out = tmp_path / "note.json"
    env = {**os.environ, "PYTHONPATH": str(Path(vodrnn.__file__).parents[1])}
    proc = subprocess.run([sys.executable, "-c", NOTE_RUN, str(BENCHMARKS), str(out)], env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("note: measuring vodrnn at /elsewhere/src/vodrnn, not this checkout's"), proc.stdout
    machine = json.loads(out.read_text())["machine"]
    assert machine["measured_is_checkout"] is False and machine["opencv"]


def test_ray_speed_checks_seqs_before_any_work_and_leaves_no_folder(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    proc = run_benchmark("ray_speed.py", "--seqs", "07", "99", "--frames", "5", "--workers", "1")
    assert_refused(proc, "'99'")
    assert not list(tmp_path.iterdir())


def test_eval_speed_times_the_read_once_beside_its_loadtxt_floor(tmp_path: Path) -> None:
    from vodrnn.datasets.kitti import write_poses
    from vodrnn.datasets.synthetic.trajectories import load_kitti_trajectory

    write_poses(tmp_path / "04.txt", load_kitti_trajectory("04"))
    out = tmp_path / "eval_speed.json"
    proc = run_benchmark("eval_speed.py", "--gt", str(tmp_path / "04.txt"), "--est", str(tmp_path / "04.txt"),
                         "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(out.read_text())["rows"]
    reads = [r for r in rows if "read_ms" in r]
    assert [r["section"] for r in reads] == ["read"], rows
    assert reads[0]["ratio_to_floor"] == pytest.approx(reads[0]["read_ms"] / reads[0]["loadtxt_floor_ms"])
    assert all(r["total_ms"] == pytest.approx(reads[0]["read_ms"] + r["metrics_ms"]) for r in rows[1:])


def test_realism_keeps_its_worst_frames_in_the_json(tmp_path: Path) -> None:
    renderer_or_skip()
    out = tmp_path / "realism.json"
    proc = run_benchmark("realism.py", "--real", "--seeds", "--long", "07:0:3", "07:100:102", "--worst", "2",
                         "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = {r["section"]: r for r in json.loads(out.read_text())["rows"]}
    assert rows["worst long total seed 0"]["frames"].startswith("07/"), rows
    assert "deg" in rows["worst long 07 0:3 seed 0"]["frames"], rows
    assert f"worst long total seed 0: frames {rows['worst long total seed 0']['frames']}" in proc.stdout
