"""The experiment report: the paper's Table I per corrector, figures, JSON, Markdown and HTML.

Input is one :class:`PartResult` per test part (a stretch of a sequence with its
ground truth and the trajectories of the plain VO and of every corrector).  Output,
in one folder with relative paths only (so it can be moved): ``results.json``,
``report.md``, ``index.html`` and ``figures/*.png``.  :func:`format_table` is the
terminal version of Table I; :mod:`vodrnn.evaluation.spread` gives the mean and
spread of several runs (e.g. world seeds).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import uniform_filter1d

from vodrnn.errors import InputError
from vodrnn.evaluation import pages
from vodrnn.evaluation.metrics import evaluate, orientation_errors
from vodrnn.evaluation.pages import Block, Cell, Figures, Heading, Paragraph, Table
from vodrnn.fileio import utc_timestamp, write_json_atomic, write_text_atomic
from vodrnn.geometry import matrix_to_rotvec, relative_poses
from vodrnn.splits import is_paper_split

PathLike = str | os.PathLike[str]

#: The figures of Table I and beyond, per trajectory.
PART_KEYS = ("rmse_rot_deg", "rmse_trans_m", "t_rel_percent", "r_rel_deg_per_100m")
#: Mean per-frame error of the rotation increments [deg], per trajectory.
INCREMENT_KEY = "mean_increment_error_deg"
BASELINE = "vo"

#: What each registered corrector is, for people (keys: :data:`vodrnn.drnn.correctors.CORRECTORS`).
CORRECTOR_LABELS = {
    "drnn": "DRNN, the paper's network (11-30-3, min-max scaling)",
    "drnn_robust": "DRNN with robust input scaling",
    "drnn3": "DRNN on the rotation increment alone (3-30-3; Cauchy-reweighted, shrunk by validation)",
    "drnn3_drift": "drnn3 with window sums of 10, 50 and 200 frames in the objective",
    "drnn_drift": "DRNN with the drift-aware objective (windows of 10 and 50 frames)",
    "affine": "affine map of the rotation increment (least squares, no network)",
    "affine_robust": "affine map of the rotation increment (Cauchy loss, no network)",
    "affine_drift": "affine map with a Cauchy loss, window sums, causal context and validated shrink",
}

#: Table I of H. Wagih, M. Osman, M. I. Awad, S. Hammad, "Drift Reduction for Monocular
#: Visual Odometry of Intelligent Vehicles using Feedforward Neural Networks" (the paper
#: vodrnn follows; ``paper/drift_reduction_vo_drnn.tex``): per test part of the paper split,
#: (rotation RMSE NN, VO [deg], translation RMSE NN, VO [m], distance [m]).
PAPER_TABLE_I: dict[str, tuple[float, float, float, float, float]] = {
    "00": (5.03, 15.22, 23.35, 94.19, 1648), "02": (8.34, 23.73, 39.65, 93.46, 2108),
    "05": (3.2, 12.44, 8.05, 45.36, 958), "06": (3.79, 15.26, 6.96, 49.88, 491),
    "07": (1.83, 3.77, 4.08, 5.44, 238), "08": (6.88, 16.8, 35.86, 81.72, 1348),
    "09": (2.08, 7.11, 10.34, 29.66, 706), "10": (7.02, 29.06, 23.85, 160.56, 919),
}


def corrector_label(name: str) -> str:
    """A short description of a corrector for people; unknown names are said to be so."""
    return CORRECTOR_LABELS.get(name, "a corrector vodrnn has no description of")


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
    source : where the sequence comes from, for people (e.g. "synthetic, rendered along
        KITTI 00 frames 3300:3750"); empty when it is the dataset's own.
    uncorrected : frame pairs of the part that every corrector leaves as the VO had them
        (the VO's status is not OK there, or its inputs are not finite).
    """

    name: str
    frames: NDArray[np.int64]
    gt: NDArray[np.float64]
    trajectories: dict[str, NDArray[np.float64]]
    source: str = ""
    uncorrected: int = 0


def increment_errors_deg(gt: NDArray[np.float64], est: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-frame incremental orientation error [deg]: angle of ``R_rel,gt^T R_rel,est`` (N-1,)."""
    rg, re_ = relative_poses(gt)[:, :3, :3], relative_poses(est)[:, :3, :3]
    return np.degrees(np.linalg.norm(matrix_to_rotvec(np.swapaxes(rg, 1, 2) @ re_), axis=1))


def translation_errors_m(gt: NDArray[np.float64], est: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-frame position error [m] (N,)."""
    return np.linalg.norm(gt[:, :3, 3] - est[:, :3, 3], axis=1)


def part_metrics(part: PartResult, evaluations: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The figures of one part; ``evaluations``: :func:`~vodrnn.evaluation.metrics.evaluate` of each
    of its trajectories, if already made (else they are made here).

    ``{"vo": {PART_KEYS..., INCREMENT_KEY}, "<corrector>": {...}, "distance_m": length of
    the part [m], "frames": count, "first_frame"/"last_frame": dataset frame numbers,
    "source": ..., "uncorrected": pairs the correctors leave alone}``.

    The part is evaluated as a sequence of its own: its devkit segments (t_rel, r_rel) start at
    its first frame and every 10 frames after it, where ``vodrnn eval`` of the same frames in a
    13-column file starts them at the dataset's frames 0, 10, 20, ... (a few segments differ).
    """
    if not part.trajectories:
        raise ValueError(f"test part {part.name} has no trajectory")
    out: dict[str, Any] = {}
    for name, traj in part.trajectories.items():
        ev = evaluations[name] if evaluations is not None else evaluate(part.gt, traj)
        out[name] = {key: ev.metrics[key] for key in PART_KEYS}
        out[name][INCREMENT_KEY] = float(np.mean(increment_errors_deg(part.gt, traj)))
    out.update(distance_m=ev.metrics["distance_m"], frames=int(ev.metrics["frames"]),
               first_frame=int(part.frames[0]), last_frame=int(part.frames[-1]), source=part.source,
               uncorrected=int(part.uncorrected))
    return out


def reduction_percent(before: float, after: float) -> float:
    """How much lower ``after`` is than ``before`` [%] (negative: worse)."""
    return 100.0 * (before - after) / before if before > 0 else float("nan")


def _gains(part: Mapping[str, Any], corrector: str) -> str:
    """Which RMSEs of the corrector are lower than the VO's: "rotation", "translation" or both."""
    c, v = part[corrector], part[BASELINE]
    better = [axis for axis, key in (("rotation", "rmse_rot_deg"), ("translation", "rmse_trans_m"))
              if c[key] < v[key]]
    return " and ".join(better)


def cancelling(part: Mapping[str, Any], corrector: str) -> bool:
    """True when the corrector's integrated errors beat the VO's but its per-frame ones do not.

    A lower rotation or translation RMSE with a higher mean incremental orientation error:
    the corrector's per-frame errors partly cancel when integrated, they are not smaller.
    """
    c, v = part[corrector], part[BASELINE]
    better = c["rmse_rot_deg"] < v["rmse_rot_deg"] or c["rmse_trans_m"] < v["rmse_trans_m"]
    return bool(better and c[INCREMENT_KEY] > v[INCREMENT_KEY])


def summary(test_parts: dict[str, dict[str, Any]], correctors: list[str]) -> dict[str, dict[str, float]]:
    """Per corrector: mean reductions of rotation and translation RMSE and parts improved."""
    out = {}
    for c in correctors:
        rot = [reduction_percent(p[BASELINE]["rmse_rot_deg"], p[c]["rmse_rot_deg"]) for p in test_parts.values()]
        tra = [reduction_percent(p[BASELINE]["rmse_trans_m"], p[c]["rmse_trans_m"]) for p in test_parts.values()]
        inc = [reduction_percent(p[BASELINE][INCREMENT_KEY], p[c][INCREMENT_KEY]) for p in test_parts.values()]
        out[c] = {"mean_rot_reduction_percent": float(np.mean(rot)),
                  "min_rot_reduction_percent": float(np.min(rot)),
                  "max_rot_reduction_percent": float(np.max(rot)),
                  "mean_trans_reduction_percent": float(np.mean(tra)),
                  "mean_increment_reduction_percent": float(np.mean(inc)),
                  "parts_rot_improved": int(sum(r > 0 for r in rot)),
                  "parts_trans_improved": int(sum(t > 0 for t in tra)),
                  "parts_increment_improved": int(sum(i > 0 for i in inc)),
                  "parts_gain_from_cancelling": int(sum(cancelling(p, c) for p in test_parts.values())),
                  "parts": len(rot)}
    return out


def best_corrector(summ: Mapping[str, Mapping[str, float]]) -> str | None:
    """The corrector with the largest mean rotation RMSE reduction (the report's headline figure; the
    correctors themselves fit per-frame increments, or windows of them), ties broken by the
    translation's; None without correctors."""
    return max(summ, key=lambda c: (summ[c]["mean_rot_reduction_percent"],
                                    summ[c]["mean_trans_reduction_percent"])) if summ else None


def _why_best(summ: Mapping[str, Mapping[str, float]], best: str) -> str:
    """Why ``best`` is drawn: its reduction, to two decimals beside a runner-up that the tables'
    one decimal shows as equal."""
    key = "mean_rot_reduction_percent"
    close = [c for c in summ if c != best and abs(summ[c][key] - summ[best][key]) < 0.1]
    if not close:
        return "the largest mean rotation RMSE reduction"
    return (f"the largest mean rotation RMSE reduction, {summ[best][key]:+.2f} % against "
            + ", ".join(f"{c}'s {summ[c][key]:+.2f} %" for c in close))


# --- figures -------------------------------------------------------------------------------------

_VO_COLOUR = "tab:red"
_CORRECTOR_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:cyan",
                      "tab:olive", "tab:pink", "tab:gray")


def _colours(names: list[str]) -> dict[str, str]:
    """One colour per trajectory, the same in every figure of the report."""
    out = {BASELINE: _VO_COLOUR}
    others = [n for n in names if n != BASELINE]
    out.update({n: _CORRECTOR_COLOURS[i % len(_CORRECTOR_COLOURS)] for i, n in enumerate(others)})
    return out


def _frames_text(p: Mapping[str, Any]) -> str:
    return f"frames {p['first_frame']}-{p['last_frame']}"


def _figures(folder: Path, part: PartResult, shown: list[str], colours: dict[str, str],
             evaluations: Mapping[str, Any]) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """Draw a part's figures (``evaluations``: those of its trajectories, for the devkit segments);
    returns (images shown, figures linked), as (label, relative path)."""
    from vodrnn.evaluation import plots  # matplotlib is slow to import: only when drawing

    where = f"sequence {part.name}, test part {part.frames[0]}-{part.frames[-1]}"
    selected = {n: part.trajectories[n] for n in [BASELINE, *shown]}
    rel = {"trajectory": f"figures/{part.name}_trajectory.png", "errors": f"figures/{part.name}_errors.png"}
    plots.plot_trajectories(folder / rel["trajectory"], part.gt, selected, title=where, colours=colours)
    trans = {n: translation_errors_m(part.gt, T) for n, T in selected.items()}
    rot = {n: np.degrees(orientation_errors(part.gt, T)) for n, T in selected.items()}
    inc = {n: increment_errors_deg(part.gt, T) for n, T in selected.items()}
    # 25-frame running means of the increments' errors: raw per-frame curves are unreadable
    panels = [plots.ErrorPanel(part.frames, {f"{n} (RMSE {np.sqrt(np.mean(e ** 2)):.2f} m)": e
                                             for n, e in trans.items()}, "position error [m]"),
              plots.ErrorPanel(part.frames, {f"{n} (RMSE {np.sqrt(np.mean(e ** 2)):.2f} deg)": e
                                             for n, e in rot.items()}, "orientation error [deg]"),
              plots.ErrorPanel(part.frames[1:], {f"{n} (mean {e.mean():.4f} deg)":
                                                 uniform_filter1d(e, 25, mode="nearest") for n, e in inc.items()},
                               "incremental orientation error\n[deg], 25-frame mean, log scale", log=True)]
    plots.plot_errors_over_frames(folder / rel["errors"], panels, title=where,
                                  colours=[colours[n] for n in selected])
    images = [("trajectory (top view and height)", rel["trajectory"]),
              ("position, orientation and incremental orientation errors", rel["errors"])]
    linked = []
    segments = {n: evaluations[n].segments for n in selected}
    if len(segments[BASELINE].t_err):  # a part shorter than the devkit's 100 m has none
        rel_segments = f"figures/{part.name}_segments.png"
        plots.plot_segment_errors(folder / rel_segments, segments, title=f"{where}: KITTI devkit errors",
                                  colours=colours)
        linked.append(("KITTI devkit errors against segment length and speed", rel_segments))
    if len(part.trajectories) > len(selected):
        rel_all = f"figures/{part.name}_trajectory_all.png"
        plots.plot_trajectories(folder / rel_all, part.gt, part.trajectories,
                                title=f"{where}: every corrector", colours=colours)
        linked.append(("trajectories of every corrector", rel_all))
    return images, linked


# --- content ----------------------------------------------------------------------------------

def _pct(value: float) -> str:
    """A reduction [%] as text; "-" where there is none (NaN)."""
    return f"{value:+.1f} %" if np.isfinite(value) else "-"


#: reductions [%] smaller than this in magnitude are shown as no change (the report prints 0.1 % at best)
NO_CHANGE_PERCENT = 0.05


def verdict(value: float) -> str:
    """The HTML class of a reduction [%]: "better" above 0, "worse" below, "" for no change or none
    (NaN: a VO figure of 0, which no reduction is a fraction of)."""
    if not abs(value) >= NO_CHANGE_PERCENT:
        return ""
    return "better" if value > 0 else "worse"


def _table_i(test_parts: dict[str, dict[str, Any]], corrector: str, paper: bool) -> Table:
    """Table I of one corrector against the VO, a mean row, and the paper's figures if asked."""
    header = ["Seq.", "frames", "Rotation corr. [deg]", "Rotation VO [deg]", "reduction"]
    header += ["paper NN [deg]", "paper VO [deg]", "paper reduction"] if paper else []
    header += ["Translation corr. [m]", "Translation VO [m]", "reduction"]
    header += ["paper NN [m]", "paper VO [m]", "paper reduction"] if paper else []
    header += ["Distance [m]"] + (["paper distance [m]"] if paper else [])
    rows, columns, reductions = [], [], []
    for name, p in test_parts.items():
        c, v = p[corrector], p[BASELINE]
        numbers = [c["rmse_rot_deg"], v["rmse_rot_deg"], c["rmse_trans_m"], v["rmse_trans_m"], p["distance_m"]]
        columns.append(numbers)
        reductions.append(_reductions(numbers))
        rows.append(_table_row(name, _frames_text(p).removeprefix("frames "), numbers,
                               PAPER_TABLE_I.get(name) if paper else None, paper))
    mean = np.mean(np.array(columns), axis=0)
    paper_mean, paper_reductions = None, None
    if paper:
        known = [PAPER_TABLE_I[n] for n in test_parts if n in PAPER_TABLE_I]
        if known:
            paper_mean = tuple(np.mean(known, axis=0))
            paper_reductions = tuple(np.mean([_reductions(list(row[:4])) for row in known], axis=0))
    rows.append(_table_row("mean", "", list(mean), paper_mean, paper, mean_row=True,
                           reductions=tuple(np.mean(reductions, axis=0)), paper_reductions=paper_reductions))
    return Table(tuple(header), tuple(rows),
                 caption="RMSE of the rotation and of the position over the test part, no alignment; "
                         "Distance: the length of the test part [m]. Reduction: how much lower the "
                         "corrected RMSE is than the VO's. The mean row is the mean of each column: its "
                         "reductions are the mean of the parts' (the summary's figures), not the reduction "
                         "of the mean RMSEs, which would weigh the parts by their RMSE."
                         + (" paper: Table I of Wagih, Osman et al. (its DRNN and VO on real KITTI): "
                            "another VO, so compare the reductions, not the RMSEs; its mean row is the "
                            "mean of the paper's rows (and of their reductions), computed here." if paper else ""))


def _reductions(numbers: list[float]) -> tuple[float, float]:
    """Rotation and translation reductions [%] of a row's (rot corr, rot VO, trans corr, trans VO, ...)."""
    rot_c, rot_v, tra_c, tra_v = numbers[:4]
    return reduction_percent(rot_v, rot_c), reduction_percent(tra_v, tra_c)


def _table_row(name: str, frames: str, numbers: list[float], paper_row: tuple | None, paper: bool,
               mean_row: bool = False, reductions: tuple[float, float] | None = None,
               paper_reductions: tuple[float, float] | None = None) -> tuple[Cell, ...]:
    """One row of Table I; ``reductions`` and ``paper_reductions`` [%] replace the row's own (the
    mean row: the parts' mean)."""
    rot_c, rot_v, tra_c, tra_v, dist = numbers
    kind = "mean" if mean_row else ""
    red_r, red_t = reductions if reductions is not None else _reductions(numbers)

    def paper_cells(*idx: int) -> list[Cell]:
        if not paper:
            return []
        return [Cell(f"{paper_row[i]:.2f}" if i < 4 else f"{paper_row[i]:.0f}", "paper") if paper_row
                else Cell("-", "paper") for i in idx]

    # the paper's own reductions [%] (the figures to compare with ours; its VO is another)
    paper_red = paper_reductions if paper_reductions is not None else \
        _reductions(list(paper_row[:4])) if paper_row else None

    def paper_reduction(i: int) -> list[Cell]:
        return [Cell(_pct(paper_red[i]) if paper_red else "-", "paper")] if paper else []

    return tuple([Cell(name, kind), Cell(frames, kind), Cell(f"{rot_c:.2f}", kind), Cell(f"{rot_v:.2f}", kind),
                  Cell(_pct(red_r), verdict(red_r)), *paper_cells(0, 1), *paper_reduction(0),
                  Cell(f"{tra_c:.2f}", kind), Cell(f"{tra_v:.2f}", kind), Cell(_pct(red_t), verdict(red_t)),
                  *paper_cells(2, 3), *paper_reduction(1), Cell(f"{dist:.0f}", kind), *paper_cells(4)])


def _parts_table(test_parts: dict[str, dict[str, Any]]) -> Table:
    rows = [(Cell(name), Cell(p.get("source") or "the dataset's own frames", "text"),
             Cell(_frames_text(p)), Cell(str(p["frames"])), Cell(str(p.get("uncorrected", 0))),
             Cell(f"{p['distance_m']:.0f}"))
            for name, p in test_parts.items()]
    return Table(("Seq.", "source", "dataset frames", "frame count", "left to the VO", "length [m]"), tuple(rows),
                 caption="The test parts: frame numbers of the dataset's sequence; left to the VO: frame "
                         "pairs where the VO's status is not OK (it failed, fell back or did not update) or its "
                         "inputs are not finite, which every corrector leaves as the VO had them; length driven "
                         "along the ground truth (the Distance of Table I).")


def _devkit_table(test_parts: dict[str, dict[str, Any]], shown: list[str]) -> Table:
    """The KITTI devkit's t_rel and r_rel of each test part, for the VO and the drawn correctors."""
    names = [BASELINE, *shown]

    def cells(p: Mapping[str, Any], name: str) -> list[Cell]:
        t, r = p[name]["t_rel_percent"], p[name]["r_rel_deg_per_100m"]
        return [Cell(f"{t:.2f}" if np.isfinite(t) else "-"), Cell(f"{r:.3f}" if np.isfinite(r) else "-")]

    header = ["Seq.", "length [m]"] + [f"{n} {what}" for n in names for what in ("t_rel [%]", "r_rel [deg/100 m]")]
    rows = [(Cell(name), Cell(f"{p['distance_m']:.0f}"), *[c for n in names for c in cells(p, n)])
            for name, p in test_parts.items()]
    return Table(tuple(header), tuple(rows),
                 caption="The KITTI devkit's errors of each test part (every corrector's are in results.json): "
                         "means over the segments of 100, 200, ..., 800 m that start every 10 frames from the "
                         "part's first frame; a part shorter than 800 m has only its shorter segments, so its "
                         "figures do not compare with a whole sequence's; - : no segment fits. vodrnn eval of "
                         "the same frames in a 13-column file starts the segments at the dataset's frames 0, "
                         "10, 20, ..., which changes the figures a little.")


def _summary_table(summ: dict[str, dict[str, float]]) -> Table:
    rows = []
    for c, s in summ.items():
        n = s["parts"]
        worst, best = s["min_rot_reduction_percent"], s["max_rot_reduction_percent"]
        rows.append((Cell(c), Cell(corrector_label(c), "text"),
                     Cell(f"{s['mean_rot_reduction_percent']:+.1f} %", verdict(s["mean_rot_reduction_percent"])),
                     Cell(f"{worst:+.1f} / {best:+.1f} %", verdict(worst)),
                     Cell(f"{s['mean_trans_reduction_percent']:+.1f} %",
                          verdict(s["mean_trans_reduction_percent"])),
                     Cell(f"{s['mean_increment_reduction_percent']:+.1f} %",
                          verdict(s["mean_increment_reduction_percent"])),
                     Cell(f"{s['parts_rot_improved']}/{n}"), Cell(f"{s['parts_trans_improved']}/{n}"),
                     Cell(f"{s['parts_increment_improved']}/{n}")))
    return Table(("corrector", "what it is", "rotation RMSE reduction", "rotation: worst / best part",
                  "translation RMSE reduction", "per-frame error reduction", "parts better: rotation",
                  "translation", "per-frame"),
                 tuple(rows),
                 caption="Reductions: the mean over the test parts of how much lower the corrected figure is "
                         "than the VO's (the figures of Table I's mean rows). Per-frame error: mean incremental "
                         "orientation error.")


def _seconds(value: Any) -> str:
    """A fit's time: ``trained (8.3 s)``, ``trained (125 s)``; ``trained`` where none was recorded."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not np.isfinite(value):
        return "trained"
    return f"trained ({value:.0f} s)" if value >= 10 else f"trained ({value:.2g} s)"


def _training_parts(split: Any) -> str:
    """``00 0-60 %, 04 0-100 %`` of a split table's training parts; "" where it holds none."""
    parts = split.get("train") if isinstance(split, Mapping) else None
    try:
        return ", ".join(f"{p['sequence']} {100 * p['start']:g}-{100 * p['stop']:g} %" for p in parts or [])
    except (KeyError, TypeError, ValueError):  # not a split table's parts: nothing said about them
        return ""


def _training_blocks(training: Mapping[str, Any] | None, correctors: list[str], split: Any) -> list[Block]:
    """The training parts and, per corrector, how it was fitted (or that an earlier run's model was
    reused); a figure a record lacks is "-"."""
    blocks: list[Block] = []
    parts = _training_parts(split)
    if parts:
        blocks.append(Paragraph(f"Training parts: {parts} of each sequence's frames."))
    training = training or {}
    records = {c: training[c] for c in correctors if isinstance(training.get(c), Mapping)}
    networks = any(r.get("epochs_asked") for r in records.values())  # else no epochs column
    rows = []
    for c, r in records.items():
        epochs = [Cell(f"{r.get('epochs', '-')} of {r['epochs_asked']}" if r.get("epochs_asked") else "-")
                  ] if networks else []
        shrink = r.get("shrink")
        chosen = [f"shrink {shrink:g}" if isinstance(shrink, int | float) and (r.get("validation") or shrink != 1)
                  else "",
                  f"window weight {r['window_weight']:g}" if r.get("window_weight") else "",
                  f"context {', '.join(map(str, r['context']))}" if r.get("context") else "",
                  f"{r['downweighted']} rows down-weighted" if r.get("downweighted") else ""]
        when = "reused (trained by an earlier run)" if r.get("reused") else _seconds(r.get("seconds"))
        rows.append((Cell(c), Cell(str(r.get("samples", "-"))), Cell(when, "text"), *epochs,
                     Cell(str(r.get("stop", r.get("message", "-"))), "text"),
                     Cell("; ".join(x for x in chosen if x) or "-", "text")))
    if rows:
        blocks.append(Table(("corrector", "training frames", "this run", *(["epochs"] if networks else []),
                             "stopped", "validation, robust weights"), tuple(rows),
                            caption="How each corrector was fitted (results.json's training records have every "
                                    "figure, e.g. each shrink's held-out score): "
                                    + ("the LM-BR epochs a network ran of those asked, " if networks else "")
                                    + "why it stopped, what leave-one-sequence-out validation chose "
                                    "(shrink: the fraction of its correction kept, 1 = all of it) and the rows "
                                    "a Cauchy loss down-weighted below one half. A reused "
                                    "model was trained on the same rows with the same options."))
    return blocks


#: A VO rotation RMSE [deg] below this over a test part is the pose files' rounding (their 9
#: digits give about 1e-7 deg), not a VO's error: its reductions measure rounding noise.
NEGLIGIBLE_ROT_DEG = 1e-4


def _negligible_note(test_parts: dict[str, dict[str, Any]]) -> list[Block]:
    """A warning naming the parts whose VO is the ground truth to rounding (e.g. the ground truth
    given as the estimate, to try the tools)."""
    tiny = [f"{name} ({p[BASELINE]['rmse_rot_deg']:.1g} deg)" for name, p in test_parts.items()
            if p[BASELINE]["rmse_rot_deg"] < NEGLIGIBLE_ROT_DEG]
    if not tiny:
        return []
    return [Paragraph(f"The VO's rotation RMSE is at the level of the files' rounding on {', '.join(tiny)}: "
                      "the estimate there is the ground truth, and the reductions of those parts measure "
                      "rounding noise, not a corrector.", kind="warning")]


def _cancelling_note(test_parts: dict[str, dict[str, Any]], corrector: str) -> list[Block]:
    """One paragraph naming every part where the corrector's integrated gain comes from cancelling."""
    items = []
    for name, p in test_parts.items():
        if not cancelling(p, corrector):
            continue
        c, v = p[corrector], p[BASELINE]
        gains = [f"rotation RMSE {c['rmse_rot_deg']:.2f} against {v['rmse_rot_deg']:.2f} deg"
                 if c["rmse_rot_deg"] < v["rmse_rot_deg"] else "",
                 f"translation RMSE {c['rmse_trans_m']:.2f} against {v['rmse_trans_m']:.2f} m"
                 if c["rmse_trans_m"] < v["rmse_trans_m"] else ""]
        items.append(f"part {name}: lower {' and '.join(g for g in gains if g)}, but a mean per-frame "
                     f"orientation error of {c[INCREMENT_KEY]:.4f} against {v[INCREMENT_KEY]:.4f} deg")
    if not items:
        return []
    return [Paragraph(f"Worse per-frame error than the VO where the RMSE is better ({'; '.join(items)}): "
                      f"on {'this part' if len(items) == 1 else 'these parts'} the integrated gain comes "
                      f"from errors cancelling, not from better rotation increments.", kind="warning")]


def _relative_paths(value: Any, folder: Path) -> Any:
    """``value`` with every absolute path in its strings made relative to ``folder`` (recursively)."""
    if isinstance(value, str):
        def rel(match: re.Match[str]) -> str:
            path, tail = match.group(1), match.group(2)
            return os.path.relpath(path, folder) + tail
        return re.sub(r"(?<![\w.:/])(/[^\s'\"<>,;()]*[^\s'\"<>,;().])([.,;)]?)", rel, value)
    if isinstance(value, dict):
        return {k: _relative_paths(v, folder) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_relative_paths(v, folder) for v in value]
    return value


def _is_network(name: str) -> bool:
    """Whether corrector ``name`` is trained by LM-BR epochs (the affine maps are not; a name
    outside the registry may be)."""
    from vodrnn.drnn.correctors import CORRECTORS, make_corrector

    return name not in CORRECTORS or "epochs" in make_corrector(name).get_params()


def _header(config: dict[str, Any], correctors: list[str], skipped: Mapping[str, str],
            notes: list[str], with_index: bool) -> list[Block]:
    split = config.get("split")
    split_name = split.get("name") if isinstance(split, dict) else split
    vo = config.get("vo") if isinstance(config.get("vo"), dict) else {}
    scale = config.get("scale_source") or vo.get("scale_source")
    training = config.get("training") if isinstance(config.get("training"), dict) else {}
    run = config.get("run") if isinstance(config.get("run"), dict) else {}
    networks = any(_is_network(c) for c in correctors)
    facts = [f"configuration '{config['name']}'" if config.get("name") else "",
             f"split '{split_name}'" if split_name else "",
             f"VO detector {vo['detector']}" if vo.get("detector") else "",
             f"VO scale: {scale}" if scale else "",
             f"networks trained for at most {training['epochs']} epochs"
             + (f" from seed {training['seed']}" if training.get("seed") is not None else "")
             if training.get("epochs") and networks else "",
             config.get("code") or (f"vodrnn {config['version']}" if config.get("version") else ""),
             f"run started {run['started']}, reported {run['reported']} (UTC)"
             if run.get("started") and run.get("reported") else ""]
    links = [("results.json", "results.json"), ("report.md", "report.md")]
    if with_index:
        links.append(("index.html", "index.html"))
    blocks: list[Block] = [Paragraph("; ".join(f for f in facts if f) + ". Files:", tuple(links))]
    blocks += [Paragraph(n.removeprefix("warning: "), kind="warning") if n.startswith("warning: ") else Paragraph(n)
               for n in notes]
    if correctors:
        blocks.append(Paragraph("Correctors: " + "; ".join(f"{c}: {corrector_label(c)}" for c in correctors)
                                + ". Every corrector changes the VO's rotation increments only; each "
                                  "step keeps the VO's translation in the frame of the camera it arrives "
                                  "at. Every RMSE "
                                  "counts the part's first frame, where each trajectory starts at the "
                                  "ground-truth pose (error 0)."))
    if skipped:
        by_reason: dict[str, list[str]] = {}
        for c, reason in skipped.items():
            by_reason.setdefault(reason, []).append(c)
        blocks.append(Paragraph("Not run: " + "; ".join(f"{', '.join(cs)} ({reason})"
                                                        for reason, cs in by_reason.items()) + "."))
    return blocks


#: The shipped paper split's name: a configuration that gives its split by this name alone
#: (``split = "paper"``, or a table without parts, as older callers pass it) has the paper's parts.
PAPER_SPLIT_NAME = "paper"


def _is_paper(split: Any) -> bool:
    """Whether the configuration's ``split`` has the paper's parts (its Table I is shown beside
    ours): by its parts where it gives them (:func:`~vodrnn.splits.is_paper_split`), else by name."""
    if isinstance(split, str):
        return split == PAPER_SPLIT_NAME
    if isinstance(split, Mapping) and "train" not in split and "test" not in split:
        return split.get("name") == PAPER_SPLIT_NAME
    return is_paper_split(split)


def _content(test_parts: dict, summ: dict, training: Mapping[str, Any], figures: dict, correctors: list[str],
             shown: list[str], config: dict[str, Any], skipped: Mapping[str, str], notes: list[str],
             markdown: bool) -> list[Block]:
    paper = _is_paper(config.get("split"))
    blocks = _header(config, correctors, skipped, notes, with_index=markdown)
    blocks += [Heading("Test parts"), _parts_table(test_parts), *_negligible_note(test_parts)]
    if summ:
        blocks += [Heading("Summary"), _summary_table(summ)]
    training_blocks = _training_blocks(training, correctors, config.get("split"))
    if training_blocks:
        blocks += [Heading("Training"), *training_blocks]
    for c in correctors:
        blocks += [Heading(f"Table I: {c} against the plain VO"), Paragraph(f"{c}: {corrector_label(c)}."),
                   _table_i(test_parts, c, paper), *_cancelling_note(test_parts, c)]
    blocks += [Heading("KITTI devkit errors"), _devkit_table(test_parts, shown)]
    blocks.append(Heading("Figures"))
    drawn = ", ".join(shown) if shown else "no corrector"
    best = len(shown) == 1 and shown[0] == best_corrector(summ)
    why = f" ({_why_best(summ, shown[0])})" if best else ""
    blocks.append(Paragraph(f"Drawn: the ground truth (grey band), the VO and {drawn}{why}. Linked below each part: "
                            "their KITTI devkit errors against segment length and speed (each part evaluated "
                            "on its own, as in the devkit table; a part shorter than 100 m has none) and, where "
                            "more correctors ran, a figure with every "
                            "corrector. Frame axes: the dataset's frame numbers."))
    for name, (images, linked) in figures.items():
        p = test_parts[name]
        blocks += [Heading(f"Sequence {name}, {_frames_text(p)} ({p['distance_m']:.0f} m)", 3),
                   Figures(tuple(images), tuple(linked))]
    return blocks


def write_report(folder: PathLike, parts: list[PartResult], training: dict[str, Any],
                 config: dict[str, Any], title: str = "vodrnn experiment",
                 notes: list[str] | None = None, *, skipped: Mapping[str, str] | None = None,
                 trajectory_correctors: Sequence[str] | None = None) -> dict[str, Any]:
    """Write ``results.json``, ``report.md``, ``index.html`` and the figures; return the results dict.

    Parameters
    ----------
    folder : the report folder; every path written in the report is relative to it.
    parts : the test parts, each with the same trajectories (``"vo"`` and the correctors).
    training : per corrector, its training record (stored in results.json).
    config : the experiment configuration as a dict; used: ``name``, ``split``
        (:func:`~vodrnn.splits.split_table`, or the name "paper" alone; the parts of the paper's
        split put its Table I beside ours), ``vo.detector``, ``scale_source``
        (or ``vo.scale_source``: where the VO's translation scale comes from), ``training.epochs``,
        ``code`` (:func:`vodrnn.provenance.describe`) or else ``version``, ``training.seed``, ``run``
        (``started``; ``reported`` is set to the time the files are written).
    notes : sentences for the header (absolute paths in them are made relative).
    skipped : corrector -> why it was not run, listed in the header.
    trajectory_correctors : the correctors drawn in the main figures beside the VO (default:
        the one with the largest mean rotation RMSE reduction); every corrector is drawn
        in a linked figure per part.
    """
    folder = Path(folder)
    config = _relative_paths(config, folder.resolve())
    notes = _relative_paths(list(notes or []), folder.resolve())
    skipped = dict(skipped or {})
    evaluations = {p.name: {n: evaluate(p.gt, T) for n, T in p.trajectories.items()} for p in parts}  # once
    test_parts = {p.name: part_metrics(p, evaluations[p.name]) for p in parts}
    correctors = [n for n in parts[0].trajectories if n != BASELINE] if parts else []
    summ = summary(test_parts, correctors)
    if trajectory_correctors is None:
        best = best_corrector(summ)
        shown = [best] if best else []
    else:
        shown = list(trajectory_correctors)
        unknown = [c for c in shown if c not in correctors]
        if unknown:
            raise InputError(f"trajectory_correctors {unknown}: not among the correctors {correctors}")
    # the correctors drawn beside the VO take the first (clearest) colours
    colours = _colours([BASELINE, *shown, *(c for c in correctors if c not in shown)])
    figures = {p.name: _figures(folder, p, shown, colours, evaluations[p.name]) for p in parts}
    drawn = {folder / rel for images, linked in figures.values() for _, rel in (*images, *linked)}
    for stale in (folder / "figures").glob("*.png"):  # of parts an earlier report had: not this one's
        if stale not in drawn:
            stale.unlink()
    if isinstance(config.get("run"), dict):  # the figures took their time: the report is of now
        config["run"]["reported"] = utc_timestamp()
    results = {"test_parts": test_parts, "summary": summ, "training": training, "config": config,
               "skipped": skipped}
    write_json_atomic(folder / "results.json", results)
    for name, markdown in (("report.md", True), ("index.html", False)):
        blocks = _content(test_parts, summ, training, figures, correctors, shown, config, skipped, notes, markdown)
        render = pages.to_markdown if markdown else pages.to_html
        write_text_atomic(folder / name, render(title, blocks))
    return results


# --- terminal tables -----------------------------------------------------------------------------

def _columns(cells: Sequence[str], widths: Sequence[int]) -> str:
    return "  " + " ".join(f"{c:>{w}}" for c, w in zip(cells, widths))


def format_table(results: Mapping[str, Any]) -> str:
    """Plain-text Table I of every corrector (for the terminal), units in the headings."""
    test_parts = results["test_parts"]
    heads = ["seq", "frames", "rot corr [deg]", "rot VO [deg]", "red.", "trans corr [m]", "trans VO [m]",
             "red.", "dist [m]"]
    lines = []
    for c, s in results["summary"].items():
        rows = [[cell.text for cell in r] for r in _table_i(test_parts, c, paper=False).rows]
        widths = [max(len(r[i]) for r in [heads, *rows]) for i in range(len(heads))]
        lines += ["", f"{c}: {corrector_label(c)}",
                  f"  reduction of the rotation RMSE, mean over the parts {s['mean_rot_reduction_percent']:+.1f} %, "
                  f"of the translation RMSE {s['mean_trans_reduction_percent']:+.1f} % "
                  f"({s['parts_rot_improved']}/{s['parts']} parts better in rotation, "
                  f"{s['parts_trans_improved']}/{s['parts']} in translation)",
                  _columns(heads, widths), *(_columns(r, widths) for r in rows),
                  "  (the mean row: the mean of each column)"]
        flagged = [f"{name} ({_gains(p, c)})" for name, p in test_parts.items() if cancelling(p, c)]
        if flagged:
            lines.append(f"  {'part' if len(flagged) == 1 else 'parts'} {', '.join(flagged)}: lower RMSE but a "
                         f"worse per-frame orientation error than the VO: the integrated gain comes from "
                         f"errors cancelling")
    skipped = results.get("skipped") or {}
    lines += [f"{c}: not run ({reason})" for c, reason in skipped.items()]
    return "\n".join(lines).lstrip("\n")
