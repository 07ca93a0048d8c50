"""Levenberg-Marquardt with Bayesian regularisation (MacKay 1992; Foresee & Hagan 1997).

This is the algorithm of MATLAB's ``trainbr``, written for any least-squares model.
With residuals ``e(x)`` (n of them) and parameters ``x`` (N of them) it minimises

    F(x) = beta * E_D + alpha * E_W,   E_D = sum(e**2),   E_W = sum(x**2),

where ``alpha`` and ``beta`` are re-estimated after every successful step from the
evidence framework.  With the Gauss-Newton Hessian of F,

    H = 2 beta J^T J + 2 alpha I,

the effective number of parameters is

    gamma = N - 2 alpha tr(H^-1) = N - alpha tr((beta J^T J + alpha I)^-1),

and the new hyper-parameters are ``alpha = gamma / (2 E_W)`` and
``beta = (n - gamma) / (2 E_D)`` (1 where E_W or E_D is 0, and beta 1 where it would
not be positive).  They are re-estimated with the epoch's ``J^T J`` (from before its
step) and the errors after it.  Start, as trainbr does: ``gamma = N`` at the initial
weights, so ``beta = (n - N) / (2 E_D)`` (1 if not positive: fewer residuals than
parameters) and ``alpha = N / (2 E_W)``; the first step is already regularised.

The LM step solves ``(beta J^T J + (alpha + mu) I) dx = -(beta J^T e + alpha x)``
(the Newton system of F / 2 with damping ``mu``) by Cholesky.  ``mu`` starts at
0.005, is multiplied by 0.1 after a step that lowers F and by 10 after one that
does not; a failed step costs one residual evaluation, not a new Jacobian.
Training stops when ``mu`` exceeds 1e10, after ``epochs`` epochs, or when the
norm of the data term's gradient ``|J^T e|`` falls below ``min_grad`` (trainbr's test).

With ``regularise=False`` the same code is plain Levenberg-Marquardt on E_D
(``alpha = 0, beta = 1`` throughout), as MATLAB's ``trainlm`` (whose ``mu`` starts at
0.001: pass ``mu=TRAINLM_MU`` for its exact start; :class:`~vodrnn.drnn.model.DRNN` does).

The model enters only through two callables: ``residuals(x) -> e`` and
``normal_equations(x) -> (J^T J, J^T e, e)``.  :func:`from_jacobian` builds the
latter from a plain Jacobian function with one BLAS product; models with
structure (the DRNN) provide a faster one.

Per epoch the work is one ``J^T J`` product, one Cholesky factorisation per
``mu`` tried and one for the trace (``tr(A^-1) = |L^-1|_F^2``), all in
preallocated work arrays.  The fit runs with the BLAS thread count of
:mod:`vodrnn.threads` (one thread by default: on problems of this size a
multi-threaded OpenBLAS spends more time waiting than computing).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from vodrnn.threads import blas_threads

FloatArray = NDArray[np.float64]
Residuals = Callable[[FloatArray], FloatArray]
NormalEquations = Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]
Progress = Callable[[int, int], None]

HISTORY_KEYS = ("E_D", "E_W", "alpha", "beta", "gamma", "mu")
#: Initial LM damping of MATLAB's trainbr and of its trainlm.
TRAINBR_MU, TRAINLM_MU = 0.005, 0.001


@dataclass
class LMBRResult:
    """Outcome of :func:`lmbr`, in the spirit of ``scipy.optimize.OptimizeResult``.

    Attributes
    ----------
    x : (N,) final parameters.
    cost : float, final ``F = beta E_D + alpha E_W`` (``E_D`` when not regularised).
    E_D, E_W, alpha, beta, gamma : float, final values.
    status : int, 0 max epochs, 1 gradient below ``min_grad``, 2 ``mu`` above ``mu_max``.
    message : str, why it stopped.
    nfev : int, residual evaluations; ``njev``: normal-equation evaluations (epochs).
    history : dict of (epochs,) arrays ``E_D, E_W, alpha, beta, gamma, mu`` after each epoch.
    """

    x: FloatArray
    cost: float
    E_D: float
    E_W: float
    alpha: float
    beta: float
    gamma: float
    status: int
    message: str
    nfev: int
    njev: int
    history: dict[str, FloatArray] = field(default_factory=dict)


def from_jacobian(residuals: Residuals, jacobian: Callable[[FloatArray], FloatArray]) -> NormalEquations:
    """Normal equations from a residual function and a Jacobian function (n, N).

    ``J^T J`` is one BLAS product (numpy recognises ``J.T @ J`` and calls ``syrk``,
    half the flops of a general product).
    """
    def normal(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        e = residuals(x)
        J = np.asarray(jacobian(x), dtype=np.float64)
        return J.T @ J, J.T @ e, e
    return normal


def _inverse_trace(A: FloatArray, alpha: float, work: FloatArray) -> float:
    """tr((A + alpha I)^-1) for a symmetric PSD A, via a Cholesky factor (eigenvalues if rounding spoils it).

    ``work`` is an (N, N) scratch array.
    """
    _shifted(A, alpha, work)
    # .T: the Fortran view, no copy; the upper-triangle routines run faster in OpenBLAS than the lower
    U, info = lapack.dpotrf(work.T, lower=0, clean=1, overwrite_a=1)
    if info == 0:
        U, info = lapack.dtrtri(U, lower=0, overwrite_c=1)
    if info == 0:
        return float(np.einsum("ij,ij->", U, U))  # A = U^T U  =>  tr(A^-1) = |U^-1|_F^2
    lam = np.clip(np.linalg.eigvalsh(A), 0.0, None)  # A is PSD up to rounding
    return float(np.sum(1.0 / (lam + alpha)))


def _hyper_parameters(gamma: float, n_res: int, E_D: float, E_W: float) -> tuple[float, float]:
    """trainbr's ``alpha = gamma / (2 E_W)`` and ``beta = (n - gamma) / (2 E_D)``, 1 where undefined or not positive."""
    alpha = gamma / (2.0 * E_W) if E_W > 0 else 1.0
    beta = (n_res - gamma) / (2.0 * E_D) if E_D > 0 else 1.0
    return alpha, beta if beta > 0 else 1.0


def _shifted(A: FloatArray, damping: float, out: FloatArray) -> FloatArray:
    """``A + damping I`` written into ``out``."""
    np.copyto(out, A)
    out.flat[::len(A) + 1] += damping
    return out


def _damped_step(A: FloatArray, damping: float, grad: FloatArray, work: FloatArray) -> FloatArray | None:
    """``-(A + damping I)^-1 grad`` by Cholesky, or None if the matrix is not positive definite.

    ``work`` is an (N, N) scratch array.
    """
    _shifted(A, damping, work)
    U, info = lapack.dpotrf(work.T, lower=0, clean=0, overwrite_a=1)
    if info != 0:
        return None
    step, info = lapack.dpotrs(U, grad, lower=0)
    return None if info != 0 else -step


def lmbr(
    residuals: Residuals,
    normal_equations: NormalEquations,
    x0: FloatArray,
    *,
    epochs: int = 1500,
    regularise: bool = True,
    mu: float = TRAINBR_MU,
    mu_dec: float = 0.1,
    mu_inc: float = 10.0,
    mu_max: float = 1e10,
    min_grad: float = 1e-7,
    progress: Progress | None = None,
    threads: int | None = None,
) -> LMBRResult:
    """Minimise ``beta E_D + alpha E_W`` by Levenberg-Marquardt with Bayesian regularisation.

    Parameters
    ----------
    residuals : callable x -> (n,) residual vector e(x).
    normal_equations : callable x -> (J^T J (N, N), J^T e (N,), e (n,)).
    x0 : (N,) initial parameters.
    epochs : maximum number of epochs (Jacobian evaluations).
    regularise : False gives plain LM (alpha = 0, beta = 1).
    mu, mu_dec, mu_inc, mu_max : LM damping start, decrease and increase factors, limit.
    min_grad : stop when ``|J^T e|`` is below this.
    progress : optional callback ``progress(done, total)`` called after each epoch.
    threads : BLAS threads during the fit; None = the default of :mod:`vodrnn.threads`
        (one), 0 = leave the process's setting.

    Returns
    -------
    LMBRResult
    """
    with blas_threads(threads):
        return _minimise(residuals, normal_equations, np.array(x0, dtype=np.float64), epochs, regularise,
                         mu, mu_dec, mu_inc, mu_max, min_grad, progress)


def _minimise(residuals: Residuals, normal_equations: NormalEquations, x: FloatArray, epochs: int,
              regularise: bool, mu: float, mu_dec: float, mu_inc: float, mu_max: float,
              min_grad: float, progress: Progress | None) -> LMBRResult:
    """The iterations of :func:`lmbr`."""
    n_par = x.size
    e = residuals(x)
    n_res = e.size
    E_D, E_W = float(e @ e), float(x @ x)
    gamma = float(n_par)
    alpha, beta = _hyper_parameters(gamma, n_res, E_D, E_W) if regularise else (0.0, 1.0)
    F = beta * E_D + alpha * E_W
    history: dict[str, list[float]] = {k: [] for k in HISTORY_KEYS}
    A, work = np.empty((n_par, n_par)), np.empty((n_par, n_par))
    status, message = 0, "maximum number of epochs reached"
    nfev, njev = 1, 0
    for epoch in range(epochs):
        JtJ, Jte, e = normal_equations(x)
        njev += 1
        if np.linalg.norm(Jte) < min_grad:
            status, message = 1, "gradient norm below min_grad"
            break
        grad = beta * Jte + alpha * x  # half the gradient of F
        np.multiply(JtJ, beta, out=A)
        while mu <= mu_max:
            step = _damped_step(A, alpha + mu, grad, work)
            if step is None:
                mu *= mu_inc
                continue
            x_new = x + step
            e_new = residuals(x_new)
            nfev += 1
            E_D_new, E_W_new = float(e_new @ e_new), float(x_new @ x_new)
            F_new = beta * E_D_new + alpha * E_W_new
            if F_new < F:
                x, E_D, E_W = x_new, E_D_new, E_W_new
                mu = max(mu * mu_dec, 1e-20)
                break
            mu *= mu_inc
        if mu > mu_max:
            status, message = 2, "mu exceeded mu_max"
            break
        if regularise:
            # trainbr re-estimates with the Hessian of the epoch's Jacobian and the new errors.
            gamma = n_par - alpha * _inverse_trace(A, alpha, work)
            alpha, beta = _hyper_parameters(gamma, n_res, E_D, E_W)
        F = beta * E_D + alpha * E_W
        for key, value in zip(HISTORY_KEYS, (E_D, E_W, alpha, beta, gamma, mu)):
            history[key].append(value)
        if progress is not None:
            progress(epoch + 1, epochs)
    return LMBRResult(
        x=x, cost=F, E_D=E_D, E_W=E_W, alpha=alpha, beta=beta, gamma=gamma,
        status=status, message=message, nfev=nfev, njev=njev,
        history={k: np.asarray(v) for k, v in history.items()},
    )
