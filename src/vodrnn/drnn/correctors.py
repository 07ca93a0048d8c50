"""The family of rotation-increment correctors: one interface, one training path.

Every corrector maps the per-frame DRNN inputs X (M, 11) = [xi_vo (3), moments (8)]
(:mod:`vodrnn.drnn.inputs`) to a corrected increment (M, 3) [rad] and has the
:class:`Corrector` protocol: ``name`` (its registry key, set by :func:`make_corrector`
and nowhere else), ``get_params()`` (hyper-parameters, JSON-serialisable, with
``input_columns``: the columns of X it reads, None = all), ``fit(X, Y, groups=None,
progress=None) -> self`` setting ``fit_info_`` (a dict with at least ``status``,
``message`` and ``epochs``), ``predict(X)``, ``save(path)``; it is read back by
:func:`load_corrector`.

Registry (:data:`CORRECTORS`, build one with :func:`make_corrector`):

``drnn``
    The paper's network: 11-30-3, logsig, min-max scaling, per-frame LM-BR.
``drnn_robust``
    The same with robust (percentile, clipped) input scaling.
``drnn3``
    The same network on the rotation increment alone (3-30-3).
``drnn_drift``
    Robust scaling and the drift-aware objective: per-frame residuals plus window
    sums over W = 10 and 50 frames (:mod:`vodrnn.drnn.model`).
``affine``
    Least-squares affine map of the 3-vector, xi = A xi_vo + b: the baseline.
``affine_robust``
    The same map fitted with a Cauchy loss, so that rare gross VO failures in the
    training data do not decide it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from vodrnn.drnn import _store
from vodrnn.drnn.lmbr import Progress
from vodrnn.drnn.model import DRNN, KIND as MLP_KIND
from vodrnn.errors import InputError

FloatArray = NDArray[np.float64]
AFFINE_KIND = "affine"
ROTATION_COLUMNS = (0, 1, 2)
#: Hyper-parameters a run may set for every network (``[training]``); the others belong to the name.
TRAINING_PARAMS = ("epochs", "seed", "hidden", "activation")


class Corrector(Protocol):
    """What every corrector offers."""

    name: str
    fit_info_: dict[str, Any]

    def get_params(self) -> dict[str, Any]: ...

    def fit(self, X: ArrayLike, Y: ArrayLike, groups: ArrayLike | None = None,
            progress: Progress | None = None) -> "Corrector": ...

    def predict(self, X: ArrayLike) -> FloatArray: ...

    def save(self, path: str | os.PathLike[str]) -> None: ...


class AffineCorrector:
    """Least-squares affine correction ``y = A x_sel + b`` of chosen input columns.

    ``loss="linear"`` is ordinary least squares.  ``loss="cauchy"`` fits the same map
    with scipy's Cauchy loss, whose scale is 1.4826 x the median absolute residual,
    taken first from the ordinary fit and then once more from the robust one: a few
    gross VO failures (degrees, against hundredths of a degree for the rest) otherwise
    decide the whole fit.  (Huber's loss, whose influence does not fall off, left
    three times the gain error in the test.)

    Attributes after :meth:`fit`: ``coef_`` (D_sel + 1, O), the stacked ``[A^T; b]``.
    """

    def __init__(self, input_columns: tuple[int, ...] = ROTATION_COLUMNS, name: str = "affine",
                 loss: str = "linear") -> None:
        if loss not in ("linear", "cauchy"):
            raise ValueError(f"loss must be 'linear' or 'cauchy', got {loss!r}")
        self.input_columns = tuple(int(c) for c in input_columns)
        self.name = name
        self.loss = loss

    def get_params(self) -> dict[str, Any]:
        """Hyper-parameters as given to ``__init__`` (JSON-serialisable)."""
        return {"input_columns": list(self.input_columns), "name": self.name, "loss": self.loss}

    def _design(self, X: ArrayLike) -> FloatArray:
        Xs = np.asarray(X, dtype=np.float64)[:, list(self.input_columns)]
        return np.hstack([Xs, np.ones((len(Xs), 1))])

    def fit(self, X: ArrayLike, Y: ArrayLike, groups: ArrayLike | None = None,
            progress: Progress | None = None) -> "AffineCorrector":
        """Solve the (robust) linear least-squares problem (``groups`` is not used: no windows here)."""
        D, Y = self._design(X), np.asarray(Y, dtype=np.float64)
        coef = np.linalg.lstsq(D, Y, rcond=None)[0]
        if self.loss == "cauchy":
            shape = coef.shape
            jac = np.kron(D, np.eye(shape[1]))  # d(D C - Y).ravel() / d C.ravel()
            for _ in range(2):  # the second pass takes its scale from the robust residuals
                scale = 1.4826 * float(np.median(np.abs(D @ coef - Y)))
                coef = least_squares(lambda c: (D @ c.reshape(shape) - Y).ravel(), coef.ravel(),
                                     jac=lambda c: jac, loss="cauchy", f_scale=max(scale, 1e-12)).x.reshape(shape)
        self.coef_ = coef
        self.fit_info_ = {"status": 0, "message": f"{self.loss} least squares solved", "epochs": 1,
                          "samples": len(D)}
        if progress is not None:
            progress(1, 1)
        return self

    def predict(self, X: ArrayLike) -> FloatArray:
        return self._design(X) @ self.coef_

    def save(self, path: str | os.PathLike[str]) -> None:
        header = {"kind": AFFINE_KIND, "name": self.name, "input_columns": list(self.input_columns),
                  "n_out": int(self.coef_.shape[1]), "loss": self.loss}
        _store.save_model(path, header, {"coef": self.coef_})

    @classmethod
    def from_arrays(cls, path: str | os.PathLike[str], header: dict[str, Any],
                    arrays: dict[str, FloatArray]) -> "AffineCorrector":
        try:
            model = cls(tuple(header["input_columns"]), str(header["name"]), str(header.get("loss", "linear")))
            n_out = int(header["n_out"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: bad affine-corrector header ({exc})") from None
        _store.require(path, arrays, {"coef": (len(model.input_columns) + 1, n_out)})
        model.coef_ = arrays["coef"]
        model.fit_info_ = {"status": 0, "message": "loaded", "epochs": 1, "samples": 0}
        return model


#: Registry: name -> factory of a fresh corrector; :func:`make_corrector` gives it its name.
CORRECTORS: dict[str, Callable[..., Corrector]] = {
    "drnn": lambda **kw: DRNN(**kw),
    "drnn_robust": lambda **kw: DRNN(normalisation="robust", **kw),
    "drnn3": lambda **kw: DRNN(input_columns=ROTATION_COLUMNS, **kw),
    "drnn_drift": lambda **kw: DRNN(normalisation="robust", windows=(10, 50), **kw),
    "affine": lambda name, **kw: AffineCorrector(name=name),
    "affine_robust": lambda name, **kw: AffineCorrector(name=name, loss="cauchy"),
}


def make_corrector(name: str, **options: Any) -> Corrector:
    """A fresh corrector from the registry, named by its key; ``options`` (e.g. ``epochs``) go to DRNNs."""
    try:
        factory = CORRECTORS[name]
    except KeyError:
        raise ValueError(f"unknown corrector {name!r}; choose from {', '.join(CORRECTORS)}") from None
    return factory(name=name, **options)


def uses_moments(corrector: Corrector) -> bool:
    """Whether ``corrector`` reads the feature moments (columns beyond the rotation increment)."""
    columns = corrector.get_params().get("input_columns")
    return columns is None or not set(columns) <= set(ROTATION_COLUMNS)


def describe_fit(fit_info: dict[str, Any]) -> str:
    """Why a fit stopped, in words for people: ``converged: mu above 1e10 at epoch 1094``."""
    status, epochs = fit_info.get("status"), fit_info.get("epochs")
    message = str(fit_info.get("message", "fitted"))
    if status == 2:  # lmbr's mu_max, which DRNN keeps at its default
        return f"converged: mu above 1e10 at epoch {epochs}"
    if status == 1:
        return f"converged: gradient below min_grad at epoch {epochs}"
    if status == 0 and message.startswith("maximum"):
        return f"ran all {epochs} epochs"
    return message


def load_corrector(path: str | os.PathLike[str], expected: str | None = None) -> Corrector:
    """Read any corrector written by its ``save``; a wrong or corrupted file is an :class:`InputError`.

    The name stored in the file must be a registry key and the model must be what
    that key builds (same class and hyper-parameters but for the training options
    ``epochs``, ``seed``, ``hidden``, ``activation``); with ``expected``, the name
    must also be that one.
    """
    header, arrays = _store.load_model(path)
    kind = header.get("kind")
    if kind == MLP_KIND:
        model: Corrector = DRNN.from_arrays(path, header, arrays)
    elif kind == AFFINE_KIND:
        model = AffineCorrector.from_arrays(path, header, arrays)
    else:
        raise InputError(f"{path}: unknown model kind {kind!r}")
    if model.name not in CORRECTORS:
        raise InputError(f"{path}: model named {model.name!r}, not a known corrector ({', '.join(CORRECTORS)})")
    if expected is not None and model.name != expected:
        raise InputError(f"{path}: holds a {model.name!r} model, expected {expected!r}")
    params = model.get_params()
    fresh = make_corrector(model.name, **{k: params[k] for k in TRAINING_PARAMS if k in params})
    if type(fresh) is not type(model) or fresh.get_params() != params:
        raise InputError(f"{path}: model named {model.name!r} is not what that corrector builds")
    return model
