"""VO over whole sequences with on-disk caching: what ``vodrnn vo`` and the experiment call.

Outputs under ``out_dir``: ``logs/NN.npz`` (:class:`~vodrnn.vo.log.VOLog`) and
``vo_poses/NN.txt`` (the trajectory integrated with the log's scales, ground
truth in the paper protocol, starting at the ground-truth pose of the first
frame; one KITTI line per frame).  A log is reused when its configuration and
frame range match the request.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence as Seq
from pathlib import Path

from vodrnn.datasets.kitti import Sequence, write_poses
from vodrnn.errors import InputError
from vodrnn.parallel import run_jobs
from vodrnn.vo.config import VOConfig
from vodrnn.vo.log import VOLog
from vodrnn.vo.pipeline import MonocularVO

PathLike = str | os.PathLike[str]
#: ``progress(sequence, done, total)``: frames done in one sequence.
SequenceProgress = Callable[[str, int, int], None]


def log_path(out_dir: PathLike, seq: str) -> Path:
    """Where the VO log of ``seq`` lives under ``out_dir``."""
    return Path(out_dir) / "logs" / f"{seq}.npz"


def poses_path(out_dir: PathLike, seq: str) -> Path:
    """Where the VO trajectory (KITTI format) of ``seq`` lives under ``out_dir``."""
    return Path(out_dir) / "vo_poses" / f"{seq}.txt"


def resolve_frames(sequence: Sequence, frames: tuple[int, int | None] | None) -> range:
    """The frame range (A, B) of ``sequence``; B defaults to the end, and B is clipped to it."""
    start, stop = (0, None) if frames is None else frames
    stop = len(sequence) if stop is None else min(stop, len(sequence))
    if not 0 <= start < stop - 1:
        raise InputError(f"{sequence.image_dir}: frames {start}:{stop} select fewer than 2 "
                         f"of the {len(sequence)} images")
    return range(start, stop)


def cached_log(path: Path, sequence: Sequence, config: VOConfig, frames: range) -> VOLog | None:
    """The log at ``path`` if it was made from ``sequence`` with ``config`` on ``frames``, else None."""
    if not path.exists():
        return None
    try:
        log = VOLog.load(path)
    except InputError:
        return None  # unreadable (e.g. interrupted by an older version): run again
    wanted = {"root": str(sequence.root.resolve()), "frames": [frames.start, frames.stop]}
    same = (log.header.get("source") == wanted and log.header.get("sequence") == sequence.name
            and log.header.get("config") == config.to_dict())
    return log if same else None


def run_vo(dataset_root: PathLike, seq: str, config: VOConfig, out_dir: PathLike,
           frames: tuple[int, int | None] | None = None,
           progress: Callable[[int, int], None] | None = None) -> VOLog:
    """Run the VO on one sequence (or reuse the cached log) and write its outputs.

    Parameters
    ----------
    dataset_root : KITTI odometry root (``sequences/``, ``poses/``).
    seq : sequence name, e.g. ``"06"``.
    config : VO configuration.
    out_dir : output folder (``logs/``, ``vo_poses/`` are created).
    frames : (A, B) to run on frames A .. B-1 (B None: to the end); default all.
    progress : ``progress(done, total)`` per frame (not called on a cache hit).

    Returns
    -------
    The VO log (loaded from the cache when it matches).
    """
    sequence = Sequence(dataset_root, seq)
    span = resolve_frames(sequence, frames)
    path = log_path(out_dir, seq)
    log = cached_log(path, sequence, config, span)
    if log is None:
        log = MonocularVO(sequence.calibration, config).run(sequence, progress=progress, frames=span)
        log.save(path)
    write_poses(poses_path(out_dir, seq), log.trajectory())
    return log


def _vo_job(job: tuple, report: Callable[[int, int], None] | None) -> str:
    root, seq, config_dict, out_dir, frames = job
    run_vo(root, seq, VOConfig.from_dict(config_dict), out_dir, frames, report)
    return seq


def run_many(dataset_root: PathLike, seqs: Seq[str], config: VOConfig, out_dir: PathLike,
             frames: tuple[int, int | None] | None = None, workers: int | None = None,
             progress: SequenceProgress | None = None) -> list[str]:
    """Run :func:`run_vo` on several sequences, in parallel processes (one per core by default).

    Sequences are checked up front so that a missing one fails before any work.
    ``progress(seq, done, total)`` is called in this process as frames complete.
    Returns the sequence names.
    """
    for seq in seqs:
        resolve_frames(Sequence(dataset_root, seq), frames)
    jobs = {seq: (os.fspath(dataset_root), seq, config.to_dict(), os.fspath(out_dir), frames) for seq in seqs}
    return list(run_jobs(_vo_job, jobs, workers, progress))
