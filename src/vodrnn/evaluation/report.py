"""The experiment report: the paper's Table I per corrector, figures, JSON, Markdown and HTML.

Input is one :class:`PartResult` per test part (a stretch of a sequence with its
ground truth and the trajectories of the plain VO and of every corrector).  Output,
in one folder with relative paths only (so it can be moved): ``results.json``,
``report.md``, ``index.html`` and ``figures/*.png``.
"""

from __future__ import annotations

import html
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import uniform_filter1d

from vodrnn.evaluation.metrics import evaluate
from vodrnn.fileio import write_text_atomic
from vodrnn.geometry import matrix_to_rotvec, relative_poses

PathLike = str | os.PathLike[str]

#: The figures of Table I and beyond, per trajectory.
PART_KEYS = ("rmse_rot_deg", "rmse_trans_m", "t_rel_percent", "r_rel_deg_per_100m")
BASELINE = "vo"


@dataclass(frozen=True)
class PartResult:
    """One test part.

    Attributes
    ----------
    name : e.g. ``"00"``.
    frames : (N,) dataset frame indices.
    gt : (N, 4, 4) ground-truth T_wc of those frames [m].
    trajectories : name -> (N, 4, 4) estimated T_wc; ``"vo"`` is the plain VO, the
        others are corrected trajectories (all start at ``gt[0]``).
    """

    name: str
    frames: NDArray[np.int64]
    gt: NDArray[np.float64]
    trajectories: dict[str, NDArray[np.float64]]


def increment_errors_deg(gt: NDArray[np.float64], est: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-frame incremental orientation error [deg]: angle of ``R_rel,gt^T R_rel,est`` (N-1,)."""
    rg, re = relative_poses(gt)[:, :3, :3], relative_poses(est)[:, :3, :3]
    return np.degrees(np.linalg.norm(matrix_to_rotvec(np.swapaxes(rg, 1, 2) @ re), axis=1))


def translation_errors_m(gt: NDArray[np.float64], est: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-frame position error [m] (N,)."""
    return np.linalg.norm(gt[:, :3, 3] - est[:, :3, 3], axis=1)


def part_metrics(part: PartResult) -> dict[str, Any]:
    """``{"vo": {PART_KEYS...}, "<corrector>": {...}, "distance_m": ..., "frames": ...}``."""
    out: dict[str, Any] = {}
    ev = None
    for name, traj in part.trajectories.items():
        ev = evaluate(part.gt, traj)
        out[name] = {key: ev.metrics[key] for key in PART_KEYS}
    assert ev is not None, "a part needs at least one trajectory"
    out["distance_m"] = ev.metrics["distance_m"]
    out["frames"] = int(ev.metrics["frames"])
    return out


def reduction_percent(before: float, after: float) -> float:
    """How much lower ``after`` is than ``before`` [%] (negative: worse)."""
    return 100.0 * (before - after) / before if before > 0 else float("nan")


def summary(test_parts: dict[str, dict[str, Any]], correctors: list[str]) -> dict[str, dict[str, float]]:
    """Per corrector: mean reductions of rotation and translation RMSE and parts improved."""
    out = {}
    for c in correctors:
        rot = [reduction_percent(p[BASELINE]["rmse_rot_deg"], p[c]["rmse_rot_deg"]) for p in test_parts.values()]
        tra = [reduction_percent(p[BASELINE]["rmse_trans_m"], p[c]["rmse_trans_m"]) for p in test_parts.values()]
        out[c] = {"mean_rot_reduction_percent": float(np.mean(rot)),
                  "mean_trans_reduction_percent": float(np.mean(tra)),
                  "parts_rot_improved": int(sum(r > 0 for r in rot)),
                  "parts_trans_improved": int(sum(t > 0 for t in tra)),
                  "parts": len(rot)}
    return out


def _figures(folder: Path, part: PartResult) -> dict[str, str]:
    from vodrnn.evaluation import plots  # matplotlib is slow to import: only when drawing

    rel = {"trajectory": f"figures/{part.name}_trajectory.png",
           "translation_error": f"figures/{part.name}_translation_error.png",
           "increment_error": f"figures/{part.name}_increment_error.png"}
    plots.plot_trajectories(folder / rel["trajectory"], part.gt, part.trajectories,
                            title=f"test part of sequence {part.name}")
    plots.plot_error_over_frames(folder / rel["translation_error"], part.frames,
                                 {n: translation_errors_m(part.gt, T) for n, T in part.trajectories.items()},
                                 ylabel="translation error [m]", title=f"sequence {part.name}")
    # 25-frame running means: six raw per-frame curves on one axis are unreadable
    errors = {n: increment_errors_deg(part.gt, T) for n, T in part.trajectories.items()}
    plots.plot_error_over_frames(folder / rel["increment_error"], part.frames[1:],
                                 {f"{n} (mean {e.mean():.4f})": uniform_filter1d(e, 25, mode="nearest")
                                  for n, e in errors.items()},
                                 ylabel="incremental orientation error [deg]",
                                 title=f"sequence {part.name}: per-frame error, 25-frame running mean",
                                 log=True)
    return rel


def _table_rows(test_parts: dict[str, dict[str, Any]], corrector: str) -> list[list[str]]:
    rows = []
    for name, p in test_parts.items():
        c, v = p[corrector], p[BASELINE]
        rows.append([name, f"{c['rmse_rot_deg']:.2f}", f"{v['rmse_rot_deg']:.2f}",
                     f"{reduction_percent(v['rmse_rot_deg'], c['rmse_rot_deg']):+.0f} %",
                     f"{c['rmse_trans_m']:.2f}", f"{v['rmse_trans_m']:.2f}",
                     f"{reduction_percent(v['rmse_trans_m'], c['rmse_trans_m']):+.0f} %",
                     f"{p['distance_m']:.0f}"])
    return rows


TABLE_HEADER = ["Seq.", "Rotation NN [deg]", "Rotation VO [deg]", "reduction",
                "Translation NN [m]", "Translation VO [m]", "reduction", "Distance [m]"]


def _markdown(title: str, test_parts: dict, summ: dict, figures: dict, correctors: list[str],
              notes: list[str]) -> str:
    lines = [f"# {title}", ""]
    lines += notes + [""] if notes else []
    lines += ["## Summary", "",
              "| corrector | mean rotation RMSE reduction | mean translation RMSE reduction | "
              "parts with lower rotation RMSE | parts with lower translation RMSE |",
              "| --- | --- | --- | --- | --- |"]
    for c, s in summ.items():
        lines.append(f"| {c} | {s['mean_rot_reduction_percent']:+.1f} % | "
                     f"{s['mean_trans_reduction_percent']:+.1f} % | {s['parts_rot_improved']}/{s['parts']} | "
                     f"{s['parts_trans_improved']}/{s['parts']} |")
    for c in correctors:
        lines += ["", f"## Table I: {c} (NN) against the plain VO", "",
                  "| " + " | ".join(TABLE_HEADER) + " |", "|" + " --- |" * len(TABLE_HEADER)]
        lines += ["| " + " | ".join(r) + " |" for r in _table_rows(test_parts, c)]
    lines += ["", "## Figures", ""]
    for name, fig in figures.items():
        lines += [f"### Sequence {name}", "",
                  f"![trajectory]({fig['trajectory']})", "",
                  f"![translation error]({fig['translation_error']})", "",
                  f"![incremental orientation error]({fig['increment_error']})", ""]
    return "\n".join(lines) + "\n"


def _html(title: str, test_parts: dict, summ: dict, figures: dict, correctors: list[str],
          notes: list[str]) -> str:
    e = html.escape

    def table(header: list[str], rows: list[list[str]]) -> str:
        head = "".join(f"<th>{e(h)}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows)
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"

    def verdict(value: float) -> str:
        return "better" if value > 0 else "worse"

    parts = [f"<h1>{e(title)}</h1>"] + [f"<p>{e(n)}</p>" for n in notes]
    summ_rows = [[c, f"{s['mean_rot_reduction_percent']:+.1f} %", f"{s['mean_trans_reduction_percent']:+.1f} %",
                  f"{s['parts_rot_improved']}/{s['parts']}", f"{s['parts_trans_improved']}/{s['parts']}"]
                 for c, s in summ.items()]
    parts += ["<h2>Summary</h2>", table(["corrector", "mean rotation RMSE reduction",
                                         "mean translation RMSE reduction", "parts with lower rotation RMSE",
                                         "parts with lower translation RMSE"], summ_rows)]
    for c in correctors:
        rows = _table_rows(test_parts, c)
        rendered = table(TABLE_HEADER, rows)
        for r in rows:  # colour the reduction cells: green where the correction helped
            for cell in (r[3], r[6]):
                rendered = rendered.replace(f"<td>{e(cell)}</td>",
                                            f'<td class="{verdict(float(cell.split()[0]))}">{e(cell)}</td>', 1)
        parts += [f"<h2>Table I: {e(c)} (NN) against the plain VO</h2>", rendered]
    parts.append("<h2>Figures</h2>")
    for name, fig in figures.items():
        parts.append(f"<h3>Sequence {e(name)}</h3><div class='figs'>" + "".join(
            f"<img src='{e(src)}' alt='{e(kind)}'>" for kind, src in fig.items()) + "</div>")
    style = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;"
             "text-align:right}th{background:#f3f3f3}.better{background:#d9f2d9}.worse{background:#f8d7d7}"
             ".figs img{max-width:100%;margin:4px 0}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{e(title)}</title>"
            f"<style>{style}</style></head><body>{''.join(parts)}</body></html>\n")


def write_report(folder: PathLike, parts: list[PartResult], training: dict[str, Any],
                 config: dict[str, Any], title: str = "vodrnn experiment",
                 notes: list[str] | None = None) -> dict[str, Any]:
    """Write ``results.json``, ``report.md``, ``index.html`` and the figures; return the results dict."""
    folder = Path(folder)
    test_parts = {p.name: part_metrics(p) for p in parts}
    correctors = [n for n in parts[0].trajectories if n != BASELINE] if parts else []
    summ = summary(test_parts, correctors)
    figures = {p.name: _figures(folder, p) for p in parts}
    results = {"test_parts": test_parts, "summary": summ, "training": training, "config": config}
    write_text_atomic(folder / "results.json", json.dumps(results, indent=2, default=float) + "\n")
    notes = notes or []
    write_text_atomic(folder / "report.md", _markdown(title, test_parts, summ, figures, correctors, notes))
    write_text_atomic(folder / "index.html", _html(title, test_parts, summ, figures, correctors, notes))
    return results


def format_table(results: dict[str, Any]) -> str:
    """Plain-text Table I of every corrector (for the terminal)."""
    test_parts = results["test_parts"]
    lines = []
    for c, s in results["summary"].items():
        lines.append(f"{c}: rotation RMSE {s['mean_rot_reduction_percent']:+.1f} %, translation RMSE "
                     f"{s['mean_trans_reduction_percent']:+.1f} % (mean reduction; "
                     f"{s['parts_rot_improved']}/{s['parts']} parts better in rotation)")
        lines.append("  " + "  ".join(f"{h:>12}" for h in ["seq", "rot NN", "rot VO", "red.",
                                                            "trans NN", "trans VO", "red.", "dist"]))
        for r in _table_rows(test_parts, c):
            lines.append("  " + "  ".join(f"{v:>12}" for v in r))
    return "\n".join(lines)
