"""Online correction frame by frame gives the batch correction's increments."""

import numpy as np
import pytest

from vodrnn.drnn.correct import predict_runs
from vodrnn.drnn.correctors import CORRECTORS, AffineCorrector, make_corrector
from vodrnn.drnn.online import OnlineCorrector


@pytest.fixture(scope="module")
def stream():
    """Increments of a drive with a slowly varying bias, moments, and frames the VO lost."""
    rng = np.random.default_rng(2)
    n = 400
    truth = np.column_stack([rng.normal(0, 2e-4, n), 0.01 * np.sin(np.arange(n) / 30), rng.normal(0, 2e-4, n)])
    bias = 1e-4 * np.sin(np.arange(n) / 80)[:, None]
    xi = 1.02 * truth + bias + rng.normal(0, 5e-5, (n, 3))
    X = np.hstack([xi, rng.normal(0, 1, (n, 8))])
    ok = np.ones(n, dtype=bool)
    ok[[50, 51, 200, 333]] = False
    return X, truth, ok


@pytest.mark.parametrize("name", ["affine_context", *sorted(CORRECTORS)])
def test_step_by_step_is_the_batch_correction(stream, name):
    X, truth, ok = stream
    corrector = (AffineCorrector(name=name, context=(30.0,)) if name == "affine_context"  # a causal context
                 else make_corrector(name, epochs=5))
    corrector.fit(X[ok], truth[ok], folds=np.repeat([0, 1], [200, len(X[ok]) - 200]))
    batch = predict_runs(corrector, X, X[:, :3], ok)
    online = OnlineCorrector(corrector)
    steps = np.array([online.step(x, bool(good)) for x, good in zip(X, ok)])
    np.testing.assert_allclose(steps, batch, rtol=0, atol=1e-16)  # equal to rounding, as the README says
    np.testing.assert_array_equal(steps[~ok], X[~ok, :3])  # lost frames keep the VO's increment


def test_the_context_is_what_one_row_at_a_time_predict_gets_wrong(stream):
    X, truth, ok = stream
    corrector = AffineCorrector(name="affine_context", context=(30.0,)).fit(X[ok], truth[ok])
    row_by_row = np.array([corrector.predict(x[None])[0] for x in X[:50]])
    assert np.max(np.abs(row_by_row - corrector.predict(X[:50]))) > 1e-6  # each row alone has no past
    online = OnlineCorrector(corrector)
    np.testing.assert_allclose([online.step(x) for x in X[:50]], corrector.predict(X[:50]), atol=1e-12)
    online.reset()  # a new sequence: the context starts again
    np.testing.assert_allclose(online.step(X[0]), corrector.predict(X[:1])[0], atol=1e-12)
    with pytest.raises(ValueError, match=r"step takes one frame's inputs \(D,\)"):
        online.step(X[:2])


def test_an_online_corrector_needs_a_fitted_one_and_the_increment():
    from vodrnn.drnn.checks import NotFittedError
    from vodrnn.drnn.correctors import make_corrector
    from vodrnn.drnn.online import OnlineCorrector

    with pytest.raises(NotFittedError, match="affine is not fitted"):  # was: AttributeError 'context_'
        OnlineCorrector(make_corrector("affine"))
    for missing, got in [(None, "None"), ("affine.npz", "a str")]:  # was: "NoneType is not fitted"
        with pytest.raises(ValueError, match=f"needs a fitted corrector .*, got {got}$"):
            OnlineCorrector(missing)
    X = np.random.default_rng(0).normal(0, 1e-2, (60, 11))
    online = OnlineCorrector(make_corrector("affine").fit(X, X[:, :3]))
    with pytest.raises(ValueError, match="the VO's rotation increment first"):
        online.step(np.zeros(2), ok=False)  # was: returned [0, 0] as a frame's increment
