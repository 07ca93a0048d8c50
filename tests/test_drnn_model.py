"""The DRNN network: Jacobian, structured normal equations, windows, storage."""

import numpy as np
import pytest
import scipy.sparse as sp

from vodrnn.drnn.lmbr import from_jacobian
from vodrnn.drnn.model import DRNN, FitData, Network, Scaler, window_matrix
from vodrnn.errors import InputError


@pytest.mark.parametrize("activation", ["logsig", "tanh"])
def test_analytic_jacobian_matches_finite_differences(activation):
    rng = np.random.default_rng(0)
    net = Network(11, 30, 3, activation)
    assert net.n_params == 453
    w = net.nguyen_widrow(rng)
    X = rng.uniform(-1, 1, (7, 11))
    J = net.jacobian(w, X)
    h = 1e-6
    fd = np.empty_like(J)
    for p in range(w.size):
        dw = np.zeros_like(w)
        dw[p] = h
        fd[:, :, p] = (net.forward(w + dw, X) - net.forward(w - dw, X)) / (2 * h)
    np.testing.assert_allclose(J, fd, atol=1e-7)


def test_structured_normal_equations_equal_the_plain_jacobian_product():
    rng = np.random.default_rng(1)
    net = Network(4, 6, 3)
    w = net.nguyen_widrow(rng)
    X, Y = rng.uniform(-1, 1, (40, 4)), rng.uniform(-1, 1, (40, 3))
    groups = np.repeat([0, 1, 2], [15, 20, 5])
    S = sp.vstack([sp.identity(40, format="csr"), window_matrix(groups, (5, 10), 0.7)], format="csr")
    JtJ, Jtr, r = net.normal_equations(w, FitData.of(X, Y, S))

    def residuals(v):
        return (S @ (net.forward(v, X) - Y)).ravel()

    def jacobian(v):
        J = net.jacobian(v, X)  # (M, O, P): a window row is the weighted sum of frame rows
        return np.einsum("gm,mop->gop", S.toarray(), J).reshape(-1, net.n_params)

    JtJ_ref, Jtr_ref, r_ref = from_jacobian(residuals, jacobian)(w)
    np.testing.assert_allclose(r, r_ref, atol=1e-12)
    np.testing.assert_allclose(JtJ, JtJ_ref, atol=1e-10)
    np.testing.assert_allclose(Jtr, Jtr_ref, atol=1e-10)


def test_windows_tile_segments_without_crossing_them():
    groups = np.array([0] * 12 + [1] * 3 + [0] * 10)  # a later run with label 0 is another segment
    S = window_matrix(groups, (5,), 1.0).toarray()
    assert S.shape == (2 + 0 + 2, 25)
    np.testing.assert_allclose(S.sum(axis=1), 5 / np.sqrt(5))
    np.testing.assert_array_equal(np.flatnonzero(S[1]), np.arange(5, 10))
    np.testing.assert_array_equal(np.flatnonzero(S[2]), np.arange(15, 20))
    assert not S[:, 10:15].any()  # trailing 2 frames of run 1 and the short run 2 are left out


def test_scalers_map_to_unit_box_and_robust_ignores_outliers():
    rng = np.random.default_rng(2)
    V = rng.normal(size=(1000, 2))
    V[0, 0] = 1e4
    mm = Scaler.fit(V, "minmax")
    Z = mm.forward(V)
    np.testing.assert_allclose(Z.min(axis=0), -1)
    np.testing.assert_allclose(Z.max(axis=0), 1)
    np.testing.assert_allclose(mm.inverse(Z), V)
    rb = Scaler.fit(V, "robust").forward(V)
    assert np.std(rb[1:, 0]) > 0.3 > 50 * np.std(Z[1:, 0])  # min-max squashes the bulk
    assert rb.max() <= 2.0


def test_fit_predict_and_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (400, 11))
    Y = np.column_stack([1.016 * X[:, 0], X[:, 1] + 0.01, np.tanh(X[:, 2] + X[:, 3])])
    model = DRNN(hidden=10, epochs=60, normalisation="robust", windows=(10,), seed=0).fit(
        X, Y, groups=np.repeat(np.arange(4), 100))
    assert np.sqrt(np.mean((model.predict(X) - Y) ** 2)) < 0.02
    assert model.fit_info_["windows"] == 4 * 10
    path = tmp_path / "m.npz"
    model.save(path)
    loaded = DRNN.load(path)
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    assert loaded.get_params() == model.get_params()
    np.testing.assert_array_equal(loaded.history_["gamma"], model.history_["gamma"])


def test_same_seed_same_model():
    rng = np.random.default_rng(4)
    X, Y = rng.uniform(-1, 1, (100, 3)), rng.uniform(-1, 1, (100, 3))
    a = DRNN(hidden=5, epochs=10, seed=7).fit(X, Y).weights_
    b = DRNN(hidden=5, epochs=10, seed=7).fit(X, Y).weights_
    c = DRNN(hidden=5, epochs=10, seed=8).fit(X, Y).weights_
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_progress_counts_the_validation_folds_then_the_fit():
    rng = np.random.default_rng(5)
    X = rng.uniform(-1e-2, 1e-2, (150, 3))
    Y = 1.01 * X + rng.normal(0, 1e-4, X.shape)
    seen = []
    DRNN(hidden=4, epochs=6, validate=True, validation_epochs=3, min_grad=0.0, seed=0).fit(
        X, Y, folds=np.repeat([0, 1, 2], 50), progress=lambda done, total: seen.append((done, total)))
    assert {total for _, total in seen} == {3 * 3 + 6}  # three folds of 3 epochs, then 6
    done = [d for d, _ in seen]
    assert done == sorted(done) and done[0] <= 3 and done[-1] == 15


def test_wrong_or_corrupted_model_file_is_an_input_error(tmp_path):
    rng = np.random.default_rng(5)
    model = DRNN(hidden=4, epochs=3).fit(rng.uniform(size=(30, 3)), rng.uniform(size=(30, 3)))
    good = tmp_path / "m.npz"
    model.save(good)
    data = good.read_bytes()
    bad = tmp_path / "bad.npz"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="bad.npz"):
        DRNN.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, weights=np.zeros(3))
    with pytest.raises(InputError, match="other.npz"):
        DRNN.load(other)
    with pytest.raises(InputError, match="missing.npz"):
        DRNN.load(tmp_path / "missing.npz")
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["weights"] = arrays["weights"][:-1]
    short = tmp_path / "short.npz"
    np.savez(short, **arrays)
    with pytest.raises(InputError, match="weights"):
        DRNN.load(short)
