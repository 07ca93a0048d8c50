"""The drift-reducing network: a one-hidden-layer MLP trained by LM with Bayesian regularisation.

The paper's network is 11-30-3: inputs [xi_vo (3), moments (8)], a hidden layer
of 30 logistic sigmoids (``activation="tanh"`` gives MATLAB's tansig shape), a
linear output layer giving the corrected increment xi [rad].  Inputs and targets
are scaled to [-1, 1] from the training data as MATLAB's ``mapminmax`` does
(``normalisation="minmax"``); ``"robust"`` maps the 1st..99th percentiles of each
input to [-1, 1] and clips at +-2, so a few heavy-tailed moment outliers do not
squash the bulk of the data.  Targets always use min-max scaling.  The residuals
the optimiser sees are in the normalised target space, as in MATLAB's Neural Network
Toolbox 6 (from R2010b MATLAB computes the error in the targets' own units unless
``performParam.normalization = 'standard'``, which is what this is): each output weighs
by its own range.

Parameters are one vector (453 for 11-30-3): ``[W1 | b1]`` (H, D+1) row-major,
then ``[W2 | b2]`` (O, H+1) row-major.

Drift-aware objective (``windows=(10, 50)``): besides the per-frame residuals
e_k, every run of consecutive frames with the same group id is tiled by
non-overlapping windows of W frames and each window adds the residual
``window_weight * sum_k e_k / sqrt(W)``.  For white errors this has the same
variance as a per-frame residual (so the Bayesian noise estimate stays
meaningful), while a bias b contributes ``sqrt(W) b``: bias is punished as it is
in the integrated trajectory.  The Jacobian of a window residual is the same
weighted sum of per-frame Jacobians.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from vodrnn.drnn import _store
from vodrnn.drnn.checks import (columns, input_array, integer, integers, non_negative, require_fitted,
                                 row_labels, training_arrays, validation_folds)
from vodrnn.drnn.estimator import HyperParameters
from vodrnn.drnn.gram import KronGram
from vodrnn.drnn.lmbr import HISTORY_KEYS, TRAINBR_MU, TRAINLM_MU, LMBRResult, Progress, lmbr
from vodrnn.errors import InputError

FloatArray = NDArray[np.float64]
ACTIVATIONS = ("logsig", "tanh")
NORMALISATIONS = ("minmax", "robust")
_CHUNK = 65536  # rows per inference block: keeps the hidden activations in cache
_ROBUST_PERCENTILE = 1.0
_ROBUST_CLIP = 2.0
KIND = "mlp"  # the model-file kind of a DRNN
IRLS_PASSES = 3  # LM-BR runs of a robust fit, sharing its epochs
N_BLOCK_FOLDS = 5  # validation folds without part labels: contiguous blocks of rows


@dataclass(frozen=True)
class Scaler:
    """Per-column affine map ``z = clip((v - center) * gain, -clip, clip)`` to about [-1, 1]."""

    center: FloatArray
    gain: FloatArray
    clip: float = np.inf

    @classmethod
    def fit(cls, V: FloatArray, method: str = "minmax") -> "Scaler":
        """Min-max (``mapminmax``) or percentile (``robust``) scaling of the columns of V (M, D)."""
        q = 0.0 if method == "minmax" else _ROBUST_PERCENTILE
        lo, hi = np.percentile(V, [q, 100.0 - q], axis=0)
        span = hi - lo
        gain = np.divide(2.0, span, out=np.ones_like(span), where=span > 0)  # constant column: pass
        return cls(0.5 * (lo + hi), gain, np.inf if method == "minmax" else _ROBUST_CLIP)

    def forward(self, V: FloatArray) -> FloatArray:
        """Scaled values Z (M, D) of values V (M, D) in the original units (clipped for robust scaling)."""
        Z = (V - self.center) * self.gain
        return Z if np.isinf(self.clip) else np.clip(Z, -self.clip, self.clip)

    def inverse(self, Z: FloatArray) -> FloatArray:
        """Values in the original units of scaled values Z (M, D) (no clip undone)."""
        return Z / self.gain + self.center


@dataclass(frozen=True)
class Network:
    """Sizes and activation of an MLP D-H-O; pure functions of a parameter vector."""

    n_in: int
    hidden: int
    n_out: int
    activation: str = "logsig"

    @property
    def n_params(self) -> int:
        """Length P of the parameter vector: H (D + 1) + O (H + 1)."""
        return self.hidden * (self.n_in + 1) + self.n_out * (self.hidden + 1)

    def unpack(self, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``[W1 | b1]`` (H, D+1) and ``[W2 | b2]`` (O, H+1) views of the vector w."""
        k = self.hidden * (self.n_in + 1)
        return (w[:k].reshape(self.hidden, self.n_in + 1),
                w[k:].reshape(self.n_out, self.hidden + 1))

    def _act(self, z: FloatArray) -> FloatArray:
        if self.activation == "tanh":
            return np.tanh(z, out=z)
        np.negative(z, out=z)
        with np.errstate(over="ignore"):  # exp overflow gives inf and then exactly 0: correct
            np.exp(z, out=z)
        z += 1.0
        return np.reciprocal(z, out=z)

    def _act_slope(self, a: FloatArray) -> FloatArray:
        return 1.0 - a * a if self.activation == "tanh" else a * (1.0 - a)

    def hidden_layer(self, w: FloatArray, Xn: FloatArray) -> FloatArray:
        """Hidden activations (M, H) for normalised inputs Xn (M, D)."""
        W1, _ = self.unpack(w)
        return self._act(Xn @ W1[:, :-1].T + W1[:, -1])

    def forward(self, w: FloatArray, Xn: FloatArray) -> FloatArray:
        """Normalised outputs (M, O)."""
        _, W2 = self.unpack(w)
        out = np.empty((len(Xn), self.n_out))
        for i in range(0, len(Xn), _CHUNK):
            a = self.hidden_layer(w, Xn[i:i + _CHUNK])
            out[i:i + _CHUNK] = a @ W2[:, :-1].T + W2[:, -1]
        return out

    def _factors(self, w: FloatArray, Xn: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per-sample Jacobian factors: Z (M, H, D+1) = s'_h x~_d and A~ (M, H+1) = [a, 1]."""
        a = self.hidden_layer(w, Xn)
        Xt = np.hstack([Xn, np.ones((len(Xn), 1))])
        Z = self._act_slope(a)[:, :, None] * Xt[:, None, :]
        return Z, np.hstack([a, np.ones((len(Xn), 1))])

    def jacobian(self, w: FloatArray, Xn: FloatArray) -> FloatArray:
        """Analytic Jacobian (M, O, P) of the normalised outputs with respect to w."""
        Z, At = self._factors(w, Xn)
        _, W2 = self.unpack(w)
        m, o = len(Xn), self.n_out
        J1 = W2[None, :, :-1, None] * Z[:, None, :, :]  # (M, O, H, D+1)
        J2 = np.zeros((m, o, o, self.hidden + 1))
        J2[:, np.arange(o), np.arange(o), :] = At[:, None, :]
        return np.concatenate([J1.reshape(m, o, -1), J2.reshape(m, o, -1)], axis=2)

    def layers(self, w: FloatArray, Xt: FloatArray) -> FloatArray:
        """``[a; 1; f]`` (H+1+O, M): hidden activations, a row of ones and the normalised outputs.

        One column a sample; ``Xt`` (D+1, M) holds the normalised inputs with a last row of ones.
        """
        W1, W2 = self.unpack(w)
        h = self.hidden
        B = np.empty((h + 1 + self.n_out, Xt.shape[1]))
        self._act(np.matmul(W1, Xt, out=B[:h]))
        B[h] = 1.0
        np.matmul(W2, B[:h + 1], out=B[h + 1:])
        return B

    def normal_equations(self, w: FloatArray, data: "FitData",
                         layers: FloatArray | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``J^T J``, ``J^T r`` and r for the residuals r = S (f(Xn) - Yn) of ``data``, flattened (G, O).

        ``layers``: :meth:`layers` of w if already computed (an LM-BR epoch starts at the
        point whose residuals were just evaluated); it is overwritten.

        Uses the structure of the network instead of forming J: for residual row
        (g, o) the first-layer block of J is ``W2[o, h] * (S Z)[g, h, :]`` and the
        second ``e_o (x) (S A~)[g]``, with the per-sample factors Z (rows s'_m (x) x~_m)
        and A~ = [a, 1].  So every block of ``J^T J`` is a product through the
        metric ``C = S^T S``; the first-layer block is ``(W2^T W2 (x) 1) o Z^T C Z``.
        C is split into the diagonal d of the rows of S with one entry (all of them
        for S = None or a diagonal S), whose ``Z^T diag(d) Z`` exploits the Kronecker
        rows (:class:`~vodrnn.drnn.gram.KronGram`), and the rows with several
        entries (windows), whose products are formed explicitly.
        """
        W1, W2 = self.unpack(w)
        m, h, d1, o = data.Xt.shape[1], self.hidden, self.n_in + 1, self.n_out
        Xt, weights, multi = data.Xt, data.weights, data.multi
        B = self.layers(w, Xt) if layers is None else layers  # [a; 1; e]
        A, E0 = B[:h + 1], B[h + 1:]
        E0 -= data.Yn.T
        slope = self._act_slope(A[:h])
        W2h = W2[:, :-1]
        Wrep = np.repeat(W2h, d1, axis=1)  # (O, H(D+1)): W2[o, h] for each (h, d)
        ZtZ, ZA = data.gram(slope, A)
        Ew = E0 if weights is None else E0 * weights
        grad1 = ((W2h.T @ Ew) * slope) @ Xt.T  # first-layer part of J^T r, back-propagated (H, D+1)
        AB = (A if weights is None else A * weights) @ B.T
        if multi is not None:
            Zm = multi @ (slope.T[:, :, None] * Xt.T[:, None, :]).reshape(m, h * d1)
            Bm = multi @ B.T
            ZtZ += Zm.T @ Zm
            ZA += Zm.T @ Bm[:, :h + 1]
            grad1 += ((Zm.T @ Bm[:, h + 1:]) * Wrep.T).sum(axis=1).reshape(h, d1)
            AB += Bm[:, :h + 1].T @ Bm
        k = h * d1
        AA, AE = AB[:, :h + 1], AB[:, h + 1:]
        JtJ = np.zeros((self.n_params, self.n_params))
        JtJ[:k, :k] = ZtZ
        JtJ[:k, :k] *= Wrep.T @ Wrep
        for j in range(o):
            cols = slice(k + j * (h + 1), k + (j + 1) * (h + 1))
            JtJ[:k, cols] = Wrep[j][:, None] * ZA
            JtJ[cols, :k] = JtJ[:k, cols].T
            JtJ[cols, cols] = AA
        Jtr = np.concatenate([grad1.ravel(), AE.T.ravel()])
        r = E0.T if data.S is None else data.S @ E0.T
        return JtJ, Jtr, np.ascontiguousarray(r).ravel()

    def nguyen_widrow(self, rng: np.random.Generator) -> FloatArray:
        """Nguyen-Widrow initial weights for inputs in [-1, 1].

        Hidden weight rows get norm ``0.7 H^(1/D)`` (twice that for logsig, whose
        active region is twice as wide as tanh's), biases spread over the same
        range so the sigmoids' active regions tile the input box; output weights
        are uniform in [-0.5, 0.5].  (MATLAB's ``initnw`` scales by the transfer
        function's active input range, [-2, 2] for tansig, so its rows are twice as long,
        and draws the linear output layer from [-1, 1]: only the starting point differs.)
        """
        magnitude = 0.7 * self.hidden ** (1.0 / self.n_in) * (2.0 if self.activation == "logsig" else 1.0)
        W = rng.uniform(-1.0, 1.0, (self.hidden, self.n_in))
        W *= magnitude / np.linalg.norm(W, axis=1, keepdims=True)
        b = magnitude * np.linspace(-1.0, 1.0, self.hidden) * np.sign(W[:, 0])
        out = rng.uniform(-0.5, 0.5, (self.n_out, self.hidden + 1))
        return np.concatenate([np.hstack([W, b[:, None]]).ravel(), out.ravel()])


def with_ones(Xn: FloatArray) -> FloatArray:
    """(D+1, M): the inputs Xn (M, D) one column a sample, with a last row of ones."""
    Xt = np.empty((Xn.shape[1] + 1, len(Xn)))
    Xt[:-1], Xt[-1] = Xn.T, 1.0
    return Xt


def _split_metric(S: sp.csr_matrix | None, m: int) -> tuple[FloatArray | None, sp.csr_matrix | None]:
    """``S^T S = diag(d) + R^T R``: d from the rows of S with one entry, R the other rows.

    Returns (d or None when S is None, R or None when there is no such row).
    """
    if S is None:
        return None, None
    S = sp.csr_matrix(S)
    counts = np.diff(S.indptr)
    first = S.indptr[:-1][counts == 1]
    d = np.bincount(S.indices[first], weights=S.data[first] ** 2, minlength=m)
    several = counts > 1
    return d, (S[several] if several.any() else None)


@dataclass(frozen=True)
class FitData:
    """A training set as the normal equations use it at every epoch, prepared once.

    Attributes
    ----------
    Xt : (D+1, M) normalised inputs, one column a sample, with a last row of ones.
    Yn : (M, O) normalised targets.
    S : row operator of the residuals (None = the identity).
    weights, multi : ``S^T S = diag(weights) + multi^T multi`` (:func:`_split_metric`).
    gram : the structured Gram products over ``Xt`` and ``weights``.
    """

    Xt: FloatArray
    Yn: FloatArray
    S: sp.csr_matrix | None
    weights: FloatArray | None
    multi: sp.csr_matrix | None
    gram: KronGram

    @classmethod
    def of(cls, Xn: FloatArray, Yn: FloatArray, S: sp.csr_matrix | None) -> "FitData":
        """Prepare inputs Xn (M, D), targets Yn (M, O) and the row operator S (R, M) or None."""
        Xt = with_ones(Xn)
        weights, multi = _split_metric(S, len(Xn))
        return cls(Xt, Yn, S, weights, multi, KronGram(Xt, weights))


def window_matrix(groups: ArrayLike, windows: tuple[int, ...], weight: float = 1.0) -> sp.csr_matrix:
    """Aggregation rows of the drift-aware objective, (n_windows, M).

    Each maximal run of consecutive equal ``groups`` labels (a segment without
    gaps) is tiled from its start by non-overlapping windows of W frames, for
    each W in ``windows``; a trailing part shorter than W is left out.  A row
    holds ``weight / sqrt(W)`` on the frames of its window.
    """
    g = np.asarray(groups)
    m = len(g)
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    ends = np.r_[starts[1:], m]
    rows, cols, vals = [], [], []
    n_rows = 0
    for W in windows:
        for s, e in zip(starts, ends):
            n_win = (e - s) // W
            if n_win == 0:
                continue
            idx = s + np.arange(n_win * W)
            rows.append(n_rows + np.arange(n_win * W) // W)
            cols.append(idx)
            vals.append(np.full(n_win * W, weight / np.sqrt(W)))
            n_rows += n_win
    if n_rows == 0:
        return sp.csr_matrix((0, m))
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n_rows, m))


def block_folds(n_rows: int) -> NDArray[np.int64]:
    """(n_rows,) labels of :data:`N_BLOCK_FOLDS` contiguous row blocks (validation folds without part labels)."""
    return np.minimum(np.arange(n_rows) * N_BLOCK_FOLDS // max(n_rows, 1), N_BLOCK_FOLDS - 1)


class _Objective:
    """LM-BR's two callables for a network on (Xn, Yn) with the row operator S.

    The network's layers at the last point whose residuals were evaluated are kept, so
    the normal equations at the step LM-BR has just accepted do not run the network again.
    """

    def __init__(self, net: Network, Xn: FloatArray, Yn: FloatArray, S: sp.csr_matrix | None) -> None:
        self.net, self.data = net, FitData.of(Xn, Yn, S)
        self._last: tuple[FloatArray, FloatArray] | None = None

    @property
    def S(self) -> sp.csr_matrix | None:
        return self.data.S

    def residuals(self, w: FloatArray) -> FloatArray:
        B = self.net.layers(w, self.data.Xt)
        self._last = (w.copy(), B)
        E = B[self.net.hidden + 1:].T - self.data.Yn
        return (E if self.S is None else self.S @ E).ravel()

    def normal_equations(self, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        last, self._last = self._last, None
        layers = last[1] if last is not None and np.array_equal(last[0], w) else None
        return self.net.normal_equations(w, self.data, layers)


class DRNN(HyperParameters):
    """The drift-reducing network (scikit-learn style estimator).

    Parameters
    ----------
    hidden : hidden-layer size (30 in the paper).
    activation : ``"logsig"`` (paper) or ``"tanh"``.
    epochs : maximum LM epochs (1500 in the paper).
    normalisation : input scaling, ``"minmax"`` (mapminmax) or ``"robust"`` (see module docstring).
    windows : window lengths W of the drift-aware objective; ``()`` = per-frame residuals only.
    window_weight : weight of the window residuals.
    regularise : Bayesian regularisation (trainbr); False = plain LM (trainlm, mu from 0.001).
    input_columns : columns of X the network reads (None = all).
    seed : seed of the Nguyen-Widrow initialisation.
    min_grad : gradient stop of the optimiser.
    name : corrector name stored with the model (see :mod:`vodrnn.drnn.correctors`).
    robust : Cauchy-reweighted residuals (:func:`~vodrnn.drnn.drift.cauchy_weights`): the
        epochs are shared by :data:`IRLS_PASSES` LM-BR runs, each warm-started from the
        previous weights, with the frame weights of the previous run's residuals (each run
        starts its alpha, beta and mu afresh, as a new trainbr call would).
    validate : choose the shrink towards the VO, ``xi = xi_vo + s (f(X) - xi_vo)``, by
        leave-one-sequence-out (:func:`~vodrnn.drnn.drift.validate_shrink`), each fold
        trained for ``validation_epochs`` epochs; needs X[:, :3] = xi_vo.

    Attributes (after :meth:`fit`)
    ------------------------------
    weights_ : (P,) parameter vector; x_scaler_, y_scaler_ : :class:`Scaler`;
    network_ : :class:`Network`; history_ : dict of per-epoch arrays (every IRLS pass, in order);
    fit_info_ : dict (status, message, epochs, epochs_asked, gamma, alpha, beta, E_D, E_W, samples,
    windows, irls_passes, shrink, validation; downweighted with ``robust``); shrink_ : the validated
    shrink (1 without ``validate``).
    """

    def __init__(self, hidden: int = 30, activation: str = "logsig", epochs: int = 1500,
                 normalisation: str = "minmax", windows: tuple[int, ...] = (),
                 window_weight: float = 1.0, regularise: bool = True,
                 input_columns: tuple[int, ...] | None = None, seed: int | None = 0,
                 min_grad: float = 1e-7, name: str = "drnn", robust: bool = False,
                 validate: bool = False, validation_epochs: int = 100) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
        if normalisation not in NORMALISATIONS:
            raise ValueError(f"normalisation must be one of {NORMALISATIONS}, got {normalisation!r}")
        self.hidden = integer(hidden, "hidden", 1)
        self.activation = activation
        self.epochs = integer(epochs, "epochs", 1)
        self.normalisation = normalisation
        self.windows = integers(windows, "windows", 1)
        self.window_weight = non_negative(window_weight, "window_weight")
        self.regularise = bool(regularise)
        self.input_columns = None if input_columns is None else columns(input_columns, "input_columns")
        self.seed = None if seed is None else integer(seed, "seed", 0)  # None: a fresh start each fit
        self.min_grad = non_negative(min_grad, "min_grad")
        self.name = str(name)
        self.robust = bool(robust)
        self.validate = bool(validate)
        self.validation_epochs = integer(validation_epochs, "validation_epochs", 1)

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyper-parameters as given to ``__init__`` (JSON-serialisable; ``deep``: no nested estimators)."""
        return {"hidden": self.hidden, "activation": self.activation, "epochs": self.epochs,
                "normalisation": self.normalisation, "windows": self.windows,
                "window_weight": self.window_weight, "regularise": self.regularise,
                "input_columns": self.input_columns,
                "seed": self.seed, "min_grad": self.min_grad, "name": self.name, "robust": self.robust,
                "validate": self.validate, "validation_epochs": self.validation_epochs}

    @property
    def needs_moments(self) -> bool:
        """Whether the network reads any column beyond the rotation increment (X[:, :3])."""
        return self.input_columns is None or any(c > 2 for c in self.input_columns)

    def _columns(self, n_in: int | None) -> int:
        """Columns X needs: the network's ``n_in`` inputs (all of X, or up to the last chosen
        column) and the rotation increment where the validated shrink reads it."""
        chosen = (n_in or 1) if self.input_columns is None else max(self.input_columns) + 1
        return max(chosen, 3 if self.validate else 1)

    def _select(self, X: ArrayLike) -> FloatArray:
        X = np.asarray(X, dtype=np.float64)
        return X if self.input_columns is None else X[:, list(self.input_columns)]

    def fit(self, X: ArrayLike, Y: ArrayLike, groups: ArrayLike | None = None,
            progress: Progress | None = None, folds: ArrayLike | None = None) -> "DRNN":
        """Train on inputs X (M, D) and targets Y (M, O); returns self.

        X holds the VO rotation increment xi_vo [rad] in columns 0-2 (then, for VO logs, the
        8 feature moments [px, px^2, 1, px], :func:`vodrnn.drnn.inputs.features`); Y the
        ground-truth increments xi_gt [rad] (O = 3), rotation of camera k in camera k-1.
        ``groups`` (M,) labels consecutive rows that belong to one gap-free segment
        (windows never cross a change of label); None = one segment.  ``folds`` (M,)
        numbers the training part of each row, for ``validate``.  ``progress(done, total)``
        counts epochs over the whole fit: the validation folds' first, then the final training.
        """
        from vodrnn.drnn import drift  # drift builds on window_matrix of this module

        what = f"{self.name}.fit"
        X, Y = training_arrays(X, Y, what, self._columns(None))
        Xs = self._select(X)
        labels = row_labels(groups, len(Y), "groups", what)
        labels = np.zeros(len(Y), dtype=np.int64) if labels is None else labels
        folds = row_labels(folds, len(Y), "folds", what)
        self.shrink_, validation = 1.0, None
        offset, total = 0, self.epochs  # progress runs over the validation folds' epochs, then the fit's
        if self.validate:
            f = folds if folds is not None else block_folds(len(Y))
            validation_folds(f, Y, what)
            fold_epochs = min(self.validation_epochs, self.epochs)
            n_folds = len(np.unique(f))
            n_folds = n_folds if n_folds > 1 else 0  # one part: nothing held out (loso_predictions)
            total += n_folds * fold_epochs
            fold_model = DRNN(**{**self.get_params(), "validate": False, "epochs": fold_epochs})
            started = [0]

            segments = drift.fold_groups(labels, f)

            def fit_predict(train: NDArray[np.bool_], test: NDArray[np.bool_]) -> FloatArray:
                o, started[0] = started[0] * fold_epochs, started[0] + 1
                report = None if progress is None else (lambda d, t: progress(o + d, total))
                return fold_model.fit(X[train], Y[train], segments[train], progress=report).predict(X[test])
            shrink, table = drift.validate_shrink(X[:, :3], Y, f, drift.loso_predictions(fit_predict, f))
            self.shrink_, validation = shrink, table
            offset = n_folds * fold_epochs
        self.network_ = Network(Xs.shape[1], self.hidden, Y.shape[1], self.activation)
        self.x_scaler_ = Scaler.fit(Xs, self.normalisation)
        self.y_scaler_ = Scaler.fit(Y, "minmax")
        Xn, Yn = self.x_scaler_.forward(Xs), self.y_scaler_.forward(Y)
        net = self.network_
        w, weights = net.nguyen_widrow(np.random.default_rng(self.seed)), None
        passes = IRLS_PASSES if self.robust else 1
        budget = [self.epochs // passes + (i < self.epochs % passes) for i in range(passes)]
        done, histories = 0, []
        for epochs in budget:
            objective = _Objective(net, Xn, Yn, drift.residual_operator(labels, self.windows,
                                                                      self.window_weight, weights))
            report = None if progress is None else (lambda d, t, o=offset + done: progress(o + d, total))
            result = lmbr(objective.residuals, objective.normal_equations, w,
                          epochs=epochs, regularise=self.regularise, mu=TRAINBR_MU if self.regularise else TRAINLM_MU,
                          min_grad=self.min_grad, progress=report)
            w, done = result.x, done + result.njev
            histories.append(result.history)
            weights = drift.cauchy_weights(net.forward(w, Xn) - Yn)
        S = objective.S
        self._set_result(result, {k: np.concatenate([h[k] for h in histories]) for k in result.history},
                         len(Y), 0 if S is None else S.shape[0] - len(Y))
        self.fit_info_.update({"epochs": done, "epochs_asked": self.epochs, "irls_passes": passes,
                               "shrink": self.shrink_, "validation": validation})
        if self.robust:
            self.fit_info_["downweighted"] = int(np.sum(weights < 0.5))
        return self

    def _set_result(self, result: LMBRResult, history: dict[str, FloatArray], n_samples: int,
                    n_windows: int) -> None:
        """Weights, history (every pass's epochs) and fit_info_ from the last LM-BR run."""
        self.weights_ = result.x
        self.history_ = history
        self.fit_info_ = {"status": result.status, "message": result.message,
                          "epochs": result.njev, "gamma": result.gamma, "alpha": result.alpha,
                          "beta": result.beta, "E_D": result.E_D, "E_W": result.E_W,
                          "samples": n_samples, "windows": n_windows}

    def predict(self, X: ArrayLike) -> FloatArray:
        """Corrected increments (M, O) [rad] for inputs X (M, D) (D as in training)."""
        require_fitted(self, "weights_")
        X = input_array(X, f"{self.name}.predict", self._columns(self.network_.n_in),
                        exact=self.input_columns is None)
        Xn = self.x_scaler_.forward(self._select(X))
        y = self.y_scaler_.inverse(self.network_.forward(self.weights_, Xn))
        return y if self.shrink_ == 1.0 else X[:, :3] + self.shrink_ * (y - X[:, :3])

    def jacobian(self, X: ArrayLike) -> FloatArray:
        """Jacobian (M, O, P) of the normalised outputs with respect to ``weights_``."""
        return self.network_.jacobian(self.weights_, self.x_scaler_.forward(self._select(X)))

    def to_arrays(self) -> tuple[dict[str, Any], dict[str, FloatArray]]:
        """Header fields and arrays that describe the trained model (for :meth:`save`)."""
        net = self.network_
        header = {"params": self.get_params(), "n_in": net.n_in, "n_out": net.n_out,
                  "fit_info": self.fit_info_}
        arrays = {"weights": self.weights_,
                  "x_center": self.x_scaler_.center, "x_gain": self.x_scaler_.gain,
                  "y_center": self.y_scaler_.center, "y_gain": self.y_scaler_.gain,
                  **{f"history_{k}": v for k, v in self.history_.items()}}
        return header, arrays

    @classmethod
    def from_arrays(cls, path: str | os.PathLike[str], header: dict[str, Any],
                    arrays: dict[str, FloatArray]) -> "DRNN":
        """Rebuild a model from :meth:`to_arrays` output; :class:`InputError` if inconsistent."""
        try:
            model = cls(**header["params"])  # __init__ makes the JSON's lists tuples
            net = Network(int(header["n_in"]), model.hidden, int(header["n_out"]), model.activation)
            fit_info = dict(header.get("fit_info", {}))
            shrink = _store.shrink(fit_info.get("shrink", 1.0))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: bad DRNN header ({exc})") from None
        _store.require(path, arrays, {"weights": (net.n_params,), "x_center": (net.n_in,),
                                      "x_gain": (net.n_in,), "y_center": (net.n_out,),
                                      "y_gain": (net.n_out,)}, nonzero=("x_gain", "y_gain"))
        model.network_ = net
        model.weights_ = arrays["weights"]
        clip = np.inf if model.normalisation == "minmax" else _ROBUST_CLIP
        model.x_scaler_ = Scaler(arrays["x_center"], arrays["x_gain"], clip)
        model.y_scaler_ = Scaler(arrays["y_center"], arrays["y_gain"])
        model.history_ = {k: arrays.get(f"history_{k}", np.zeros(0)) for k in HISTORY_KEYS}
        model.fit_info_, model.shrink_ = fit_info, shrink
        return model

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the trained model to one ``.npz`` file (JSON header, no pickle), atomically."""
        require_fitted(self, "weights_")
        header, arrays = self.to_arrays()
        _store.save_model(path, {"kind": KIND, **header}, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "DRNN":
        """Read a model written by :meth:`save`; a wrong or corrupted file is an :class:`InputError`."""
        header, arrays = _store.load_model(path)
        if header.get("kind") != KIND:
            raise InputError(f"{path}: holds a {header.get('kind')!r} model, not a DRNN")
        return cls.from_arrays(path, header, arrays)
