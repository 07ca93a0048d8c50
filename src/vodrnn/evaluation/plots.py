"""Figures of trajectories and their errors, written as PNG (matplotlib, no display needed)."""

from __future__ import annotations

import os
from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from vodrnn.evaluation.metrics import SEGMENT_LENGTHS, SegmentErrors  # noqa: E402
from vodrnn.fileio import atomic_path  # noqa: E402

PathLike = str | os.PathLike[str]

#: Colours per trajectory name, so that a figure set reads the same everywhere.
_GT_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2, "zorder": 10}  # on top


def _save(fig: plt.Figure, path: PathLike) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_trajectories(path: PathLike, gt: NDArray[np.float64],
                      estimates: Mapping[str, NDArray[np.float64]], title: str = "") -> None:
    """Top view (x right, z forward) of the ground truth and named estimates, poses (N, 4, 4) [m]."""
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(gt[:, 0, 3], gt[:, 2, 3], label="ground truth", **_GT_STYLE)
    for name, T in estimates.items():
        ax.plot(T[:, 0, 3], T[:, 2, 3], label=name, linewidth=1.2)
    ax.plot(gt[0, 0, 3], gt[0, 2, 3], "ko", markersize=4, label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    _save(fig, path)


def plot_segment_errors(path: PathLike, segments: Mapping[str, SegmentErrors], title: str = "") -> None:
    """Devkit errors against segment length: translation [%] and rotation [deg/100 m]."""
    fig, (ax_t, ax_r) = plt.subplots(1, 2, figsize=(10, 3.8))
    lengths = np.array(SEGMENT_LENGTHS)
    for name, seg in segments.items():
        t = [100 * np.mean(seg.t_err[seg.length_m == L]) if np.any(seg.length_m == L) else np.nan
             for L in lengths]
        r = [100 * np.degrees(np.mean(seg.r_err[seg.length_m == L])) if np.any(seg.length_m == L)
             else np.nan for L in lengths]
        ax_t.plot(lengths, t, "o-", label=name)
        ax_r.plot(lengths, r, "o-", label=name)
    ax_t.set_xlabel("segment length [m]")
    ax_t.set_ylabel("translation error [%]")
    ax_r.set_xlabel("segment length [m]")
    ax_r.set_ylabel("rotation error [deg/100 m]")
    for ax in (ax_t, ax_r):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    _save(fig, path)


def plot_error_over_frames(path: PathLike, frames: NDArray[np.int64],
                           errors: Mapping[str, NDArray[np.float64]], ylabel: str,
                           title: str = "", log: bool = False) -> None:
    """One error curve per name against the frame index (e.g. translation error [m])."""
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for name, err in errors.items():
        ax.plot(frames[: len(err)], err, label=name, linewidth=1.0)
    ax.set_xlabel("frame")
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    _save(fig, path)
