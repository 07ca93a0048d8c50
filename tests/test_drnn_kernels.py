"""The fast kernels of the DRNN training equal their plain formulations to rounding.

The structured Gram products (vodrnn.drnn.gram), the normal equations of the network
for every kind of row operator S, and whole LM-BR epochs against a reference written
the textbook way (explicit Jacobian, dense solves, explicit inverse for the trace).
"""

import numpy as np
import pytest
import scipy.sparse as sp

from vodrnn.drnn.gram import CHUNK, KronGram, pair_products, pairs
from vodrnn.drnn.lmbr import lmbr
from vodrnn.drnn.model import DRNN, FitData, Network, window_matrix


@pytest.mark.parametrize("n", [1, 2, 5, 6, 30])
def test_pair_products_cover_every_unordered_pair_once(n):
    rng = np.random.default_rng(n)
    V = rng.normal(size=(n, 7))
    P = pair_products(V)
    i, j = pairs(n)
    assert sorted(zip(np.minimum(i, j), np.maximum(i, j))) == [(a, b) for a in range(n) for b in range(a, n)]
    np.testing.assert_array_equal(P, V[i] * V[j])


@pytest.mark.parametrize("shape", [(5, 4, 37), (6, 3, 2500), (3, 12, 1), (4, 5, CHUNK), (4, 5, CHUNK + 1)])
@pytest.mark.parametrize("weighted", [False, True])
def test_the_structured_gram_equals_the_explicit_products_at_every_call(shape, weighted):
    n_s, n_x, m = shape
    rng = np.random.default_rng(m)
    X, d = rng.normal(size=(n_x, m)), (rng.uniform(0, 2, m) if weighted else None)
    gram_of = KronGram(X, d)
    for _ in range(2):  # one KronGram serves every epoch of a fit: a second call must not add to the first
        S, B = rng.normal(size=(n_s, m)), rng.normal(size=(4, m))
        gram, cross = gram_of(S, B)
        Z = (S.T[:, :, None] * X.T[:, None, :]).reshape(m, n_s * n_x)
        Zd = Z * (np.ones(m) if d is None else d)[:, None]
        np.testing.assert_allclose(gram, Zd.T @ Z, rtol=1e-12, atol=1e-12 * np.abs(Zd.T @ Z).max())
        np.testing.assert_allclose(cross, Zd.T @ B.T, rtol=1e-12, atol=1e-12 * np.abs(Zd.T @ B.T).max())


def _operators(m, rng):
    groups = np.repeat([0, 1, 2], [m // 3, m // 3, m - 2 * (m // 3)])
    windows = window_matrix(groups, (5, 10), 0.7)
    diag = sp.diags(np.sqrt(rng.uniform(0.1, 2.0, m)), format="csr")
    return {"none": None, "diagonal": diag,
            "identity+windows": sp.vstack([sp.identity(m, format="csr"), windows], format="csr"),
            "weights+windows": sp.vstack([diag, windows], format="csr"),
            "windows only": windows}


@pytest.mark.parametrize("kind", ["none", "diagonal", "identity+windows", "weights+windows", "windows only"])
@pytest.mark.parametrize("activation", ["logsig", "tanh"])
def test_normal_equations_equal_the_explicit_jacobian_for_any_row_operator(kind, activation):
    rng = np.random.default_rng(2)
    net = Network(4, 7, 3, activation)
    w = net.nguyen_widrow(rng)
    m = 1100  # more than one chunk of the Gram products
    X, Y = rng.uniform(-1, 1, (m, 4)), rng.uniform(-1, 1, (m, 3))
    S = _operators(m, rng)[kind]
    JtJ, Jtr, r = net.normal_equations(w, FitData.of(X, Y, S))
    J = net.jacobian(w, X)  # (M, O, P)
    E = net.forward(w, X) - Y
    if S is not None:
        J = np.einsum("gm,mop->gop", S.toarray(), J)
        E = S @ E
    J = J.reshape(-1, net.n_params)
    scale = np.abs(J.T @ J).max()
    np.testing.assert_allclose(r, E.ravel(), rtol=0, atol=1e-13)
    np.testing.assert_allclose(JtJ, J.T @ J, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(Jtr, J.T @ E.ravel(), rtol=0, atol=1e-12 * scale)


def _reference_lmbr(residuals, jacobian, x, epochs):
    """trainbr written plainly: explicit J, dense solves, explicit inverse for the trace."""
    n = x.size
    e = residuals(x)
    E_D, E_W = e @ e, x @ x
    gamma, mu = float(n), 0.005  # trainbr.m's start: gamk = numParameters before the first step
    beta = (e.size - gamma) / (2 * E_D)
    beta = beta if beta > 0 else 1.0
    alpha = gamma / (2 * E_W)
    F = beta * E_D + alpha * E_W
    history = []
    for _ in range(epochs):
        J = jacobian(x)
        e = residuals(x)
        H = beta * J.T @ J
        g = beta * J.T @ e + alpha * x
        while True:
            x_new = x - np.linalg.solve(H + (alpha + mu) * np.eye(n), g)
            e_new = residuals(x_new)
            F_new = beta * e_new @ e_new + alpha * x_new @ x_new
            if F_new < F:
                x, E_D, E_W = x_new, e_new @ e_new, x_new @ x_new
                mu = max(mu * 0.1, 1e-20)
                break
            mu *= 10.0
        gamma = n - alpha * np.trace(np.linalg.inv(H + alpha * np.eye(n)))
        alpha, beta = gamma / (2 * E_W), (e.size - gamma) / (2 * E_D)
        F = beta * E_D + alpha * E_W
        history.append((alpha, beta, gamma))
    return x, np.array(history)


@pytest.mark.parametrize("windows", [(), (10,)])
def test_lmbr_epochs_equal_the_reference_formulation(windows):
    rng = np.random.default_rng(5)
    m = 300
    X = rng.uniform(-1, 1, (m, 5))
    Y = np.column_stack([np.sin(2 * X[:, 0]), X[:, 1] * X[:, 2], X[:, 3]]) + rng.normal(0, 0.05, (m, 3))
    net = Network(5, 8, 3)
    S = None if not windows else sp.vstack([sp.identity(m, format="csr"),
                                            window_matrix(np.zeros(m, int), windows)], format="csr")

    def residuals(w):
        E = net.forward(w, X) - Y
        return (E if S is None else S @ E).ravel()

    def jacobian(w):
        J = net.jacobian(w, X)
        return (J if S is None else np.einsum("gm,mop->gop", S.toarray(), J)).reshape(-1, net.n_params)

    w0 = net.nguyen_widrow(np.random.default_rng(0))
    epochs = 25
    x_ref, hist_ref = _reference_lmbr(residuals, jacobian, w0, epochs)
    data = FitData.of(X, Y, S)
    out = lmbr(residuals, lambda w: net.normal_equations(w, data), w0, epochs=epochs, min_grad=0.0)
    assert out.njev == epochs
    np.testing.assert_allclose(out.x, x_ref, rtol=1e-10, atol=1e-10)
    hist = np.column_stack([out.history["alpha"], out.history["beta"], out.history["gamma"]])
    np.testing.assert_allclose(hist, hist_ref, rtol=1e-9)


def test_drnn_fit_does_not_depend_on_the_thread_count():
    rng = np.random.default_rng(6)
    X, Y = rng.uniform(-1, 1, (200, 11)), rng.uniform(-1, 1, (200, 3))
    net = Network(11, 6, 3)
    w0 = net.nguyen_widrow(rng)
    data = FitData.of(X, Y, None)
    runs = [lmbr(lambda w: (net.forward(w, X) - Y).ravel(),
                 lambda w: net.normal_equations(w, data), w0, epochs=5, threads=t).x for t in (1, 2)]
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-10, atol=1e-12)
    assert DRNN(hidden=6, epochs=3).fit(X, Y).fit_info_["epochs"] == 3
