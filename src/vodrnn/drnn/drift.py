"""What every corrector needs to target integrated drift: objectives, robust weights, validation.

* :func:`residual_operator`: the sparse row operator S of the weighted drift objective,
  ``r = S (f(X) - Y)``: per-frame rows ``sqrt(w_k)`` stacked with window rows that sum
  ``w_k e_k`` over non-overlapping windows of W frames (:func:`~vodrnn.drnn.model.window_matrix`,
  scaled by ``1/sqrt(W)`` so white errors keep their variance while a bias b weighs
  ``sqrt(W) b``, as it does in the integrated orientation).  Frame weights w come from
  :func:`cauchy_weights` (iteratively reweighted least squares), so a frame with w = 0
  leaves its window sums too.
* :func:`cauchy_weights`: IRLS weights of the Cauchy loss, ``1 / (1 + (|e_k| / c)^2)``
  with ``c = 2.385 sigma`` (95 % efficiency at the normal) and the robust scale
  ``sigma = 1.4826 median |e_k|``.
* :func:`ewma_context`: a causal slowly varying state of the VO increments.
* :func:`integrated_rmse` and :func:`validate_shrink`: leave-one-sequence-out scores on
  the integrated orientation, and the choice of how far a corrector may move away from
  the plain VO (``xi = xi_vo + s (f(X) - xi_vo)``, s in :data:`SHRINKS`): the s of the
  largest held-out reduction, averaged over folds weighted by their frames (the smaller s
  on ties), so s = 0 (the identity) when
  no correction helps on average.  (Requiring no held-out sequence to get worse left
  s = 0 on every real VO tried: sequences differ too much for that.)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

from vodrnn.drnn.model import window_matrix
from vodrnn.geometry import matrix_to_rotvec, rotvec_to_matrix

FloatArray = NDArray[np.float64]
CAUCHY_C = 2.385
#: Candidate shrink factors of :func:`validate_shrink`.
SHRINKS = (0.0, 0.25, 0.5, 0.75, 1.0)


def cauchy_weights(E: ArrayLike) -> FloatArray:
    """IRLS weights (M,) in (0, 1] of residual rows E (M, O) for the Cauchy loss."""
    r = np.linalg.norm(np.asarray(E, dtype=np.float64).reshape(len(E), -1), axis=1)
    sigma = 1.4826 * float(np.median(r))
    if sigma <= 0:
        return np.ones(len(r))
    return 1.0 / (1.0 + (r / (CAUCHY_C * sigma)) ** 2)


def residual_operator(groups: ArrayLike, windows: tuple[int, ...], window_weight: float,
                      weights: ArrayLike | None = None) -> sp.csr_matrix | None:
    """Row operator S of the weighted drift objective (module docstring); None = plain LS."""
    g = np.asarray(groups)
    if weights is None and not windows:
        return None
    w = np.ones(len(g)) if weights is None else np.asarray(weights, dtype=np.float64)
    blocks = [sp.diags(np.sqrt(w), format="csr")]
    if windows and window_weight > 0:
        blocks.append(window_matrix(g, windows, window_weight) @ sp.diags(w))
    return sp.vstack(blocks, format="csr")


def ewma_context(xi: ArrayLike, taus: tuple[float, ...], groups: ArrayLike | None = None) -> FloatArray:
    """Causal context (M, 3 len(taus)): exponentially weighted means of the *previous* increments.

    For time constant tau [frames], ``c_k = (1 - a) c_{k-1} + a xi_{k-1}``, ``a = 1 / tau``,
    ``c_0 = 0``: row k uses rows before k only, and restarts where ``groups`` changes.
    """
    xi = np.asarray(xi, dtype=np.float64)
    g = np.zeros(len(xi), dtype=np.int64) if groups is None else np.asarray(groups)
    out = np.zeros((len(xi), 3 * len(taus)))
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]]) if len(g) else np.zeros(0, int)
    for s, e in zip(starts, np.r_[starts[1:], len(g)]):
        prev = np.vstack([np.zeros((1, 3)), xi[s:e - 1]])
        for j, tau in enumerate(taus):
            a = 1.0 / tau
            out[s:e, 3 * j:3 * j + 3] = lfilter([a], [1.0, a - 1.0], prev, axis=0)
    return out


def _cumulative(R: FloatArray) -> FloatArray:
    """Running products ``R_0 R_1 ... R_k`` (M, 3, 3), by a log2(M)-step parallel scan."""
    out = R.copy()
    d = 1
    while d < len(out):
        out[d:] = out[:-d] @ out[d:]
        d *= 2
    return out


def integrated_rmse(xi: ArrayLike, xi_gt: ArrayLike) -> float:
    """RMSE [rad] of the orientation integrated from increments xi (M, 3) against xi_gt (M, 3)."""
    R, R_gt = _cumulative(rotvec_to_matrix(xi)), _cumulative(rotvec_to_matrix(xi_gt))
    err = np.linalg.norm(matrix_to_rotvec(np.swapaxes(R_gt, 1, 2) @ R), axis=1)
    return float(np.sqrt(np.mean(err ** 2)))


FitPredict = Callable[[NDArray[np.bool_], NDArray[np.bool_]], FloatArray]


def fold_groups(groups: ArrayLike, folds: ArrayLike) -> NDArray[np.int64]:
    """(M,) segment labels that change wherever ``groups`` or ``folds`` changes.

    The rows of a fold's training set that lie on both sides of its held-out block are then
    two segments: no window sum or causal context runs across the rows held out.
    """
    g, f = np.asarray(groups, dtype=np.int64), np.asarray(folds, dtype=np.int64)
    change = np.r_[False, (g[1:] != g[:-1]) | (f[1:] != f[:-1])]
    return np.cumsum(change)


def loso_predictions(fit_predict: FitPredict, folds: ArrayLike) -> dict[int, FloatArray]:
    """Held-out predictions per fold: ``fit_predict(train_mask, test_mask)`` for each fold label.

    Empty with fewer than two folds (nothing to hold out).
    """
    f = np.asarray(folds)
    if len(np.unique(f)) < 2:
        return {}
    return {int(k): fit_predict(f != k, f == k) for k in np.unique(f)}


def fold_reductions(xi_vo: FloatArray, Y: FloatArray, folds: ArrayLike,
                    predictions: dict[int, FloatArray], shrink: float = 1.0) -> FloatArray:
    """Relative reduction (K,) of :func:`integrated_rmse` vs the VO on each held-out fold."""
    f = np.asarray(folds)
    out = []
    for k, pred in predictions.items():
        rows = f == k
        base = integrated_rmse(xi_vo[rows], Y[rows])
        corr = integrated_rmse(xi_vo[rows] + shrink * (pred - xi_vo[rows]), Y[rows])
        out.append(1.0 - corr / base if base > 0 else 0.0)
    return np.asarray(out)


def validate_shrink(xi_vo: FloatArray, Y: FloatArray, folds: ArrayLike,
                    predictions: dict[int, FloatArray]) -> tuple[float, dict[str, list[float]]]:
    """The shrink factor s (module docstring) and the held-out reductions for every candidate.

    A fold's reduction is the fraction (not a percentage) ``1 - rmse_corrected / rmse_vo`` of
    :func:`integrated_rmse` on its rows (:func:`fold_reductions`): 0.1 is 10 % less integrated
    orientation error than the VO, negative is worse.  A candidate's score is the mean of its
    fold reductions weighted by the folds' frame counts (a short part should not weigh as much
    as a long one); the largest score wins, the smaller s on ties (to 1e-6).
    Without held-out predictions (fewer than two folds) nothing is validated: s = 1.

    Parameters
    ----------
    xi_vo : (M, 3) VO rotation increments [rad]; Y : (M, 3) ground-truth increments [rad].
    folds : (M,) fold label of each row.
    predictions : fold label -> (rows of that fold, 3) held-out corrected increments [rad]
        (:func:`loso_predictions`).

    Returns
    -------
    s : the chosen shrink, one of :data:`SHRINKS`.
    table : ``f"{s:g}"`` -> the fold reductions (in the order of ``predictions``) of every
        candidate s, and ``"score"`` -> the candidates' scores in :data:`SHRINKS` order;
        ``{}`` when nothing was validated.
    """
    if not predictions:
        return 1.0, {}
    f = np.asarray(folds)
    sizes = np.array([np.sum(f == k) for k in predictions], dtype=np.float64)
    table = {f"{s:g}": fold_reductions(xi_vo, Y, folds, predictions, s).tolist() for s in SHRINKS}
    scores = {key: float(np.average(v, weights=sizes)) for key, v in table.items()}
    best = max(SHRINKS, key=lambda s: (round(scores[f"{s:g}"], 6), -s))
    return best, {**table, "score": [scores[f"{s:g}"] for s in SHRINKS]}
