"""Every corrector checks the arrays given to fit and predict, with one message for each mistake."""

import copy
import json

import numpy as np
import pytest

from vodrnn.drnn.checks import NotFittedError
from vodrnn.drnn.correctors import CORRECTORS, make_corrector


@pytest.fixture(scope="module")
def rows():
    rng = np.random.default_rng(0)
    X = np.hstack([rng.normal(0, 1e-2, (120, 3)), rng.normal(0, 1, (120, 8))])  # increments, moments
    return X, 1.01 * X[:, :3] + rng.normal(0, 1e-4, (120, 3))


@pytest.mark.parametrize("name", ["drnn", "drnn3", "affine", "affine_drift"])
def test_bad_training_arrays_are_one_clear_error(name, rows):
    X, Y = rows
    model = make_corrector(name, epochs=2)
    cases = [((X[:, 0], Y), "X must be 2-D"),
             ((X, Y[:-1]), "X has 120 rows but Y 119"),
             ((X[:1], Y[:1]), "needs at least 2 training rows")]
    if name != "drnn":  # the paper's network reads every column it is given; these need the increment
        cases.append(((X[:, :2], Y), "X needs at least 3 columns"))
    bad = X.copy()
    bad[7, 4 if name == "drnn" else 1] = np.nan
    cases.append(((bad, Y), "X has a non-finite value in row 7"))
    for (x, y), message in cases:
        with pytest.raises(ValueError, match=f"{name}.fit: {message}"):
            model.fit(x, y)


@pytest.mark.parametrize("name", sorted(CORRECTORS))
def test_predict_before_fit_and_one_frame_as_1d(name, rows):
    X, Y = rows
    model = make_corrector(name, epochs=2)
    with pytest.raises(NotFittedError, match=f"{name} is not fitted"):
        model.predict(X)
    with pytest.raises(NotFittedError):
        model.save("never.npz")
    model.fit(X, Y)
    with pytest.raises(ValueError, match=r"X must be 2-D .* one frame is X\[None, :\]"):
        model.predict(X[0])  # was: a (11, 3) answer from broadcasting, without a word
    assert model.predict(X[:1]).shape == (1, 3)


def test_a_network_on_all_columns_takes_exactly_its_columns(rows):
    X, Y = rows
    model = make_corrector("drnn", epochs=2).fit(X, Y)
    with pytest.raises(ValueError, match=r"drnn.predict: X needs 11 columns \(as in training\), got 3"):
        model.predict(X[:, :3])
    with pytest.raises(ValueError, match="got 12"):
        model.predict(np.hstack([X, X[:, :1]]))


def test_a_misspelt_option_of_an_affine_corrector_is_an_error():
    with pytest.raises(TypeError, match="affine: unknown option"):
        make_corrector("affine", epoch=5)
    make_corrector("affine", epochs=5, seed=1)  # the networks' training options are accepted (and unused)


@pytest.mark.parametrize("name", sorted(CORRECTORS))
def test_parameters_follow_the_scikit_learn_protocol(name):
    model = make_corrector(name)
    params = model.get_params(deep=True)
    clone = type(model)(**params)  # what sklearn.base.clone does
    assert clone.get_params() == params
    assert model.set_params(name="renamed") is model and model.get_params()["name"] == "renamed"
    with pytest.raises(ValueError, match="has no parameter"):
        model.set_params(no_such_option=1)


@pytest.mark.parametrize("name", sorted(CORRECTORS))
def test_init_keeps_each_parameter_it_is_given_as_sklearn_clone_requires(name):
    params = make_corrector(name).get_params(deep=False)
    # sklearn.base.clone copies each parameter (a tuple entry by entry, into a new tuple), builds
    # type(c)(**copies) and requires get_params() to return the very objects it passed
    copies = {k: tuple(list(v)) if isinstance(v, tuple) else copy.deepcopy(v) for k, v in params.items()}
    got = type(make_corrector(name))(**copies).get_params(deep=False)
    assert all(got[k] is copies[k] for k in params), [k for k in params if got[k] is not copies[k]]
    # was: lists for the stored tuples (windows, input_columns, context)
    # a model file's JSON gives lists: they become the tuples again
    assert type(make_corrector(name))(**json.loads(json.dumps(params))).get_params() == params


def test_set_params_checks_values_as_init_does():
    with pytest.raises(ValueError, match="activation must be one of"):
        make_corrector("drnn").set_params(activation="relu")
    with pytest.raises(ValueError, match="loss must be"):
        make_corrector("affine").set_params(loss="huber")


@pytest.mark.parametrize("make, message", [
    (lambda: make_corrector("drnn", epochs=0), "epochs must be an integer >= 1, got 0"),
    (lambda: make_corrector("drnn", hidden=0), "hidden must be an integer >= 1"),
    (lambda: make_corrector("drnn", hidden="30"), "hidden must be an integer >= 1, got '30'"),
    (lambda: make_corrector("drnn", epochs=2.5), "epochs must be an integer"),
    (lambda: make_corrector("drnn").set_params(windows=(0,)), "windows entry must be an integer >= 1"),
    (lambda: make_corrector("drnn").set_params(input_columns=()), "input_columns must name at least one"),
    (lambda: make_corrector("drnn").set_params(window_weight=float("nan")), "window_weight must be a finite"),
    (lambda: make_corrector("affine").set_params(input_columns=(-1,)), "input_columns entry must be an integer >= 0"),
    (lambda: make_corrector("affine").set_params(context=(0.0,)), "context time constants must be >= 1"),
    (lambda: make_corrector("affine").set_params(context=(0.5,)), "context time constants must be >= 1"),
])
def test_hyper_parameter_values_are_checked_as_given(make, message):
    # were: an untrained network reported as fitted (epochs 0), ZeroDivisionError (context 0), numpy errors
    with pytest.raises(ValueError, match=message):
        make()


def test_numpy_numbers_as_hyper_parameters_give_a_model_that_saves(rows, tmp_path):
    X, Y = rows
    model = make_corrector("drnn", hidden=np.int64(4), epochs=np.int64(2), seed=np.int32(1)).fit(X, Y)
    assert type(model.get_params()["hidden"]) is int
    model.save(tmp_path / "m.npz")  # was: TypeError (int64 not JSON serialisable) after the whole fit
    assert make_corrector("drnn", seed=None).get_params()["seed"] is None  # a fresh start each fit


@pytest.mark.parametrize("name", ["drnn", "affine", "drnn_drift", "drnn3", "affine_drift"])
def test_groups_and_folds_of_the_wrong_length_are_refused(name, rows):
    X, Y = rows
    model = make_corrector(name, epochs=2)
    for option in ("groups", "folds"):  # were ignored without a word, or a numpy broadcast error
        with pytest.raises(ValueError, match=f"{name}.fit: {option} must have one label a row of X, 120, got "
                                             r"shape \(50,\)"):
            model.fit(X, Y, **{option: np.zeros(50, int)})


@pytest.mark.parametrize("name", ["drnn3", "affine_drift"])
def test_validation_says_what_it_needs(name, rows):
    X, Y = rows
    model = make_corrector(name, epochs=2)
    with pytest.raises(ValueError, match=f"{name}.fit: leaving fold 0 out for validation keeps 1 training row"):
        model.fit(X[:2], Y[:2], folds=[0, 1])  # was: "needs at least 2 training rows, got 1" of 2 given
    with pytest.raises(ValueError, match=f"{name}.fit: validation .* Y needs 3 columns, got 1"):
        model.fit(X, Y[:, :1])  # was: a reshape error inside the validation


@pytest.mark.parametrize("name", ["affine", "affine_robust", "affine_drift", "drnn"])
def test_predict_of_no_rows_is_an_empty_answer(name, rows):
    X, Y = rows
    model = make_corrector(name, epochs=2).fit(X, Y)
    assert model.predict(X[:0]).shape == (0, 3)  # the affine maps raised a reshape error
