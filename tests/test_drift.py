"""Drift objectives, robust reweighting, causal context and validated shrink of the correctors."""

import numpy as np

from vodrnn.drnn.correctors import AffineCorrector, load_corrector, make_corrector
from vodrnn.drnn.drift import cauchy_weights, ewma_context, integrated_rmse, residual_operator
from vodrnn.drnn.model import DRNN


def _turns(n, rng):
    """Ground-truth increments (n, 3) [rad]: slow yaw turns plus small pitch and roll wiggles."""
    yaw = 0.02 * np.sin(np.arange(n) / 40.0 + rng.uniform(0, 6))
    return np.column_stack([rng.normal(0, 1e-3, n), yaw, rng.normal(0, 1e-3, n)])


def test_window_objective_beats_per_frame_least_squares_on_integrated_drift():
    # Heavy white noise on the VO increments: per-frame LS shrinks the map (the best
    # per-frame predictor), which under-rotates every slow turn; window sums average the
    # noise out and keep the gain, so the integrated orientation drifts much less.
    rng = np.random.default_rng(0)
    Y = np.vstack([_turns(3000, rng), _turns(1000, rng)])
    X = Y * [1.0, 1.03, 1.0] + [2e-4, 0, 0] + rng.normal(0, 0.005, Y.shape)
    groups = np.repeat([0, 1], [3000, 1000])
    train, test = groups == 0, groups == 1
    per_frame = AffineCorrector().fit(X[train], Y[train])
    drift = AffineCorrector(windows=(10, 50, 200), window_weight=4.0).fit(X[train], Y[train])
    e_vo, e_ls, e_dr = (integrated_rmse(x, Y[test]) for x in
                        (X[test], per_frame.predict(X[test]), drift.predict(X[test])))
    assert e_dr < 0.8 * e_ls and e_dr < 0.6 * e_vo  # the rest is the integrated white noise
    assert abs(drift.coef_[1, 1] - 1 / 1.03) < 0.02 < 0.05 < abs(per_frame.coef_[1, 1] - 1 / 1.03)


def test_causal_context_removes_a_random_walk_bias_and_is_causal():
    # The VO's bias follows a slow random walk; the exponentially weighted mean of past
    # increments sees it (the true motion averages out), a map of the current increment cannot.
    rng = np.random.default_rng(1)
    n = 6000
    Y = rng.normal(0, 2e-3, (n, 3))
    bias = np.cumsum(rng.normal(0, 2e-5, (n, 3)), axis=0)
    X = Y + bias + rng.normal(0, 1e-4, Y.shape)
    train, test = slice(0, 4000), slice(4000, n)
    plain = AffineCorrector(loss="cauchy", windows=(50,)).fit(X[train], Y[train])
    context = AffineCorrector(loss="cauchy", windows=(50,), context=(100.0,)).fit(X[train], Y[train])
    e_plain = integrated_rmse(plain.predict(X[test]), Y[test])
    e_ctx = integrated_rmse(context.predict(X[test]), Y[test])
    assert e_ctx < 0.5 * e_plain
    # causal: a prediction on a stream equals the prediction made with only the rows so far
    full = context.predict(X[test])
    for k in (1, 2, 17, 500, 1999):
        np.testing.assert_allclose(context.predict(X[4000:4000 + k])[-1], full[k - 1], rtol=0, atol=1e-15)
    changed = X[test].copy()
    changed[1000:] += 1.0  # the future does not change the past
    np.testing.assert_array_equal(context.predict(changed)[:1000], full[:1000])


def test_ewma_context_uses_previous_rows_only_and_restarts_at_segments():
    xi = np.arange(12, dtype=float).reshape(4, 3)
    c = ewma_context(xi, (2.0,), groups=[0, 0, 1, 1])
    np.testing.assert_allclose(c, [[0, 0, 0], [0, 0.5, 1], [0, 0, 0], [3, 3.5, 4]])


def test_residual_operator_weights_frames_and_their_window_sums():
    S = residual_operator(np.zeros(4), (2,), 1.0, weights=[1.0, 0.0, 1.0, 0.25]).toarray()
    np.testing.assert_allclose(S[:4], np.diag([1.0, 0.0, 1.0, 0.5]))
    np.testing.assert_allclose(S[4:], [[1 / np.sqrt(2), 0, 0, 0], [0, 0, 1 / np.sqrt(2), 0.25 / np.sqrt(2)]])
    assert residual_operator(np.zeros(4), (), 1.0) is None
    w = cauchy_weights(np.r_[np.ones(99), 100.0][:, None])
    np.testing.assert_allclose(w, 1 / (1 + (np.r_[np.ones(99), 100.0] / (2.385 * 1.4826)) ** 2))
    assert w[-1] < 2e-3 and np.all(w[:-1] > 0.9)


def test_robust_drnn_ignores_planted_gross_outliers():
    rng = np.random.default_rng(2)
    X = rng.normal(0, 0.02, (1500, 3))
    Y = 0.95 * X + [3e-3, 0, 0] + rng.normal(0, 1e-4, X.shape)
    bad = rng.choice(1500, 40, replace=False)
    Y[bad] += rng.choice([-1, 1], (40, 3)) * 0.05  # 2.7 % gross failures of 3 degrees
    X_test = rng.normal(0, 0.02, (500, 3))
    truth = 0.95 * X_test + [3e-3, 0, 0]
    options = dict(hidden=4, epochs=60, input_columns=(0, 1, 2), seed=0)
    plain = DRNN(**options).fit(X, Y)
    robust = DRNN(robust=True, **options).fit(X, Y)
    err_plain = np.sqrt(np.mean((plain.predict(X_test) - truth) ** 2))
    err_robust = np.sqrt(np.mean((robust.predict(X_test) - truth) ** 2))
    assert err_robust < 0.3 * err_plain
    assert 40 <= robust.fit_info_["downweighted"] <= 150 and robust.fit_info_["epochs"] <= 60


def test_validation_falls_back_to_the_vo_when_correction_does_not_generalise(tmp_path):
    # Each training part has its own bias: whatever is learnt on the others hurts the held-out one.
    rng = np.random.default_rng(3)
    Y = np.vstack([_turns(800, rng) for _ in range(3)])
    folds = np.repeat([0, 1, 2], 800)
    X = Y + np.array([[2e-3, 0, 0], [0, 0, 0], [-2e-3, 0, 0]])[folds] + rng.normal(0, 1e-4, Y.shape)
    for corrector in (make_corrector("affine_drift"),
                      DRNN(hidden=3, epochs=20, validation_epochs=10, input_columns=(0, 1, 2),
                           validate=True, name="small")):
        corrector.fit(X, Y, groups=folds, folds=folds)
        assert corrector.fit_info_["shrink"] == 0.0
        np.testing.assert_allclose(corrector.predict(X), X, atol=1e-15)
        corrector.save(tmp_path / "m.npz")
        reader = DRNN.load if isinstance(corrector, DRNN) else load_corrector  # "small" is no registry name
        np.testing.assert_array_equal(reader(tmp_path / "m.npz").predict(X), X)
    # a bias shared by every part is kept: validation lets the correction through
    X = Y + [1e-3, 0, 0] + rng.normal(0, 1e-4, Y.shape)
    affine = make_corrector("affine_drift").fit(X, Y, groups=folds, folds=folds)
    assert affine.fit_info_["shrink"] == 1.0
    assert integrated_rmse(affine.predict(X), Y) < 0.2 * integrated_rmse(X, Y)


def test_affine_model_files_of_the_first_format_still_load(tmp_path):
    from vodrnn.drnn import _store

    coef = np.vstack([np.eye(3), [1e-3, 0, 0]])
    _store.save_model(tmp_path / "old.npz", {"kind": "affine", "name": "affine", "input_columns": [0, 1, 2],
                                             "n_out": 3, "loss": "linear"}, {"coef": coef})
    X = np.random.default_rng(4).normal(size=(5, 3))
    np.testing.assert_allclose(load_corrector(tmp_path / "old.npz").predict(X), X + [1e-3, 0, 0])


def test_fold_groups_split_the_rows_around_a_held_out_block_and_keep_the_run_layer_segments():
    from vodrnn.drnn.drift import fold_groups
    from vodrnn.drnn.model import window_matrix

    # one segment (groups=None), three block folds: fold 1 held out joins blocks 0 and 2 unless split
    groups, folds = np.zeros(30, dtype=np.int64), np.repeat([0, 1, 2], 10)
    seg = fold_groups(groups, folds)
    train = folds != 1
    assert len(np.unique(seg[train])) == 2  # rows 0-9 and 20-29 are two segments, not one
    for labels, spans in ((seg[train], False), (groups[train], True)):  # with and without the split
        W = window_matrix(labels, (7,)).toarray()  # windows of 7 over two blocks of 10 rows
        assert np.any((W[:, :10] != 0).any(axis=1) & (W[:, 10:] != 0).any(axis=1)) == spans
    # the run layer's groups already change wherever the folds do (stack offsets them per part):
    # the same segments, so the same windows and contexts
    groups = np.r_[np.zeros(8), np.ones(7), np.full(10, 2), np.full(5, 3)].astype(np.int64)
    folds = np.r_[np.zeros(15), np.ones(15)].astype(np.int64)
    seg = fold_groups(groups, folds)
    assert np.array_equal(np.r_[False, seg[1:] != seg[:-1]], np.r_[False, groups[1:] != groups[:-1]])
