"""Evaluate trajectory files and folders: the I/O side of :mod:`vodrnn.evaluation.metrics`."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from vodrnn.datasets.kitti import read_pose_file, read_poses
from vodrnn.errors import InputError
from vodrnn.evaluation.metrics import Alignment, Evaluation, evaluate, mean_metrics
from vodrnn.fileio import write_json_atomic

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class FileEvaluation:
    """Evaluations of several sequences with the alignment used."""

    alignment: Alignment
    sequences: dict[str, Evaluation]
    #: frames of each sequence's ground truth (an estimate may cover fewer: its figures are of those)
    gt_frames: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """``{"alignment": ..., "sequences": {"09": {metrics}}, "mean": {metrics}}``."""
        per_seq = {name: ev.metrics for name, ev in self.sequences.items()}
        return {"alignment": self.alignment.value, "sequences": per_seq, "mean": mean_metrics(per_seq)}


def pair_files(gt: PathLike, est: PathLike, seqs: list[str] | None = None) -> dict[str, tuple[Path, Path]]:
    """Match ground-truth and estimate files: two files, or two folders of ``NN.txt``.

    With folders, every ``NN.txt`` of ``est`` is evaluated unless ``seqs`` names a subset.
    """
    gt, est = Path(gt), Path(est)
    for p in (gt, est):
        if not p.exists():
            raise InputError(f"{p}: not found")
    if est.is_file() != gt.is_file():
        raise InputError(f"{gt} and {est}: give two pose files or two folders of NN.txt files")
    if est.is_file():
        return {seqs[0] if seqs else est.stem: (gt, est)}
    names = seqs or sorted(p.stem for p in est.glob("*.txt") if p.stem.isdigit())  # not a README.txt
    if not names:
        raise InputError(f"{est}: no NN.txt pose files")
    pairs = {}
    for name in names:
        g, e = gt / f"{name}.txt", est / f"{name}.txt"
        for p in (g, e):
            if not p.is_file():
                raise InputError(f"{p}: not found")
        pairs[name] = (g, e)
    return pairs


def evaluate_files(gt: PathLike, est: PathLike, seqs: list[str] | None = None,
                   alignment: Alignment | str = Alignment.NONE) -> FileEvaluation:
    """Evaluate pose files (see :func:`pair_files`) against ground truth."""
    alignment = Alignment(alignment)
    results, gt_frames = {}, {}
    for name, (g, e) in pair_files(gt, est, seqs).items():
        gt_poses = read_poses(g)
        est_file = read_pose_file(e)
        if est_file.frames[-1] >= len(gt_poses):
            raise InputError(f"{e}: frame {est_file.frames[-1]} is beyond the {len(gt_poses)} "
                             f"ground-truth poses of {g}")
        if len(est_file.frames) < 2:
            raise InputError(f"{e}: at least two poses are needed")
        results[name] = evaluate(gt_poses, est_file.poses, est_file.frames, alignment)
        gt_frames[name] = len(gt_poses)
    return FileEvaluation(alignment=alignment, sequences=results, gt_frames=gt_frames)


#: Columns of the terminal table: metric key, heading with its unit.
TABLE_COLUMNS = (("t_rel_percent", "t_rel [%]"), ("r_rel_deg_per_100m", "r_rel [deg/100m]"),
                 ("ate_m", "ATE [m]"), ("rpe_trans_m", "RPE_t [m]"), ("rpe_rot_deg", "RPE_r [deg]"),
                 ("rmse_rot_deg", "RMSE_rot [deg]"), ("rmse_trans_m", "RMSE_t [m]"),
                 ("distance_m", "distance [m]"), ("frames", "frames"))


def format_table(result: FileEvaluation) -> str:
    """The figures per sequence and their mean as a plain-text table, units in the headings."""
    table = result.to_dict()
    width = max(len(label) for _, label in TABLE_COLUMNS) + 1
    first = max([6, *(len(name) + 1 for name in table["sequences"])])
    lines = [f"alignment: {result.alignment.value}",
             f"{'seq':<{first}}" + "".join(f"{label:>{width}}" for _, label in TABLE_COLUMNS)]
    for name, metrics in [*table["sequences"].items(), ("mean", table["mean"])]:
        cells = [f"{metrics[key]:>{width}.0f}" if key == "frames" else f"{metrics[key]:>{width}.4f}"
                 for key, _ in TABLE_COLUMNS]
        lines.append(f"{name:<{first}}" + "".join(cells))
    for name, ev in result.sequences.items():
        n_gt = result.gt_frames.get(name)
        if n_gt is not None and ev.metrics["frames"] < n_gt:
            lines.append(f"note: {name}: the estimate has {ev.metrics['frames']:.0f} of the {n_gt} frames; "
                         "its figures are of those")
    return "\n".join(lines)


def write_json(path: PathLike, result: FileEvaluation) -> None:
    """Write :meth:`FileEvaluation.to_dict` as indented JSON, atomically."""
    write_json_atomic(path, result.to_dict())


def write_plots(folder: PathLike, result: FileEvaluation) -> list[Path]:
    """Per sequence: ``NN_trajectory.png`` (top view) and ``NN_segments.png``; returns the paths."""
    from vodrnn.evaluation import plots  # matplotlib costs 0.5 s to import: only when plotting

    folder = Path(folder)
    written = []
    for name, ev in result.sequences.items():
        traj, seg = folder / f"{name}_trajectory.png", folder / f"{name}_segments.png"
        plots.plot_trajectories(traj, ev.gt, {"estimate": ev.est},
                                title=f"sequence {name} ({result.alignment.value} alignment)")
        plots.plot_segment_errors(seg, {"estimate": ev.segments}, title=f"sequence {name}")
        written += [traj, seg]
    return written
