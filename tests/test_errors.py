"""Bad input raises a named ValueError subclass and leaves the model as it was."""

import numpy as np
import pytest

import etmpc
from etmpc import InvalidArgumentError, ModelFormatError, NotFittedError


@pytest.fixture
def fitted(rng):
    X = rng.normal(size=(20, 3))
    y = rng.normal(size=20)
    return etmpc.LSSVR().fit(X, y), X, y


def snapshot(model):
    return model.alpha_.copy(), model.bias_, model.n_samples_


@pytest.mark.parametrize(
    "X, y, arg",
    [
        (np.empty((0, 3)), np.empty(0), "X"),
        (np.ones((5, 3)), np.ones(4), "y"),
        (np.ones((5, 0)), np.ones(5), "X"),
        (np.ones(5), np.ones(5), "X"),
        ([[1.0, np.nan, 0.0]] * 5, np.ones(5), "X"),
        ([[1.0, np.inf, 0.0]] * 5, np.ones(5), "X"),
        (np.ones((5, 3)), [1, 2, np.nan, 4, 5], "Y"),
        (np.ones((5, 3)), np.ones((5, 2, 1)), "y"),
        ([["a", "b", "c"]] * 5, np.ones(5), "X"),
        (np.ones((5, 3)), None, "y"),
    ],
)
def test_bad_training_data(fitted, X, y, arg):
    model, *_ = fitted
    before = snapshot(model)
    with pytest.raises(InvalidArgumentError) as info:
        model.fit(X, y)
    assert str(info.value).startswith(arg + ":")
    assert isinstance(info.value, ValueError)
    after = snapshot(model)
    np.testing.assert_array_equal(after[0], before[0])
    assert after[1:] == before[1:]


@pytest.mark.parametrize(
    "params, arg",
    [
        ({"gamma": 0.0}, "gamma"),
        ({"gamma": -1.0}, "gamma"),
        ({"gamma": np.nan}, "gamma"),
        ({"c": 0.0}, "c"),
        ({"c": -5.0}, "c"),
        ({"c": np.inf}, "c"),
        ({"kernel": "poly"}, "kernel"),
    ],
)
def test_bad_hyperparameters(fitted, params, arg):
    model, X, y = fitted
    before = snapshot(model)
    model.set_params(**params)
    with pytest.raises(InvalidArgumentError, match=f"^{arg}:"):
        model.fit(X, y)
    np.testing.assert_array_equal(model.alpha_, before[0])


def test_bad_predict_input(fitted):
    model, X, _ = fitted
    with pytest.raises(InvalidArgumentError, match="^X has 4 features.*expecting 3"):
        model.predict(np.ones((2, 4)))
    with pytest.raises(InvalidArgumentError, match="^X:"):
        model.predict(np.ones(3))
    with pytest.raises(InvalidArgumentError, match="^X:.*non-finite"):
        model.predict([[0.0, np.nan, 1.0]])
    with pytest.raises(InvalidArgumentError, match="^x:"):
        model.predict_one(np.ones(2))
    with pytest.raises(InvalidArgumentError, match="^x:.*non-finite"):
        model.predict_one(np.array([0.0, np.inf, 1.0]))
    with pytest.raises(InvalidArgumentError, match="^x:"):
        model.jacobian([1.0, 2.0, 3.0, 4.0])


def test_use_before_fit():
    m = etmpc.LSSVR()
    for call in (
        lambda: m.predict(np.ones((1, 2))),
        lambda: m.predict_one([1.0]),
        m.loo_residuals,
        m.lipschitz_bound,
        lambda: m.jacobian([1.0]),
        lambda: m.save("x.json"),
    ):
        with pytest.raises(NotFittedError):
            call()
    w = etmpc.OnlineLSSVR(window=5)
    for call in (
        lambda: w.predict(np.ones((1, 2))),
        lambda: w.predict_one([1.0]),
        w.loo_residuals,
        w.lipschitz_bound,
        w.refit,
    ):
        with pytest.raises(NotFittedError):
            call()
    assert issubclass(NotFittedError, ValueError)


def test_loo_needs_two_samples():
    m = etmpc.LSSVR().fit([[1.0]], [2.0])
    assert m.predict_one([1.0]) == pytest.approx(2.0)
    with pytest.raises(InvalidArgumentError, match="at least 2"):
        m.loo_residuals()


@pytest.mark.parametrize(
    "kwargs, arg",
    [
        ({"window": 1}, "window"),
        ({"window": 0}, "window"),
        ({"window": 2.5}, "window"),
        ({"gamma": 0.0}, "gamma"),
        ({"c": -1.0}, "c"),
        ({"input_scale": [1.0, -2.0]}, "input_scale"),
        ({"input_scale": [np.nan]}, "input_scale"),
        ({"kernel": "linear"}, "kernel"),
    ],
)
def test_bad_online_parameters(kwargs, arg):
    with pytest.raises(InvalidArgumentError, match=f"^{arg}:"):
        etmpc.OnlineLSSVR(**kwargs)


def test_failed_update_changes_nothing(rng):
    w = etmpc.OnlineLSSVR(window=4, input_scale=[1.0, 2.0])
    with pytest.raises(InvalidArgumentError, match="^input_scale: has 2 entries but the first sample x has 3"):
        w.update([1.0, 2.0, 3.0], 1.0)
    for x, y in zip(rng.normal(size=(6, 2)), rng.normal(size=6)):
        w.update(x, y)
    before = (w.alpha_.copy(), w.bias_, w.window_X_.copy(), w.n_updates_)
    for x, y, arg in [
        ([1.0], 0.0, "x"),
        ([1.0, np.nan], 0.0, "x"),
        ([1.0, 2.0], np.inf, "y"),
        ([1.0, 2.0], [1.0, 2.0], "y"),
        ("ab", 0.0, "x"),
    ]:
        with pytest.raises(InvalidArgumentError, match=f"^{arg}:"):
            w.update(x, y)
    np.testing.assert_array_equal(w.alpha_, before[0])
    assert w.bias_ == before[1] and w.n_updates_ == before[3]
    np.testing.assert_array_equal(w.window_X_, before[2])


@pytest.mark.parametrize(
    "content",
    [
        b"not json at all",
        b"\x89PNG\r\n\x1a\n\x00\x00",
        b'{"format": "something.else", "model": {}}',
        b"[1, 2, 3]",
        b'{"format": "etmpc.LSSVR", "model": {"format": "etmpc.lssvr", "version": 1}}',
    ],
)
def test_load_rejects_files_that_are_not_saved_models(tmp_path, content):
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    with pytest.raises(ModelFormatError, match="^path:"):
        etmpc.LSSVR.load(path)
    assert issubclass(ModelFormatError, ValueError)


def test_load_rejects_inconsistent_arrays(tmp_path, fitted):
    import json

    model, *_ = fitted
    path = tmp_path / "m.json"
    model.save(path)
    doc = json.loads(path.read_text())
    doc["model"]["alpha"] = doc["model"]["alpha"][:-1]
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelFormatError, match="sizes"):
        etmpc.LSSVR.load(path)


def test_unknown_parameter_is_named():
    with pytest.raises(InvalidArgumentError, match="^bogus:"):
        etmpc.LSSVR().set_params(bogus=1)
