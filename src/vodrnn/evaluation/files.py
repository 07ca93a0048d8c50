"""Evaluate trajectory files and folders: the I/O side of :mod:`vodrnn.evaluation.metrics`."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vodrnn.datasets.kitti import read_poses
from vodrnn.datasets.trajectory_files import (no_trajectories, read_trajectory, sequence_file, sequence_names,
                                              unnamed_files)
from vodrnn.errors import InputError
from vodrnn.evaluation.metrics import (Alignment, Evaluation, evaluate, mean_metrics, pooled_segments,
                                       scale_mismatch)
from vodrnn.fileio import write_json_atomic

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class FileEvaluation:
    """Evaluations of several sequences with the alignment used."""

    alignment: Alignment
    sequences: dict[str, Evaluation]
    #: frames of each sequence's ground truth (an estimate may cover fewer: its figures are of those)
    gt_frames: dict[str, int] = field(default_factory=dict)
    #: files of the estimate folder not read (not named NN.txt or NN.tum)
    skipped: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """``{"alignment": ..., "sequences": {"09": {metrics, "segments": n}}, "mean": {metrics},
        "all_segments": {t_rel_percent, r_rel_deg_per_100m, segments}}``.

        ``mean`` is the unweighted mean over the sequences of each figure (a sequence whose figure
        is NaN left out; distance and frames summed); ``all_segments`` holds t_rel and r_rel over
        the devkit segments of every sequence pooled, the KITTI devkit's overall figures.
        """
        per_seq = {name: {**ev.metrics, "segments": len(ev.segments.t_err)} for name, ev in self.sequences.items()}
        return {"alignment": self.alignment.value, "sequences": per_seq, "mean": mean_metrics(per_seq),
                "all_segments": pooled_segments([ev.segments for ev in self.sequences.values()])}


def pair_files(gt: PathLike, est: PathLike, seqs: list[str] | None = None) -> dict[str, tuple[Path, Path]]:
    """Match ground-truth and estimate files: two files, or two folders (GT ``NN.txt``; EST ``NN.txt``
    or ``NN.tum``).

    With folders, every trajectory of ``est`` is evaluated unless ``seqs`` names a subset; with two
    files, ``seqs`` may give the one sequence's label (default: the estimate's file name).
    """
    gt, est = Path(gt), Path(est)
    for p in (gt, est):
        if not p.exists():
            raise InputError(f"{p}: not found")
    if est.is_file() != gt.is_file():
        raise InputError(f"{gt} and {est}: give two pose files or two folders of NN.txt files")
    if est.is_file():
        if seqs and len(seqs) > 1:
            raise InputError(f"--seqs {' '.join(seqs)}: two pose files are one sequence; give one name "
                             "(its label) or two folders")
        return {seqs[0] if seqs else est.stem: (gt, est)}
    names = seqs or sequence_names(est)  # digit names only: not a README.txt
    if not names:
        raise no_trajectories(est)
    pairs = {}
    for name in names:
        g = gt / f"{name}.txt"
        if not g.is_file():
            alike = sorted(p.name for p in gt.glob("*.txt") if p.stem.isdigit() and int(p.stem) == int(name)) \
                if name.isdigit() else []
            hint = f"; the estimate's name must be the ground truth's ({alike[0]})" if alike else ""
            raise InputError(f"{g}: not found (the ground truth of {sequence_file(est, name)}){hint}")
        pairs[name] = (g, sequence_file(est, name))
    return pairs


def evaluate_files(gt: PathLike, est: PathLike, seqs: list[str] | None = None,
                   alignment: Alignment | str = Alignment.NONE, times: PathLike | None = None) -> FileEvaluation:
    """Evaluate trajectory files (see :func:`pair_files`) against ground truth.

    Estimates are read by :func:`~vodrnn.datasets.trajectory_files.read_trajectory` (KITTI 12 or
    13 columns, or TUM); ``times`` is the KITTI root whose ``sequences/NN/times.txt`` dates TUM
    files (NN: the sequence's name or label).  Only the frames an estimate has are evaluated.
    """
    alignment = Alignment(alignment)
    results, gt_frames = {}, {}
    for name, (g, e) in pair_files(gt, est, seqs).items():
        gt_poses = read_poses(g)  # every frame: a ground truth that skips frames is refused
        times_file = None if times is None else Path(times) / "sequences" / name / "times.txt"
        if times_file is not None and times_file.is_dir():
            raise InputError(f"{times_file}: a folder, not the sequence's times.txt")
        try:
            est_file = read_trajectory(e, times_file)
        except InputError as exc:  # a TUM file (named .tum or not) dated by a times.txt that is not there
            if times_file is None or times_file.exists() or not str(exc).startswith(str(times_file)):
                raise
            raise InputError(f"{times_file}: not found (it dates {e}, taken as sequence {name!r}: "
                             "--seqs NN names the sequence of a single file)") from None
        est_file.check_within(len(gt_poses), g)
        if len(est_file.frames) < 2:
            raise InputError(f"{e}: at least two poses are needed")
        try:
            results[name] = evaluate(gt_poses, est_file.poses, est_file.frames, alignment)
        except InputError as exc:  # e.g. an estimate that does not move under a scale alignment
            raise InputError(f"{e}: {exc}") from None
        gt_frames[name] = len(gt_poses)
    skipped = tuple(unnamed_files(Path(est))) if Path(est).is_dir() and not seqs else ()
    return FileEvaluation(alignment=alignment, sequences=results, gt_frames=gt_frames, skipped=skipped)


#: Columns of the terminal table: metric key, heading with its unit.
TABLE_COLUMNS = (("t_rel_percent", "t_rel [%]"), ("r_rel_deg_per_100m", "r_rel [deg/100m]"),
                 ("ate_m", "ATE [m]"), ("rpe_trans_m", "RPE_t [m]"), ("rpe_rot_deg", "RPE_r [deg]"),
                 ("rmse_rot_deg", "RMSE_rot [deg]"), ("rmse_trans_m", "RMSE_t [m]"),
                 ("distance_m", "distance [m]"), ("frames", "frames"))


#: Figures that the devkit segments give, and the relative-pose figures (NaN for want of pairs).
SEGMENT_KEYS, RPE_KEYS = ("t_rel_percent", "r_rel_deg_per_100m"), ("rpe_trans_m", "rpe_rot_deg")


def format_table(result: FileEvaluation) -> str:
    """The figures per sequence, their mean and the devkit's pooled figures as a plain-text table
    (units in the headings), then a note for every figure that is missing or partial."""
    table = result.to_dict()
    width = max(len(label) for _, label in TABLE_COLUMNS) + 1
    several = len(table["sequences"]) > 1
    rows = [*table["sequences"].items(), ("mean", table["mean"])]
    if several:
        rows.append(("all segs", table["all_segments"]))
    first = max(len(name) + 1 for name, _ in rows)
    lines = [f"alignment: {result.alignment.value}",
             f"{'seq':<{first}}" + "".join(f"{label:>{width}}" for _, label in TABLE_COLUMNS)]
    for name, metrics in rows:
        cells = ["" if key not in metrics else f"{metrics[key]:.0f}" if key == "frames" else f"{metrics[key]:.4f}"
                 for key, _ in TABLE_COLUMNS]
        lines.append(f"{name:<{first}}" + "".join(f"{c:>{width}}" for c in cells))
    if several:
        lines.append("(mean: of the sequences' figures, distance and frames summed; all segs: t_rel and r_rel "
                     f"over the {table['all_segments']['segments']} devkit segments of every sequence pooled, "
                     "the KITTI devkit's overall figures)")
    return "\n".join(lines + _notes(result, table))


def _notes(result: FileEvaluation, table: dict) -> list[str]:
    """Why a figure is NaN, what a mean leaves out, and estimates that cover part of their sequence."""
    notes = []
    if result.skipped:
        notes.append(f"note: not read from the estimate folder: {', '.join(result.skipped)} (a folder's "
                     "trajectories are NN.txt or NN.tum; --seqs NAME reads NAME.txt)")
    for name, ev in result.sequences.items():
        m = ev.metrics
        n_gt = result.gt_frames.get(name)
        if n_gt is not None and m["frames"] < n_gt:
            if np.array_equal(ev.frames, np.arange(len(ev.frames))):
                notes.append(f"warning: {name}: the estimate stops at frame {len(ev.frames) - 1} of the {n_gt} "
                             "ground-truth frames (a truncated file, or another sequence's ground truth?); its "
                             "figures are of those frames")
            else:
                notes.append(f"note: {name}: the estimate has {m['frames']:.0f} of the {n_gt} frames; its figures "
                             "are of those")
        ratio = None if result.alignment.scales else scale_mismatch(ev.gt[:, :3, 3], ev.est[:, :3, 3])
        if ratio == 0.0:  # no scale to fit: the scaling alignments refuse it
            notes.append(f"warning: {name}: the estimate does not move (all its positions are equal)")
        elif ratio is not None:
            notes.append(f"warning: {name}: the estimate's path is {ratio:.2f} times the ground truth's over the "
                         "same frames (a trajectory known only up to scale?): its translation figures are "
                         "unaligned; --align scale (or scale_7dof, 7dof) scales it")
        if not np.isfinite(m["t_rel_percent"]):
            notes.append(f"note: {name}: no devkit segment (100-800 m of path from a frame 0, 10, 20, ... "
                         f"to a frame, both with an estimate; path {m['distance_m']:.0f} m): t_rel, r_rel undefined")
        if not np.isfinite(m["rpe_trans_m"]):
            notes.append(f"note: {name}: no two consecutive frames with an estimate: RPE undefined")
    if len(result.sequences) > 1:
        for keys, what in ((SEGMENT_KEYS, "t_rel, r_rel"), (RPE_KEYS, "RPE_t, RPE_r")):
            left_out = [n for n, m in table["sequences"].items() if not np.isfinite(m[keys[0]])]
            if left_out and len(left_out) < len(table["sequences"]):
                notes.append(f"note: the mean of {what} is over {len(table['sequences']) - len(left_out)} of the "
                             f"{len(table['sequences'])} sequences (without {', '.join(left_out)})")
    return notes


def write_json(path: PathLike, result: FileEvaluation) -> None:
    """Write :meth:`FileEvaluation.to_dict` as indented JSON, atomically."""
    write_json_atomic(path, result.to_dict())


def write_plots(folder: PathLike, result: FileEvaluation) -> list[Path]:
    """Per sequence: ``NN_trajectory.png`` (top view and height) and ``NN_segments.png`` (the
    devkit's errors against segment length and speed); returns the paths."""
    from vodrnn.evaluation import plots  # matplotlib costs 0.5 s to import: only when plotting

    folder = Path(folder)
    written = []
    for name, ev in result.sequences.items():
        traj, seg = folder / f"{name}_trajectory.png", folder / f"{name}_segments.png"
        title = f"sequence {name} (alignment: {result.alignment.value})"
        plots.plot_trajectories(traj, ev.gt, {"estimate": ev.est}, title=title, frames=ev.frames)
        plots.plot_segment_errors(seg, {"estimate": ev.segments}, title=title)
        written += [traj, seg]
    return written
