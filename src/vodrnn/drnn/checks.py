"""Checks of the arrays given to a corrector's ``fit`` and ``predict`` (one message for each mistake).

Rows are frames, columns the inputs: X (M, D) with the VO's rotation increment [rad] in its
first three columns (and the feature-motion moments after them), Y (M, 3) the ground-truth
increments [rad] (a network of other outputs takes other columns).  A mistake here would
otherwise surface as an IndexError deep inside, a LAPACK message printed on stdout, or, worst, a
silently broadcast answer of the wrong shape.
"""

from __future__ import annotations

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
