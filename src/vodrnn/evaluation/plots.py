"""Figures of trajectories and their errors, written as PNG (matplotlib, no display needed)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from vodrnn.evaluation.metrics import SegmentErrors, binned_errors, path_distances  # noqa: E402
from vodrnn.fileio import atomic_path  # noqa: E402

PathLike = str | os.PathLike[str]

#: The ground truth: a wide light band under the estimates, so that one lying on it stays visible.
_GT_STYLE = {"color": "0.72", "linewidth": 4.0, "zorder": 0, "solid_capstyle": "round"}


def _save(fig: plt.Figure, path: PathLike) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)


#: A stretch between two poses more than this many times the median frame step apart (frames
#: without an estimate: lost tracking) breaks a curve instead of being drawn as a straight chord.
GAP_FACTOR = 10


def _gap_breaks(frames: NDArray[np.int64] | None) -> NDArray[np.intp]:
    """Indices i where a curve through poses i and i+1 crosses a gap (see :data:`GAP_FACTOR`)."""
    if frames is None or len(frames) < 3:
        return np.zeros(0, dtype=np.intp)
    step = np.diff(np.asarray(frames))
    return np.flatnonzero(step > max(1, GAP_FACTOR * np.median(step)))


def _broken(values: NDArray[np.float64], breaks: NDArray[np.intp]) -> NDArray[np.float64]:
    """``values`` (N,) as a float array with a NaN after each index in ``breaks`` (matplotlib breaks a line there)."""
    return np.insert(np.asarray(values, dtype=np.float64), breaks + 1, np.nan)


def plot_trajectories(path: PathLike, gt: NDArray[np.float64],
                      estimates: Mapping[str, NDArray[np.float64]], title: str = "",
                      colours: Mapping[str, str] | None = None,
                      frames: NDArray[np.int64] | None = None) -> None:
    """Top view (x right, z forward) and height profile of the ground truth and named estimates.

    Poses (N, 4, 4) T_wc [m] in the world frame of the ground truth (KITTI's: the camera of the
    sequence's first frame, y down; a test part that starts later is drawn where it lies in it).
    Under the top view, the height (-y) against the distance driven along the ground truth: a drift
    up or down, which the top view cannot show, is often most of a monocular VO's position error.
    ``colours`` maps an estimate's name to a matplotlib colour (default: the colour cycle).
    ``frames`` (N,): the dataset frame of each pose (of ``gt`` and of every estimate); where the
    estimates skip a stretch (:data:`GAP_FACTOR`), the curves break there (default: no break).
    """
    colours = colours or {}
    breaks = _gap_breaks(frames)
    fig, (ax, ax_h) = plt.subplots(2, 1, figsize=(6, 8.4), gridspec_kw={"height_ratios": [3, 1]})
    driven = path_distances(gt[:, :3, 3])
    ax.plot(_broken(gt[:, 0, 3], breaks), _broken(gt[:, 2, 3], breaks), label="ground truth", **_GT_STYLE)
    ax_h.plot(_broken(driven, breaks), _broken(-gt[:, 1, 3], breaks), **_GT_STYLE)
    for name, T in estimates.items():
        n = min(len(T), len(driven))
        cut = breaks[breaks < n - 1]
        ax.plot(_broken(T[:n, 0, 3], cut), _broken(T[:n, 2, 3], cut), label=name, linewidth=1.4,
                color=colours.get(name))
        ax_h.plot(_broken(driven[:n], cut), _broken(-T[:n, 1, 3], cut), linewidth=1.4, color=colours.get(name))
    ax.plot(gt[0, 0, 3], gt[0, 2, 3], "ko", markersize=4, label="start")
    ax.set_xlabel("x [m] (right of the sequence's first camera)")
    ax.set_ylabel("z [m] (ahead of the sequence's first camera)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    ax_h.set_xlabel("distance driven along the ground truth [m]")
    ax_h.set_ylabel("height -y [m]")
    for a in (ax, ax_h):
        a.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def plot_segment_errors(path: PathLike, segments: Mapping[str, SegmentErrors], title: str = "",
                        colours: Mapping[str, str] | None = None) -> None:
    """The devkit's four error plots: translation [%] and rotation [deg/100 m] against segment
    length (top) and against speed [km/h] (bottom).

    The points are :func:`binned_errors`'s (a bin needs at least 3 segments, as in the devkit);
    each curve's legend gives its number of segments; the error axes start at 0.
    ``colours`` maps a name to a matplotlib colour (default: the colour cycle).
    """
    colours = colours or {}
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.4))
    for row, by in enumerate(("length", "speed")):
        for name, seg in segments.items():
            b = binned_errors(seg, by)
            x = b.centre if by == "length" else 3.6 * b.centre
            style = {"label": f"{name} ({len(seg.t_err)} segments)", "color": colours.get(name)}
            axes[row, 0].plot(x, b.t_rel_percent, "o-", **style)
            axes[row, 1].plot(x, b.r_rel_deg_per_100m, "o-", **style)
        for ax in axes[row]:
            ax.set_xlabel("segment length [m]" if by == "length" else "speed [km/h]")
    for ax_t, ax_r in axes:
        ax_t.set_ylabel("translation error [%]")
        ax_r.set_ylabel("rotation error [deg/100 m]")
    for ax in axes.ravel():
        top = max((np.max(line.get_ydata()) for line in ax.lines if len(line.get_ydata())), default=np.nan)
        if np.isfinite(top) and top > 0:
            ax.set_ylim(0, 1.1 * top)
        if not np.isfinite(top):  # say so rather than show empty axes
            ax.text(0.5, 0.5, "no bin with 3 or more devkit segments\n(segments are 100-800 m of path)",
                    transform=ax.transAxes, ha="center", va="center", color="0.4")
            ax.set_xticks([])
            ax.set_yticks([])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


@dataclass(frozen=True)
class ErrorPanel:
    """One axis of :func:`plot_errors_over_frames`: named curves against dataset frame numbers."""

    frames: NDArray[np.int64]
    errors: Mapping[str, NDArray[np.float64]]
    ylabel: str
    log: bool = False


def plot_errors_over_frames(path: PathLike, panels: Sequence[ErrorPanel], title: str = "",
                            colours: Sequence[str] | None = None) -> None:
    """Stacked error axes sharing the frame axis (the dataset's frame numbers).

    ``colours``: one matplotlib colour per curve of a panel, in its order (default: the cycle).
    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.9 * len(panels)), sharex=True, squeeze=False)
    for ax, panel in zip(axes[:, 0], panels):
        for i, (name, err) in enumerate(panel.errors.items()):
            ax.plot(panel.frames[: len(err)], err, label=name, linewidth=1.0,
                    color=colours[i] if colours else None)
        ax.set_ylabel(panel.ylabel)
        if panel.log:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("dataset frame")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    _save(fig, path)
