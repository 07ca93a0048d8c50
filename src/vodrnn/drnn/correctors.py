"""The family of rotation-increment correctors: one interface, one training path.

Every corrector maps the per-frame inputs X (M, D) to a corrected increment (M, 3)
[rad]: X = [xi_vo (3), moments (8)] for VO logs (:mod:`vodrnn.drnn.inputs`), X = xi_vo
(3) for trajectories of any VO (:mod:`vodrnn.trajectories`).  Each has ``name``,
``needs_moments`` (True: it cannot run on trajectories), ``get_params()``,
``fit(X, Y, groups=None, progress=None, folds=None) -> self`` (``folds``: the training
part of each row, for leave-one-sequence-out validation), ``fit_info_``,
``predict(X)`` and ``save(path)``, and is read back by :func:`load_corrector`.

Registry (:data:`CORRECTORS`, build one with :func:`make_corrector`):

``drnn``
    The paper's network: 11-30-3, logsig, min-max scaling, per-frame LM-BR.
``drnn_robust``
    The same with robust (percentile, clipped) input scaling.
``drnn3``
    The paper's network in increment-only form (3-30-3, per-frame LM-BR), trained with
    Cauchy-reweighted residuals and shrunk towards the VO by leave-one-sequence-out
    validation, so that it falls back to the VO where its correction does not carry over.
``drnn3_drift``
    ``drnn3`` with window sums over 10, 50 and 200 frames in the objective.
``drnn_drift``
    Robust scaling and the drift-aware objective: per-frame residuals plus window
    sums over W = 10 and 50 frames (:mod:`vodrnn.drnn.model`).
``affine``
    Least-squares affine map of the 3-vector, xi = A xi_vo + b: the baseline.
``affine_robust``
    The same map fitted with a Cauchy loss, so that rare gross VO failures in the
    training data do not decide it.
``affine_drift``
    The affine map with a Cauchy loss, window sums over 10, 50, 200 frames and a causal
    context (mean of the past increments over 30 frames), window weight, context and
    shrink towards the VO chosen by leave-one-sequence-out validation (:mod:`vodrnn.drnn.drift`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vodrnn.drnn import _store, drift
from vodrnn.drnn.checks import (columns, input_array, integers, non_negative, require_fitted, row_labels,
                                 time_constants, training_arrays, validation_folds)
from vodrnn.drnn.estimator import HyperParameters
from vodrnn.drnn.lmbr import Progress
from vodrnn.drnn.model import DRNN, IRLS_PASSES, KIND as MLP_KIND, block_folds
from vodrnn.errors import InputError

FloatArray = NDArray[np.float64]
AFFINE_KIND = "affine"
ROTATION_COLUMNS = (0, 1, 2)
#: Hyper-parameters a run may set for every network (``[training]``); the others belong to the name.
TRAINING_PARAMS = ("epochs", "seed", "hidden", "activation")
#: Window weights tried by leave-one-sequence-out validation.
WINDOW_WEIGHTS = (0.0, 1.0, 4.0)
#: Windows [frames] of the drift objectives of the ``*_drift`` correctors.
DRIFT_WINDOWS = (10, 50, 200)
#: Time constants [frames] of the causal context of ``affine_drift``.
CONTEXT_TAUS = (30.0,)


class Corrector(Protocol):
    """What every corrector offers."""

    name: str
    fit_info_: dict[str, Any]

    @property
    def needs_moments(self) -> bool:
        """True when the corrector reads the feature-motion moments (X[:, 3:]), not only xi_vo."""

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyper-parameters as given to ``__init__``, JSON-serialisable: ``type(c)(**c.get_params())``
        is an unfitted copy (``deep`` is accepted for scikit-learn and changes nothing)."""

    def set_params(self, **params: Any) -> "Corrector":
        """Change hyper-parameters by name, checked as ``__init__`` checks them (an unknown name is a
        ValueError; :class:`~vodrnn.drnn.estimator.HyperParameters`); returns self."""

    def fit(self, X: ArrayLike, Y: ArrayLike, groups: ArrayLike | None = None,
            progress: Progress | None = None, folds: ArrayLike | None = None) -> "Corrector":
        """Train; returns self, the learned state in attributes ending in ``_`` and ``fit_info_``.

        Parameters
        ----------
        X : (M, D) inputs, finite: columns 0-2 the VO rotation increment xi_vo [rad] (rotation of
            camera k in camera k-1), then for VO logs the 8 feature-motion moments
            (:func:`vodrnn.drnn.inputs.features`, D = 11; D = 3 for trajectories).
        Y : (M, 3) target increments xi_gt [rad], same convention
            (:func:`vodrnn.drnn.inputs.gt_increments`).
        groups : (M,) labels of gap-free segments of consecutive frames (window sums and causal
            context never cross a change of label); None = one segment.
        progress : ``progress(done, total)`` as the training advances.
        folds : (M,) the training part (sequence) of each row, for leave-one-sequence-out
            validation; None = contiguous blocks of rows.
        """

    def predict(self, X: ArrayLike) -> FloatArray:
        """Corrected rotation increments (M, 3) [rad] of inputs X (M, D) laid out as in :meth:`fit`."""

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the fitted corrector to one ``.npz`` file (JSON header, no pickle), atomically;
        :func:`load_corrector` reads it back."""


class AffineCorrector(HyperParameters):
    """Affine correction ``y = [x_sel, context(x), 1] C`` of chosen input columns.

    ``loss="linear"`` is least squares; ``"cauchy"`` reweights the frames by the
    Cauchy loss (:func:`~vodrnn.drnn.drift.cauchy_weights`, :data:`IRLS_PASSES`
    passes): a few gross VO failures (degrees, against hundredths of a degree for the
    rest) otherwise decide the whole fit.  ``windows`` adds window-sum rows to the
    objective (:func:`~vodrnn.drnn.drift.residual_operator`), ``context`` the causal
    exponentially weighted means of the previous increments with these time constants
    [frames] (:func:`~vodrnn.drnn.drift.ewma_context`; ``predict`` treats its rows as
    one stream in time order).  With ``validate``, the window weight is chosen among
    :data:`WINDOW_WEIGHTS` (and context among none or ``context``) by leave-one-sequence-out
    on the training folds, then the shrink towards the VO (``xi_vo + s (y - xi_vo)``)
    by :func:`~vodrnn.drnn.drift.validate_shrink`; the figures are in ``fit_info_``.

    Attributes after :meth:`fit`: ``coef_`` (D_sel + 3 len(context) + 1, O); ``shrink_``;
    ``fit_info_``.
    """

    def __init__(self, input_columns: tuple[int, ...] = ROTATION_COLUMNS, name: str = "affine",
                 loss: str = "linear", windows: tuple[int, ...] = (), window_weight: float = 1.0,
                 context: tuple[float, ...] = (), validate: bool = False) -> None:
        if loss not in ("linear", "cauchy"):
            raise ValueError(f"loss must be 'linear' or 'cauchy', got {loss!r}")
        self.input_columns = columns(input_columns, "input_columns")
        self.name = str(name)
        self.loss = loss
        self.windows = integers(windows, "windows", 1)
        self.window_weight = non_negative(window_weight, "window_weight")
        self.context = time_constants(context, "context")
        self.validate = bool(validate)

    @property
    def needs_moments(self) -> bool:
        """Whether a chosen input column is a feature moment (beyond xi_vo, X[:, :3])."""
        return any(c not in ROTATION_COLUMNS for c in self.input_columns)

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyper-parameters as given to ``__init__`` (JSON-serialisable; ``deep``: no nested estimators)."""
        return {"input_columns": self.input_columns, "name": self.name, "loss": self.loss,
                "windows": self.windows, "window_weight": self.window_weight,
                "context": self.context, "validate": self.validate}

    def _columns(self) -> int:
        """Columns X needs: the chosen ones and the rotation increment (context, shrink)."""
        return max(max(self.input_columns) + 1, len(ROTATION_COLUMNS))

    def _design(self, X: ArrayLike, context: tuple[float, ...], groups: ArrayLike | None = None) -> FloatArray:
        X = np.asarray(X, dtype=np.float64)
        return self._rows(X, drift.ewma_context(X[:, list(ROTATION_COLUMNS)], context, groups))

    def _rows(self, X: FloatArray, C: ArrayLike) -> FloatArray:
        """Design rows ``[x_sel, c, 1]`` of inputs X (M, D) and their context C (M, 3 len(context))."""
        C = np.asarray(C, dtype=np.float64)
        return np.hstack([X[:, list(self.input_columns)], C if C.ndim == 2 else C.reshape(len(X), -1),
                          np.ones((len(X), 1))])

    def _solve(self, F: FloatArray, Y: FloatArray, groups: NDArray[np.int64], window_weight: float) -> FloatArray:
        """Coefficients of the (reweighted) drift objective."""
        weights = None
        for _ in range(IRLS_PASSES if self.loss == "cauchy" else 1):
            S = drift.residual_operator(groups, self.windows, window_weight, weights)
            A, B = (F, Y) if S is None else (S @ F, S @ Y)
            coef = np.linalg.lstsq(A, B, rcond=None)[0]
            weights = drift.cauchy_weights(F @ coef - Y)
        return coef

    def fit(self, X: ArrayLike, Y: ArrayLike, groups: ArrayLike | None = None,
            progress: Progress | None = None, folds: ArrayLike | None = None) -> "AffineCorrector":
        """Fit on inputs X (M, D) (X[:, :3] = xi_vo [rad]) and the ground-truth increments Y (M, O)
        [rad] (O = 3); ``groups`` (M,) gap-free segments, ``folds`` (M,) training parts
        (see :meth:`Corrector.fit`).  Returns self."""
        what = f"{self.name}.fit"
        X, Y = training_arrays(X, Y, what, self._columns())
        g = row_labels(groups, len(X), "groups", what)
        g = np.zeros(len(X), dtype=np.int64) if g is None else g
        folds = row_labels(folds, len(X), "folds", what)
        configs = [(self.window_weight if self.windows else 0.0, self.context)]
        if progress is not None:
            progress(0, 1)  # it starts now (a progress line times the fit from here to progress(1, 1))
        self.shrink_ = 1.0
        self.fit_info_ = {"status": 0, "message": f"{self.loss} least squares solved", "epochs": 1,
                          "samples": len(X)}
        if self.validate:
            f = folds if folds is not None else block_folds(len(X))
            validation_folds(f, Y, what)
            configs = [(ww, ctx) for ww in (WINDOW_WEIGHTS if self.windows else (0.0,))
                       for ctx in ({(), self.context} if self.context else {()})]
            best, segments = None, drift.fold_groups(g, f)
            for ww, ctx in configs:
                def fit_predict(train: NDArray[np.bool_], test: NDArray[np.bool_]) -> FloatArray:
                    coef = self._solve(self._design(X[train], ctx, segments[train]), Y[train], segments[train], ww)
                    return self._design(X[test], ctx, segments[test]) @ coef
                preds = drift.loso_predictions(fit_predict, f)
                shrink, table = drift.validate_shrink(X[:, :3], Y, f, preds)
                score = table["score"][drift.SHRINKS.index(shrink)] if table else 0.0  # one fold: none
                self.fit_info_.setdefault("validation", []).append(
                    {"window_weight": ww, "context": list(ctx), "shrink": shrink, "score": score,
                     "fold_reductions": table})
                if best is None or score > best[0]:
                    best = (score, ww, ctx, shrink)
            _, ww, ctx, self.shrink_ = best
            configs = [(ww, ctx)]
        self.window_weight_, self.context_ = configs[0]
        self.coef_ = self._solve(self._design(X, self.context_, g), Y, g, self.window_weight_)
        self.fit_info_.update({"window_weight": self.window_weight_, "context": list(self.context_),
                               "shrink": self.shrink_})
        if progress is not None:
            progress(1, 1)
        return self

    def predict(self, X: ArrayLike) -> FloatArray:
        """Corrected increments (M, O) [rad]; rows are one stream in time order (for the context)."""
        require_fitted(self, "coef_")
        X = input_array(X, f"{self.name}.predict", self._columns())
        return self._predict(X, drift.ewma_context(X[:, list(ROTATION_COLUMNS)], self.context_))

    def predict_with_context(self, X: ArrayLike, C: ArrayLike) -> FloatArray:
        """:meth:`predict` of rows X (M, D) whose causal context C (M, 3 len(``context_``)) is given,
        e.g. by an online corrector that carries it from frame to frame
        (:class:`~vodrnn.drnn.online.OnlineCorrector`)."""
        require_fitted(self, "coef_")
        return self._predict(input_array(X, f"{self.name}.predict", self._columns()), C)

    def _predict(self, X: FloatArray, C: ArrayLike) -> FloatArray:
        y = self._rows(X, C) @ self.coef_
        return X[:, :3] + self.shrink_ * (y - X[:, :3]) if self.shrink_ != 1.0 else y

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the fitted map to one ``.npz`` file (JSON header, no pickle), atomically."""
        require_fitted(self, "coef_")
        header = {"kind": AFFINE_KIND, "params": self.get_params(), "n_out": int(self.coef_.shape[1]),
                  "fit_info": self.fit_info_}
        _store.save_model(path, header, {"coef": self.coef_})

    @classmethod
    def from_arrays(cls, path: str | os.PathLike[str], header: dict[str, Any],
                    arrays: dict[str, FloatArray]) -> "AffineCorrector":
        try:
            # files of the first format held input_columns, name and loss at the top level
            p = dict(header.get("params") or {k: header[k] for k in ("input_columns", "name", "loss")})
            model = cls(tuple(p["input_columns"]), str(p["name"]), str(p["loss"]), tuple(p.get("windows", ())),
                        float(p.get("window_weight", 1.0)), tuple(p.get("context", ())),
                        bool(p.get("validate", False)))
            info = dict(header.get("fit_info") or {"shrink": 1.0, "window_weight": 0.0, "context": []})
            model.shrink_, model.window_weight_ = _store.shrink(info["shrink"]), float(info["window_weight"])
            model.context_ = time_constants(info["context"], "context")
            n_out = int(header["n_out"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: bad affine-corrector header ({exc})") from None
        n_coef = len(model.input_columns) + 3 * len(model.context_) + 1
        _store.require(path, arrays, {"coef": (n_coef, n_out)})
        model.coef_, model.fit_info_ = arrays["coef"], info
        return model


#: Registry: name -> factory of a fresh corrector; :func:`make_corrector` gives it its name.
CORRECTORS: dict[str, Callable[..., Corrector]] = {
    "drnn": lambda **kw: DRNN(**kw),
    "drnn_robust": lambda **kw: DRNN(normalisation="robust", **kw),
    "drnn3": lambda **kw: DRNN(input_columns=ROTATION_COLUMNS, robust=True, validate=True, **kw),
    "drnn3_drift": lambda **kw: DRNN(input_columns=ROTATION_COLUMNS, robust=True, validate=True,
                                     windows=DRIFT_WINDOWS, **kw),
    "drnn_drift": lambda **kw: DRNN(normalisation="robust", windows=(10, 50), **kw),
    "affine": lambda name, **kw: _affine(kw, name=name),
    "affine_robust": lambda name, **kw: _affine(kw, name=name, loss="cauchy"),
    "affine_drift": lambda name, **kw: _affine(kw, name=name, loss="cauchy", windows=DRIFT_WINDOWS,
                                               context=CONTEXT_TAUS, validate=True),
}


def _affine(training: dict[str, Any], **params: Any) -> "AffineCorrector":
    """An affine corrector; the networks' training options (:data:`TRAINING_PARAMS`) do not apply to
    it and are accepted for a uniform call, any other option is a mistake."""
    unknown = sorted(set(training) - set(TRAINING_PARAMS))
    if unknown:
        raise TypeError(f"{params['name']}: unknown option(s) {', '.join(unknown)}; it takes "
                        f"{', '.join(TRAINING_PARAMS)} (and ignores them: no network)")
    return AffineCorrector(**params)


def make_corrector(name: str, **options: Any) -> Corrector:
    """A fresh corrector from the registry, named by its key; ``options`` (e.g. ``epochs``) go to DRNNs."""
    try:
        factory = CORRECTORS[name]
    except KeyError:
        raise ValueError(f"unknown corrector {name!r}; choose from {', '.join(CORRECTORS)}") from None
    return factory(name=name, **options)


def increment_only() -> list[str]:
    """Names of the correctors that read the rotation increment alone (they run on any VO's trajectory)."""
    return [name for name in CORRECTORS if not make_corrector(name).needs_moments]


def describe_fit(fit_info: dict[str, Any]) -> str:
    """Why a fit stopped, in words for people: ``stopped in epoch 1094: no step lowered the objective
    (mu above 1e10)``: epoch 1094 computed its Jacobian and took no step, so 1093 epochs ran in full.

    Reaching trainbr's mu_max is its usual end: even the most damped step, a short gradient
    step, no longer lowers the objective (a minimum, to the precision of the arithmetic).
    """
    status, epochs = fit_info.get("status"), fit_info.get("epochs")
    message = str(fit_info.get("message", "fitted"))
    if status == 2:  # lmbr's mu_max, which DRNN keeps at its default
        return f"stopped in epoch {epochs}: no step lowered the objective (mu above 1e10)"
    if status == 1:
        return f"stopped in epoch {epochs}: gradient below min_grad"
    if status == 0 and message.startswith("maximum"):
        asked = fit_info.get("epochs_asked", epochs)
        if epochs is not None and asked is not None and epochs < asked:  # an IRLS pass before the last stopped
            return f"ran {epochs} of its {asked} epochs (an earlier reweighting pass stopped before its share)"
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
