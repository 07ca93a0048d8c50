"""Mean and spread of several runs of an experiment (e.g. world seeds): tables and a page.

Input is the results dicts that :func:`vodrnn.evaluation.report.write_report` returns (and
writes as ``results.json``), one per run, all of the same test parts and correctors.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vodrnn.errors import InputError
from vodrnn.evaluation import pages
from vodrnn.evaluation.pages import Block, Cell, Heading, Paragraph, Table
from vodrnn.evaluation.report import BASELINE, INCREMENT_KEY, PART_KEYS, corrector_label, verdict
from vodrnn.fileio import write_json_atomic, write_text_atomic

PathLike = str | os.PathLike[str]


def _mean_sd(values: list[float]) -> dict[str, float]:
    """Mean and sample standard deviation (n - 1; NaN, JSON null, for a single value: it has none);
    None (JSON null) is NaN."""
    arr = np.asarray([np.nan if v is None else v for v in values], dtype=np.float64)
    return {"mean": float(arr.mean()), "sd": float(arr.std(ddof=1)) if arr.size > 1 else float("nan"),
            "n": int(arr.size)}


def _sd(cell: Mapping[str, float], digits: int, label: str = "sd ") -> str:
    """A cell's sample standard deviation as ``label`` and the value, or ``n=1`` for a single run."""
    return "n=1" if cell["n"] < 2 else f"{label}{cell['sd']:.{digits}f}"


def _over(n: int) -> str:
    """What the figures over ``n`` runs are."""
    return ("one run: its figures, no standard deviation, n=1" if n == 1
            else "mean and sample standard deviation (sd) over them")


def aggregate_results(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Mean and spread of several ``results.json`` documents of the same parts and correctors.

    Parameters
    ----------
    runs : label (e.g. "seed 0") -> a results dict as :func:`write_report` returns it.

    Returns
    -------
    ``{"runs": [labels], "test_parts": {part: {"distance_m": {mean, sd, n}, "<trajectory>":
    {"rmse_rot_deg": {mean, sd, n}, ...}}}, "summary": {corrector: {key: {mean, sd, n}}}}``;
    sd is the sample standard deviation over the runs (NaN, JSON null, for a single run).
    """
    if not runs:
        raise InputError("no results to aggregate")
    docs = list(runs.values())
    first = docs[0]
    for label, doc in runs.items():
        if list(doc["test_parts"]) != list(first["test_parts"]) or list(doc["summary"]) != list(first["summary"]):
            raise InputError(f"results {label!r}: other test parts or correctors than {next(iter(runs))!r}")
    trajectories = [BASELINE, *first["summary"]]
    keys = [*PART_KEYS, INCREMENT_KEY]
    out: dict[str, Any] = {"runs": list(runs), "test_parts": {}, "summary": {}}
    for part, p in first["test_parts"].items():
        row: dict[str, Any] = {"distance_m": _mean_sd([d["test_parts"][part]["distance_m"] for d in docs]),
                               "first_frame": p.get("first_frame"), "last_frame": p.get("last_frame")}
        for t in trajectories:
            row[t] = {k: _mean_sd([d["test_parts"][part][t][k] for d in docs]) for k in keys if k in p[t]}
        out["test_parts"][part] = row
    for c, s in first["summary"].items():
        out["summary"][c] = {k: _mean_sd([d["summary"][c][k] for d in docs]) for k in s}
    return out


def format_aggregate(agg: Mapping[str, Any]) -> str:
    """Table I per corrector as ``mean (sd)`` over the runs, units in the headings."""
    heads = ["seq", "rot corr [deg]", "rot VO [deg]", "trans corr [m]", "trans VO [m]", "dist [m]"]
    width = 17
    lines = [f"runs: {', '.join(map(str, agg['runs']))} ({_over(len(agg['runs']))})"]
    for c, s in agg["summary"].items():
        rot, tra = s["mean_rot_reduction_percent"], s["mean_trans_reduction_percent"]
        lines += ["", f"{c}: {corrector_label(c)}",
                  f"  mean reduction of the rotation RMSE {rot['mean']:+.1f} % ({_sd(rot, 1)}), of the "
                  f"translation RMSE {tra['mean']:+.1f} % ({_sd(tra, 1)}); parts better in rotation "
                  f"{s['parts_rot_improved']['mean']:.1f} of {s['parts']['mean']:.0f} on average",
                  "  " + "".join(f"{h:>{width}}" for h in heads)]
        for part, row in agg["test_parts"].items():
            cells = [row[c]["rmse_rot_deg"], row[BASELINE]["rmse_rot_deg"], row[c]["rmse_trans_m"],
                     row[BASELINE]["rmse_trans_m"]]
            lines.append("  " + f"{part:>{width}}" + "".join(f"{m['mean']:>9.2f} ({_sd(m, 2, '')})".rjust(width)
                                                           for m in cells)
                         + f"{row['distance_m']['mean']:>{width}.0f}")
    return "\n".join(lines)


def _ms(cell: Mapping[str, float], digits: int = 2, unit: str = "", sign: str = "") -> str:
    """``mean unit (sd ...)`` (``(n=1)`` for one run); ``sign="+"`` shows the sign of the mean (reductions)."""
    return f"{cell['mean']:{sign}.{digits}f}{unit} ({_sd(cell, digits)})"


def write_aggregate_report(folder: PathLike, runs: Mapping[str, Mapping[str, Any]],
                           links: Mapping[str, str] | None = None,
                           title: str = "vodrnn experiment over several runs") -> dict[str, Any]:
    """Write ``summary.json``, ``report.md`` and ``index.html``: Table I as mean (sd) over ``runs``.

    Parameters
    ----------
    folder : output folder.
    runs : label (e.g. "seed 0") -> results dict, as for :func:`aggregate_results`.
    links : label -> path of that run's own report, relative to ``folder`` (e.g. "seed_0/index.html").

    Returns
    -------
    The aggregate (:func:`aggregate_results`).
    """
    folder = Path(folder)
    agg = aggregate_results(runs)
    links = dict(links or {})
    blocks: list[Block] = [
        Paragraph(f"{len(agg['runs'])} run{'s' * (len(agg['runs']) > 1)} ({', '.join(agg['runs'])}): "
                  f"{_over(len(agg['runs']))}."
                  + (" Their reports:" if links else ""),
                  tuple((label, links[label]) for label in agg["runs"] if label in links)),
        Paragraph("Files:", (("summary.json", "summary.json"), ("report.md", "report.md"))),
        Heading("Summary")]
    rows = [(Cell(c), Cell(corrector_label(c), "text"),
             Cell(_ms(s["mean_rot_reduction_percent"], 1, " %", "+"),
                  verdict(s["mean_rot_reduction_percent"]["mean"])),
             Cell(_ms(s["mean_trans_reduction_percent"], 1, " %", "+"),
                  verdict(s["mean_trans_reduction_percent"]["mean"])),
             Cell(f"{s['parts_rot_improved']['mean']:.1f}/{s['parts']['mean']:.0f}"))
            for c, s in agg["summary"].items()]
    blocks.append(Table(("corrector", "what it is", "rotation RMSE reduction", "translation RMSE reduction",
                         "parts better in rotation (mean)"), tuple(rows)))
    for c in agg["summary"]:
        part_rows = tuple(
            (Cell(name), Cell(f"{p['first_frame']}-{p['last_frame']}"),
             Cell(_ms(p[c]["rmse_rot_deg"])), Cell(_ms(p[BASELINE]["rmse_rot_deg"])),
             Cell(_ms(p[c]["rmse_trans_m"])), Cell(_ms(p[BASELINE]["rmse_trans_m"])),
             Cell(f"{p['distance_m']['mean']:.0f}"))
            for name, p in agg["test_parts"].items())
        blocks += [Heading(f"Table I: {c} against the plain VO"), Paragraph(f"{c}: {corrector_label(c)}."),
                   Table(("Seq.", "frames", "Rotation corr. [deg]", "Rotation VO [deg]", "Translation corr. [m]",
                          "Translation VO [m]", "Distance [m]"), part_rows,
                         caption=f"RMSE over the test part: {_over(len(agg['runs']))}; Distance: the length "
                                 "of the test part [m].")]
    write_json_atomic(folder / "summary.json", agg)
    write_text_atomic(folder / "report.md", pages.to_markdown(title, blocks))
    write_text_atomic(folder / "index.html", pages.to_html(title, blocks))
    return agg
