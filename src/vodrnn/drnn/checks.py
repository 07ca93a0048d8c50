"""Checks of the arrays given to a corrector's ``fit`` and ``predict`` (one message for each mistake).

Rows are frames, columns the inputs: X (M, D) with the VO's rotation increment [rad] in its
first three columns (and the feature-motion moments after them), Y (M, 3) the ground-truth
increments [rad] (a network of other outputs takes other columns).  A mistake here would
otherwise surface as an IndexError deep inside, a LAPACK message printed on stdout, or, worst, a
silently broadcast answer of the wrong shape.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Fewest training rows a corrector is fitted on.
MIN_ROWS = 2


class NotFittedError(ValueError, AttributeError):
    """``predict`` or ``save`` of a corrector that has not been fitted (as scikit-learn names it)."""


def _matrix(A: ArrayLike, name: str, what: str) -> FloatArray:
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2:
        hint = "; one frame is X[None, :]" if A.ndim == 1 else ""
        raise ValueError(f"{what}: {name} must be 2-D (frames, columns), got shape {A.shape}{hint}")
    if not np.all(np.isfinite(A)):
        row = int(np.flatnonzero(~np.all(np.isfinite(A), axis=1))[0])
        raise ValueError(f"{what}: {name} has a non-finite value in row {row}")
    return A


def training_arrays(X: ArrayLike, Y: ArrayLike, what: str, min_columns: int = 3) -> tuple[FloatArray, FloatArray]:
    """X (M, D >= ``min_columns``) and Y (M, O), finite, M >= :data:`MIN_ROWS`; ValueError otherwise."""
    X, Y = _matrix(X, "X", what), _matrix(Y, "Y", what)
    if len(X) != len(Y):
        raise ValueError(f"{what}: X has {len(X)} rows but Y {len(Y)}")
    if len(X) < MIN_ROWS:
        raise ValueError(f"{what}: needs at least {MIN_ROWS} training rows, got {len(X)}")
    if X.shape[1] < min_columns:
        raise ValueError(f"{what}: X needs at least {min_columns} columns, got {X.shape[1]}")
    return X, Y


def row_labels(labels: ArrayLike | None, rows: int, name: str, what: str) -> NDArray[Any] | None:
    """``labels`` (M,) of the ``rows`` training rows (``groups``, ``folds``) as an array, or None;
    ValueError unless it is 1-D with one label a row."""
    if labels is None:
        return None
    L = np.asarray(labels)
    if L.ndim != 1 or len(L) != rows:
        raise ValueError(f"{what}: {name} must have one label a row of X, {rows}, got shape {L.shape}")
    return L


def validation_folds(folds: NDArray[Any], Y: FloatArray, what: str) -> None:
    """ValueError unless leave-one-fold-out validation can run on ``folds`` (M,) of targets Y
    (M, O): Y holds the rotation increments (O = 3; the shrink blends them with the VO's), and
    leaving out any one fold keeps :data:`MIN_ROWS` rows to train on."""
    if Y.shape[1] != 3:
        raise ValueError(f"{what}: validation shrinks towards the VO's rotation increments, so Y needs "
                         f"3 columns, got {Y.shape[1]}")
    names, counts = np.unique(folds, return_counts=True)
    kept = len(folds) - counts  # rows left to train on when each fold is held out
    if len(names) > 1 and kept.min() < MIN_ROWS:
        raise ValueError(f"{what}: leaving fold {names[kept.argmin()]} out for validation keeps {kept.min()} "
                         f"training row(s), fewer than {MIN_ROWS}: give more rows or fewer, larger folds")


def integer(value: Any, name: str, minimum: int) -> int:
    """``value`` as an int (an integral number, not a bool) of at least ``minimum``; ValueError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def non_negative(value: Any, name: str) -> float:
    """``value`` as a finite float >= 0; ValueError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def _as_given(values: Any, out: tuple[Any, ...]) -> tuple[Any, ...]:
    """``values`` itself where it already is the tuple ``out`` (equal entries of the same types), else
    ``out``: a corrector's ``__init__`` then stores the very object it was given, as
    ``sklearn.base.clone`` requires (a model file's JSON lists still become tuples)."""
    same = type(values) is tuple and values == out and all(type(a) is type(b) for a, b in zip(values, out))
    return values if same else out


def integers(values: Any, name: str, minimum: int) -> tuple[int, ...]:
    """A sequence of integers, each >= ``minimum``, as a tuple (``values`` itself if it is one);
    ValueError otherwise."""
    return _as_given(values, tuple(integer(v, f"{name} entry", minimum) for v in values))


def time_constants(values: Any, name: str) -> tuple[float, ...]:
    """Time constants [frames] of a causal exponential mean (``a = 1 / tau`` in (0, 1]) as a tuple
    of floats (``values`` itself if it is one), each finite and >= 1; ValueError otherwise."""
    out = tuple(non_negative(t, f"{name} entry") for t in values)
    if any(t < 1.0 for t in out):  # c_k = (1 - 1/tau) c_{k-1} + xi_{k-1} / tau
        raise ValueError(f"{name} time constants must be >= 1 frame, got {list(out)}")
    return _as_given(values, out)


def columns(values: Any, name: str) -> tuple[int, ...]:
    """Column indices (non-empty, each an integer >= 0) as a tuple (``values`` itself if it is one);
    ValueError otherwise."""
    out = integers(values, name, 0)
    if not out:
        raise ValueError(f"{name} must name at least one column")
    return out


def input_array(X: ArrayLike, what: str, columns: int, exact: bool = False) -> FloatArray:
    """X (M, D), finite, with D == ``columns`` (``exact``) or D >= ``columns``; ValueError otherwise."""
    X = _matrix(X, "X", what)
    if X.shape[1] < columns or (exact and X.shape[1] != columns):
        need = f"{columns}" if exact else f"at least {columns}"
        raise ValueError(f"{what}: X needs {need} columns (as in training), got {X.shape[1]}")
    return X


def require_fitted(model: Any, attribute: str) -> None:
    """:class:`NotFittedError` unless ``model`` has ``attribute`` (set by its ``fit``)."""
    if not hasattr(model, attribute):
        raise NotFittedError(f"{getattr(model, 'name', type(model).__name__)} is not fitted: call fit(X, Y) first")
