"""The VO stage: every requested sequence of a source through the VO, cached in the run folder.

A log is reused when the fingerprint in its header matches the source's identity
for the frames and the VO configuration (:mod:`vodrnn.run.cache`); otherwise the
sequence's VO job runs (in parallel, through :func:`vodrnn.parallel.run_jobs`), and
its log and trajectory are written here, in the calling process, so that a job
may run anywhere.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from vodrnn.datasets.kitti import write_poses
from vodrnn.errors import InputError
from vodrnn.frames import FrameRange
from vodrnn.parallel import run_jobs
from vodrnn.provenance import source_digest
from vodrnn.run.cache import Notice, changes_text, fingerprint, stale_reason, tell
from vodrnn.run.layout import RunFolder
from vodrnn.run.sources import Source, VOJob
from vodrnn.vo.config import VOConfig
from vodrnn.vo.log import VOLog

#: ``progress(sequence, done, total)``: frames done in one sequence.
SequenceProgress = Callable[[str, int, int], None]
#: A run is "mostly failed" when more than this fraction of its frame pairs lost the VO.
LOST_WARNING = 0.5


def vo_worker(job: VOJob, report: Callable[[int, int], None] | None) -> VOLog:
    """Run one VO job (in a worker process): ``job.run``, e.g. its images through the VO."""
    return job.run(report)


def _cached(folder: RunFolder, seq: str, key: str, described: dict[str, Any],
            notice: Notice | None, redo: str) -> VOLog | None:
    """The log of ``seq`` in ``folder`` if its fingerprint is ``key``, else None (with a notice
    naming what differs from ``described``, the fingerprinted ``{"source": ..., "vo": ...}``,
    and ending in ``redo``, what is done instead)."""
    path = folder.log(seq)
    if not path.exists():
        return None
    try:
        log = VOLog.load(path)
    except InputError as exc:
        tell(notice, f"{exc}; {redo}")
        return None
    if log.header.get("fingerprint") != key:
        changed = changes_text({"source": log.header.get("source"), "vo": log.header.get("config")}, described)
        why = stale_reason(log.header.get("code"), f"made with {changed}" if changed else
                           "made from other images, frames or VO options")
        tell(notice, f"{path}: {why}; {redo}")
        return None
    return log


#: A ground-truth step below this [m] is a standstill.
STANDING_STEP_M = 0.01


def lost_frames_notice(seq: str, log: VOLog) -> str | None:
    """A warning when the VO lost most frame pairs of ``log`` (legal, but mostly failed), or when
    most pairs showed no parallax, else None.

    A pair where the VO saw no parallax (DEGENERATE) and the car stood (a step of 0 by the
    camera-height scale's standstill, or a ground-truth step under :data:`STANDING_STEP_M`) is
    not lost: the VO keeps the rotation of its pure-rotation fit there.  Pairs without matches
    (black frames) are lost whether the car moved or not.  Most pairs standing by the
    camera-height scale alone is said too: without ground truth a frozen feed (repeated
    images) looks the same."""
    from vodrnn.vo.log import FrameStatus
    from vodrnn.vo.scale import ScaleSource

    source = np.asarray(log.scale_source)
    still = (source == ScaleSource.STANDSTILL) | ((source == ScaleSource.GROUND_TRUTH)
                                                   & (np.asarray(log.scale) < STANDING_STEP_M))
    standing = still & (np.asarray(log.status) == FrameStatus.DEGENERATE)
    lost = int((~log.ok & ~standing).sum())
    if len(log) and lost > LOST_WARNING * len(log):
        return (f"warning: {seq}: the VO lost {lost} of {len(log)} frame pairs (too few matches or a "
                "degenerate motion: black, textureless or duplicate images?); their motion is the "
                "previous frame's")
    unconfirmed = int((standing & (source == ScaleSource.STANDSTILL)).sum())  # no ground truth says so
    if len(log) and unconfirmed > LOST_WARNING * len(log):
        return (f"warning: {seq}: {unconfirmed} of {len(log)} frame pairs show no parallax, taken as the car "
                "standing still (or do the images repeat: a frozen feed?)")
    return None


def run_vo(source: Source, requests: Mapping[str, FrameRange | None], config: VOConfig, folder: RunFolder,
           workers: int | None = None, progress: SequenceProgress | None = None,
           notice: Notice | None = None, cluster: str | None = None) -> dict[str, VOLog]:
    """VO logs of the requested sequences, reused from ``folder`` or made; writes logs and VO poses.

    Parameters
    ----------
    source : where the sequences come from (opened and checked).
    requests : sequence -> frames (None: all); every range is checked before any work.
    config : the VO configuration.
    folder : the run folder (``logs/NN.npz``, ``vo_poses/NN.txt``).
    workers, cluster : parallel jobs (:func:`vodrnn.parallel.run_jobs`).
    progress : ``progress(seq, done, total)`` in this process, as frames complete.
    notice : receives a line for every rebuilt artefact and every mostly failed sequence.

    Returns
    -------
    sequence -> VOLog, in the order of ``requests``.
    """
    spans = {seq: (frames or FrameRange()).resolve(source.n_frames(seq), f"{source.description}, sequence {seq}")
             for seq, frames in requests.items()}
    settings = config.to_dict() if source.runs_vo else {}  # another VO's trajectories: no option of ours
    described = {seq: {"source": source.identity(seq, span), "vo": settings} for seq, span in spans.items()}
    keys = {seq: fingerprint(described[seq]) for seq in spans}
    redo = {seq: f"running the VO on {seq} again" if source.runs_vo else f"reading the trajectory of {seq} again"
            for seq in spans}
    with folder.lock():  # another run writing these logs would mix its files with ours
        logs: dict[str, Any] = {seq: _cached(folder, seq, keys[seq], described[seq], notice, redo[seq])
                                for seq in spans}
        reused = [seq for seq, log in logs.items() if log is not None]
        if reused:
            what = ("VO log" if source.runs_vo else "trajectory log") + ("s" if len(reused) > 1 else "")
            tell(notice, f"{what} of {', '.join(reused)} reused from {folder.root / 'logs'} (the same inputs "
                         "and options)")
        todo = sorted((seq for seq, log in logs.items() if log is None), key=lambda s: -len(spans[s]))
        jobs = {seq: source.vo_job(seq, spans[seq], settings) for seq in todo}  # longest first: load balance
        def keep(seq: str, log: VOLog) -> None:  # on disk as soon as it is done: a stopped run resumes
            log.header["fingerprint"] = keys[seq]
            log.header["code"] = source_digest()
            write_poses(folder.vo_poses(seq), log.trajectory(), log.frames)  # before the log,
            log.save(folder.log(seq))  # which marks the pair as done
            logs[seq] = log

        run_jobs(vo_worker, jobs, workers, progress, cluster=cluster, finished=keep, notice=notice)
        for seq in sorted(logs.keys() - jobs.keys()):
            # a reused log's trajectory is rewritten from it (a few ms): one of an earlier run stopped
            # between the two files, or an edited file, must not stay beside the log
            write_poses(folder.vo_poses(seq), logs[seq].trajectory(), logs[seq].frames)
    for seq, log in logs.items():
        warning = lost_frames_notice(seq, log)
        if warning:
            tell(notice, warning)
    return logs
