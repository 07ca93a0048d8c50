"""Trajectory metrics: KITTI devkit segment errors, ATE, RPE and the paper's RMSEs.

Pure functions on arrays, no I/O.  The semantics follow the KITTI odometry devkit
and the widely used kitti-odom-eval toolbox, in double precision: the figures agree
with the double-precision tools (kitti-odom-eval, evo) to rounding and with the
devkit's C++ program, which keeps distances, errors and sums in single precision, to
about 1e-4 relative (ORB-SLAM2's 00: r_rel 8.6e-5; a float path distance ends a few
segments one frame later; ``acos`` in float is coarse near 0):

1. Both trajectories are expressed relative to the first *estimated* frame
   (``T_0^-1 T_k`` for the estimate and for the ground truth at that frame).
2. An optional alignment of the estimate (:class:`Alignment`).
3. Segment errors: for every first frame 0, 10, 20, ... and every length 100 ..
   800 m of ground-truth path, the last frame is the first whose path distance
   exceeds start + length; the error pose is
   ``E = (T_est,f^-1 T_est,l)^-1 (T_gt,f^-1 T_gt,l)``; segments whose first or
   last frame has no estimate are skipped.  ``t_rel`` is the mean of |t_E| / length,
   ``r_rel`` the mean of angle(E) / length.
4. ATE: RMSE of the position differences; RPE: mean over consecutive frame pairs
   of the translation norm and angle of ``(T_gt,k^-1 T_gt,k+1)^-1 (T_est,k^-1 T_est,k+1)``,
   the angle from the rotation vector (kitti-odom-eval's trace formula gives about 1 %
   less at ORB-SLAM2's 0.06 deg a frame: it loses that much to the rounding of pose files).

General matrix inverses are used (as the devkit does), not the rigid-body shortcut:
published files are rounded to 9 digits, and small rotation errors computed through
``acos`` are sensitive to that difference.

The paper's ``rmse_rot_deg`` and ``rmse_trans_m`` are computed on the trajectories
of step 1 *without* alignment, whatever ``alignment`` is (the paper aligns nothing);
``rmse_trans_m`` therefore equals ``ate_m`` when ``alignment`` is ``none``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vodrnn.errors import InputError
from vodrnn.evaluation.alignment import Alignment
from vodrnn.geometry import check_poses, matrix_to_rotvec, rotation_angle, umeyama

FloatArray = NDArray[np.float64]

#: Segment lengths of the KITTI devkit [m].
SEGMENT_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
#: A segment starts every this many frames.
SEGMENT_STEP = 10
#: The devkit's frame period [s] (KITTI's 10 Hz), from which it computes a segment's speed.
FRAME_PERIOD_S = 0.1
#: Centres [m/s] of the devkit's speed bins; a segment counts in every bin within
#: :data:`SPEED_HALF_WIDTH_MPS` of its speed.
SPEED_BINS_MPS = tuple(float(v) for v in range(2, 25, 2))
SPEED_HALF_WIDTH_MPS = 2.0
#: The devkit plots a length or speed only where at least this many segments fall in it.
MIN_SEGMENTS_PER_BIN = 3


@dataclass(frozen=True)
class SegmentErrors:
    """Devkit segment errors, one entry a segment.

    Attributes
    ----------
    first_frame : (S,) int, length_m : (S,) segment length [m],
    t_err : (S,) translation error per metre [m/m], r_err : (S,) rotation error per metre [rad/m],
    speed_mps : (S,) the devkit's speed [m/s]: the nominal length over the time of the frames
        first to last inclusive at :data:`FRAME_PERIOD_S`, whatever the file's own timestamps.
    """

    first_frame: NDArray[np.int64]
    length_m: FloatArray
    t_err: FloatArray
    r_err: FloatArray
    speed_mps: FloatArray


@dataclass(frozen=True)
class Evaluation:
    """Result of :func:`evaluate` for one sequence.

    Attributes
    ----------
    metrics : dict of the figures (keys in :data:`METRIC_KEYS`).
    frames : (M,) frame indices evaluated.
    gt, est : (M, 4, 4) ground truth and aligned estimate of those frames, relative to the first.
    segments : the devkit segment errors.
    """

    metrics: dict[str, float]
    frames: NDArray[np.int64]
    gt: FloatArray
    est: FloatArray
    segments: SegmentErrors


METRIC_KEYS = ("t_rel_percent", "r_rel_deg_per_100m", "ate_m", "rpe_trans_m", "rpe_rot_deg",
               "rmse_rot_deg", "rmse_trans_m", "distance_m", "frames")


def path_distances(positions: ArrayLike) -> FloatArray:
    """Cumulative path length [m] along positions (N, 3), starting at 0."""
    p = np.asarray(positions, dtype=np.float64)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


#: An estimate whose path is more than this factor longer or shorter than the ground truth's is
#: likely known only up to scale (a monocular VO without metric scale): the tools say so.
SCALE_MISMATCH_FACTOR = 1.25
#: Below this ground-truth path [m] the ratio says nothing (a metric VO's jitter over a standstill).
SCALE_MISMATCH_MIN_PATH_M = 50.0


def scale_mismatch(gt_positions: ArrayLike, est_positions: ArrayLike) -> float | None:
    """The estimate's path length over the ground truth's, both (N, 3) [m] at the same frames,
    where it lies outside [1/F, F] (F = :data:`SCALE_MISMATCH_FACTOR`); None where it lies inside
    or the ground truth's path is under :data:`SCALE_MISMATCH_MIN_PATH_M`."""
    gt_path = path_distances(gt_positions)[-1]
    if not gt_path >= SCALE_MISMATCH_MIN_PATH_M:
        return None
    ratio = float(path_distances(est_positions)[-1] / gt_path)
    return ratio if not 1.0 / SCALE_MISMATCH_FACTOR <= ratio <= SCALE_MISMATCH_FACTOR else None


def _rebase(T: FloatArray, origin: FloatArray) -> FloatArray:
    return np.linalg.inv(origin) @ T


def align(gt: FloatArray, est: FloatArray, alignment: Alignment | str) -> FloatArray:
    """Align estimated poses (M, 4, 4) T_wc [m] to ground-truth poses (M, 4, 4) T_wc [m] of the same frames.

    The fit uses the positions [m] alone (:class:`Alignment`); :func:`evaluate` passes both
    trajectories relative to the first estimated frame.

    Returns
    -------
    (M, 4, 4) the aligned estimate, a copy: unchanged for ``none``; positions times the scale s
    for ``scale`` and ``scale_7dof`` (rotations unchanged); for ``6dof`` and ``7dof``, ``A @ T``
    after scaling the positions by s, A = [R | t] of the Umeyama fit (s = 1 for ``6dof``).

    Raises
    ------
    InputError
        A scaling alignment of an estimate that does not move (no scale can be fitted).
    """
    alignment = Alignment(alignment)
    est = est.copy()
    if alignment is Alignment.NONE:
        return est
    p_est, p_gt = est[:, :3, 3], gt[:, :3, 3]
    if alignment is not Alignment.SE3 and not np.any(np.ptp(p_est, axis=0) > 0):
        raise InputError(f"alignment {alignment.value}: the estimate does not move (all its positions are "
                         "equal), so no scale can be fitted; use --align none or 6dof")
    if alignment is Alignment.SCALE:
        est[:, :3, 3] *= np.sum(p_est * p_gt) / np.sum(p_est**2)
        return est
    R, t, s = umeyama(p_est, p_gt, with_scale=alignment is not Alignment.SE3)
    est[:, :3, 3] *= s
    if alignment is not Alignment.SCALE_7DOF:
        A = np.eye(4)
        A[:3, :3], A[:3, 3] = R, t
        est = A @ est
    return est


def segment_errors(gt_full: FloatArray, est_full: FloatArray, present: NDArray[np.bool_],
                   lengths: tuple[float, ...] = SEGMENT_LENGTHS,
                   step: int = SEGMENT_STEP) -> SegmentErrors:
    """KITTI devkit segment errors.

    Parameters
    ----------
    gt_full : (N, 4, 4) ground truth T_wc [m] of every frame of the sequence.
    est_full : (N, 4, 4) estimate T_wc [m], any value where ``present`` is False.  Only
        relative poses enter, so neither trajectory's world frame matters.
    present : (N,) bool, frames that have an estimate.
    lengths : segment lengths [m] of ground-truth path.
    step : a segment starts every ``step`` frames.

    Returns
    -------
    SegmentErrors
        One entry per segment whose first and last frame have an estimate (segments that run
        past the last frame are dropped), ordered by first frame, then length: ``t_err`` =
        |t_E| / length [m/m], ``r_err`` = angle(E) / length [rad/m] (the devkit's trace
        formula), ``speed_mps`` [m/s].
    """
    dist = path_distances(gt_full[:, :3, 3])
    first = np.arange(0, len(gt_full), step)
    firsts, lens, lasts = [], [], []
    for length in lengths:
        # dist is non-decreasing: the first index whose distance exceeds start + length
        last = np.searchsorted(dist, dist[first] + length, side="right")
        ok = last < len(dist)
        ok[ok] &= present[first[ok]] & present[last[ok]]
        firsts.append(first[ok])
        lasts.append(last[ok])
        lens.append(np.full(ok.sum(), length))
    f, l, L = np.concatenate(firsts), np.concatenate(lasts), np.concatenate(lens)
    order = np.lexsort((L, f))  # the devkit's order: by first frame, then length
    f, l, L = f[order], l[order], L[order]
    d_gt = np.linalg.inv(gt_full[f]) @ gt_full[l]
    d_est = np.linalg.inv(est_full[f]) @ est_full[l]
    E = np.linalg.inv(d_est) @ d_gt
    return SegmentErrors(first_frame=f.astype(np.int64), length_m=L,
                         t_err=np.linalg.norm(E[:, :3, 3], axis=1) / L,
                         r_err=rotation_angle(E[:, :3, :3]) / L,
                         speed_mps=L / (FRAME_PERIOD_S * (l - f + 1)))


@dataclass(frozen=True)
class BinnedErrors:
    """Mean segment errors per length or speed bin, as the devkit writes them for its plots.

    Attributes
    ----------
    centre : (B,) bin centres [m] or [m/s], only bins holding at least
        :data:`MIN_SEGMENTS_PER_BIN` segments, ascending.
    t_rel_percent : (B,) mean translation error [%]; r_rel_deg_per_100m : (B,) mean rotation
        error [deg/100 m]; count : (B,) segments in each bin.
    """

    centre: FloatArray
    t_rel_percent: FloatArray
    r_rel_deg_per_100m: FloatArray
    count: NDArray[np.int64]


def binned_errors(segments: SegmentErrors, by: str) -> BinnedErrors:
    """The devkit's error curves: by ``"length"`` (segments within 1 m of each of
    :data:`SEGMENT_LENGTHS`) or by ``"speed"`` (within :data:`SPEED_HALF_WIDTH_MPS` of each of
    :data:`SPEED_BINS_MPS`; bins overlap, so one segment may count twice), keeping the bins with
    at least :data:`MIN_SEGMENTS_PER_BIN` segments (``saveErrorPlots`` of the devkit)."""
    if by == "length":
        centres, values, half = np.array(SEGMENT_LENGTHS), segments.length_m, 1.0
    elif by == "speed":
        centres, values, half = np.array(SPEED_BINS_MPS), segments.speed_mps, SPEED_HALF_WIDTH_MPS
    else:
        raise ValueError(f"by must be 'length' or 'speed', not {by!r}")
    member = np.abs(values[None, :] - centres[:, None]) < half
    count = member.sum(axis=1)
    keep = count >= MIN_SEGMENTS_PER_BIN
    member, count = member[keep], count[keep]
    return BinnedErrors(centre=centres[keep].astype(np.float64),
                        t_rel_percent=100.0 * (member @ segments.t_err) / count,
                        r_rel_deg_per_100m=100.0 * np.degrees(member @ segments.r_err) / count,
                        count=count.astype(np.int64))


def orientation_errors(gt: FloatArray, est: FloatArray) -> FloatArray:
    """Per-frame orientation error [rad] (N,) of poses est against gt (N, 4, 4): the angle of
    ``R_gt^T R_est``, whose RMSE is the paper's rotation RMSE.

    A well-conditioned angle (from the rotation vector): the trace formula loses ~0.02 deg to
    the 7-digit rounding of KITTI rotations near zero error.
    """
    return np.linalg.norm(matrix_to_rotvec(np.swapaxes(gt[:, :3, :3], 1, 2) @ est[:, :3, :3]), axis=1)


def evaluate(gt_poses: ArrayLike, est_poses: ArrayLike, est_frames: ArrayLike | None = None,
             alignment: Alignment | str = Alignment.NONE) -> Evaluation:
    """Evaluate an estimated trajectory against the ground truth of its sequence.

    Parameters
    ----------
    gt_poses : (N, 4, 4) ground-truth T_wc of every frame [m].
    est_poses : (M, 4, 4) estimated T_wc [m].
    est_frames : (M,) increasing frame indices of the estimate; default 0..M-1.
    alignment : see :class:`Alignment`.

    Returns
    -------
    Evaluation
        ``metrics`` holds t_rel_percent [%], r_rel_deg_per_100m [deg/100 m], ate_m,
        rpe_trans_m [m], rpe_rot_deg [deg], rmse_rot_deg [deg], rmse_trans_m [m],
        distance_m (GT path from the first to the last evaluated frame, through
        every frame between, also those without an estimate) and frames (count).
    """
    gt_all, est = check_poses(gt_poses, "gt_poses"), check_poses(est_poses, "est_poses")
    if est_frames is not None and not np.all(np.asarray(est_frames) == np.round(np.asarray(est_frames))):
        raise ValueError("est_frames: frame indices must be whole numbers")
    frames = np.arange(len(est)) if est_frames is None else np.asarray(est_frames, dtype=np.int64)
    if len(frames) != len(est) or len(est) < 2:
        raise ValueError(f"need >= 2 estimated poses with one frame index each, got "
                         f"{len(est)} poses and {len(frames)} indices")
    if frames.min() < 0 or frames.max() >= len(gt_all) or np.any(np.diff(frames) <= 0):
        raise ValueError(f"estimated frame indices must increase within 0..{len(gt_all) - 1}")
    gt_full = _rebase(gt_all, gt_all[frames[0]])
    est = _rebase(est, est[0])
    gt = gt_full[frames]
    est_aligned = align(gt, est, alignment)

    est_full = np.repeat(np.eye(4)[None], len(gt_full), axis=0)
    est_full[frames] = est_aligned
    present = np.zeros(len(gt_full), dtype=bool)
    present[frames] = True
    seg = segment_errors(gt_full, est_full, present)

    pair = np.flatnonzero(np.diff(frames) == 1)
    rel_gt = np.linalg.inv(gt[pair]) @ gt[pair + 1]
    rel_est = np.linalg.inv(est_aligned[pair]) @ est_aligned[pair + 1]
    rel_err = np.linalg.inv(rel_gt) @ rel_est

    rot_err = orientation_errors(gt, est)
    metrics = {
        "t_rel_percent": 100.0 * float(np.mean(seg.t_err)) if len(seg.t_err) else float("nan"),
        "r_rel_deg_per_100m": float(np.degrees(np.mean(seg.r_err)) * 100.0) if len(seg.r_err) else float("nan"),
        "ate_m": float(np.sqrt(np.mean(np.sum((gt[:, :3, 3] - est_aligned[:, :3, 3]) ** 2, axis=1)))),
        "rpe_trans_m": float(np.mean(np.linalg.norm(rel_err[:, :3, 3], axis=1))) if len(pair) else float("nan"),
        # the rotation vector's norm: the devkit's trace formula (kept for the segments) loses accuracy
        # to the rounding of pose files, most on frames of small error; measured on ORB-SLAM2's 00 it
        # gives 0.05896 deg, 6.3e-4 deg (1.05 %) below the rotation vector's 0.05958 deg
        "rpe_rot_deg": float(np.degrees(np.mean(np.linalg.norm(matrix_to_rotvec(rel_err[:, :3, :3]), axis=1))))
        if len(pair) else float("nan"),
        "rmse_rot_deg": float(np.degrees(np.sqrt(np.mean(rot_err**2)))),
        "rmse_trans_m": float(np.sqrt(np.mean(np.sum((gt[:, :3, 3] - est[:, :3, 3]) ** 2, axis=1)))),
        "distance_m": float(path_distances(gt_full[frames[0]:frames[-1] + 1, :3, 3])[-1]),
        "frames": len(frames),
    }
    return Evaluation(metrics=metrics, frames=frames, gt=gt, est=est_aligned, segments=seg)


def pooled_segments(segments: list[SegmentErrors]) -> dict[str, float]:
    """The devkit's overall figures: t_rel [%] and r_rel [deg/100 m] over the segments of every
    sequence pooled (``evaluate_odometry.cpp``'s total), and their count."""
    t = np.concatenate([s.t_err for s in segments]) if segments else np.zeros(0)
    r = np.concatenate([s.r_err for s in segments]) if segments else np.zeros(0)
    return {"t_rel_percent": 100.0 * float(np.mean(t)) if len(t) else float("nan"),
            "r_rel_deg_per_100m": 100.0 * float(np.degrees(np.mean(r))) if len(r) else float("nan"),
            "segments": int(len(t))}


def mean_metrics(per_sequence: dict[str, dict[str, float]]) -> dict[str, float]:
    """Unweighted mean of each metric over sequences (NaNs ignored; frames and distance summed)."""
    out: dict[str, float] = {}
    for key in METRIC_KEYS:
        values = np.array([m[key] for m in per_sequence.values()], dtype=np.float64)
        if key == "frames":
            out[key] = int(values.sum())
        elif key == "distance_m":
            out[key] = float(values.sum())
        else:
            finite = values[np.isfinite(values)]
            out[key] = float(finite.mean()) if finite.size else float("nan")
    return out
