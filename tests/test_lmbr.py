"""Levenberg-Marquardt with Bayesian regularisation on a small generic model and on the DRNN."""

import numpy as np
import pytest

from vodrnn.drnn.lmbr import from_jacobian, lmbr
from vodrnn.drnn.model import DRNN


def _exp_model(t):
    """Residual and Jacobian of y = a exp(b t) + c for parameters (a, b, c)."""
    def residuals(x, y):
        return x[0] * np.exp(x[1] * t) + x[2] - y

    def jacobian(x):
        e = np.exp(x[1] * t)
        return np.column_stack([e, x[0] * t * e, np.ones_like(t)])
    return residuals, jacobian


def test_lm_fits_a_known_noisy_function():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 2, 200)
    truth = np.array([1.5, -1.2, 0.3])
    y = truth[0] * np.exp(truth[1] * t) + truth[2] + rng.normal(0, 0.01, t.size)
    res, jac = _exp_model(t)
    fun = lambda x: res(x, y)  # noqa: E731
    out = lmbr(fun, from_jacobian(fun, jac), np.array([1.0, 0.0, 0.0]), epochs=200)
    np.testing.assert_allclose(out.x, truth, atol=0.03)
    # beta estimates 1 / (2 sigma^2) of the noise
    assert out.beta == pytest.approx(1 / (2 * 0.01**2), rel=0.3)
    assert set(out.history) == {"E_D", "E_W", "alpha", "beta", "gamma", "mu"}
    assert len(out.history["E_D"]) == out.njev - (out.status != 0)  # a stopped epoch records nothing
    assert out.gamma == pytest.approx(3, abs=0.1)  # all three parameters are well determined


def _sine_data(n, rng, noise):
    x = rng.uniform(-1, 1, (n, 1))
    return x, np.sin(3 * x) + rng.normal(0, noise, (n, 1))


def test_bayesian_regularisation_generalises_better_than_plain_lm_on_few_noisy_samples():
    rng = np.random.default_rng(0)
    X, Y = _sine_data(25, rng, 0.2)
    Xt = np.linspace(-1, 1, 400)[:, None]
    errors = {}
    for reg in (True, False):
        model = DRNN(hidden=20, epochs=300, regularise=reg, seed=3).fit(X, Y)
        errors[reg] = np.sqrt(np.mean((model.predict(Xt) - np.sin(3 * Xt)) ** 2))
        if reg:
            gamma = model.fit_info_["gamma"]
            n_params = model.weights_.size
    assert errors[True] < 0.5 * errors[False]
    assert errors[True] < 0.15
    assert gamma < 0.5 * n_params  # 61 parameters, far fewer effectively used


def test_progress_callback_and_stop_on_min_grad():
    t = np.linspace(0, 1, 50)
    y = 2.0 * t + 1.0
    fun = lambda x: x[0] * t + x[1] - y  # noqa: E731
    jac = lambda x: np.column_stack([t, np.ones_like(t)])  # noqa: E731
    calls = []
    out = lmbr(fun, from_jacobian(fun, jac), np.zeros(2), epochs=50, regularise=False,
               progress=lambda d, n: calls.append((d, n)))
    np.testing.assert_allclose(out.x, [2.0, 1.0], atol=1e-6)
    assert out.status == 1 and out.njev < 50
    assert calls and calls[-1][1] == 50 and calls[0] == (1, 50)


def test_fewer_residuals_than_parameters_keep_beta_positive_and_gamma_below_both_counts():
    # 12 samples x 1 output = 12 residuals for the 31 weights of a 1-10-1 network: trainbr's start
    # (beta = (n - N) / (2 E_D) <= 0 -> 1) and gamma <= rank(J^T J) <= n keep beta positive.
    rng = np.random.default_rng(2)
    X, Y = _sine_data(12, rng, 0.1)
    model = DRNN(hidden=10, epochs=60, seed=1).fit(X, Y)
    h = model.history_
    assert np.all(h["beta"] > 0) and np.all(h["alpha"] > 0)
    assert np.all((h["gamma"] >= 0) & (h["gamma"] <= 12 + 1e-6))
    assert model.fit_info_["gamma"] > 1  # the fit uses some parameters (not a collapse to 0)


def test_the_first_step_is_regularised_as_in_trainbr():
    # trainbr sets gamma = N, beta = (n - N) / (2 E_D), alpha = N / (2 E_W) before its first step;
    # the first accepted step therefore lowers beta E_D + alpha E_W, not E_D alone.
    t = np.linspace(0, 2, 40)
    y = 1.5 * np.exp(-1.2 * t) + 0.3 + np.random.default_rng(3).normal(0, 0.05, t.size)
    res, jac = _exp_model(t)
    fun = lambda x: res(x, y)  # noqa: E731
    x0 = np.array([1.0, 0.0, 0.0])
    e0 = fun(x0)
    beta0, alpha0 = (t.size - 3) / (2 * e0 @ e0), 3 / (2 * x0 @ x0)
    J, e = jac(x0), e0
    step = -np.linalg.solve(beta0 * J.T @ J + (alpha0 + 0.005) * np.eye(3), beta0 * J.T @ e + alpha0 * x0)
    out = lmbr(fun, from_jacobian(fun, jac), x0, epochs=1)
    np.testing.assert_allclose(out.x, x0 + step, rtol=1e-12)


def test_a_robust_fit_keeps_the_history_of_every_irls_pass():
    from vodrnn.drnn.model import IRLS_PASSES
    rng = np.random.default_rng(4)
    X, Y = _sine_data(200, rng, 0.05)
    model = DRNN(hidden=5, epochs=30, robust=True, seed=0).fit(X, Y)
    n = len(model.history_["E_D"])
    # each pass records its epochs (one that stops early records all but its stopped epoch)
    assert model.fit_info_["epochs"] - IRLS_PASSES <= n <= model.fit_info_["epochs"]
    assert n > 30 // IRLS_PASSES
    assert model.fit_info_["epochs_asked"] == 30 and model.fit_info_["epochs"] <= 30
