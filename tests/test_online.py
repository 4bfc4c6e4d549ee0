"""The sliding window against fresh batch fits on the same window."""

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import etmpc


def rel_err(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("kernel", ["rbf", "laplacian"])
def test_window_after_thousands_of_updates_equals_fresh_fit(rng, kernel):
    W, d, m = 30, 3, 2
    w = etmpc.OnlineLSSVR(window=W, kernel=kernel, gamma=0.6, c=200.0)
    X = rng.uniform(-2, 2, size=(3000, d))
    Y = np.column_stack([np.sin(X[:, 0]) * X[:, 1], np.cos(X[:, 2])]) + 0.01 * rng.normal(size=(3000, m))
    for x, y in zip(X, Y):
        w.update(x, y)
    assert w.n_samples_ == W and w.n_updates_ == 3000
    fresh = etmpc.LSSVR(kernel=kernel, gamma=0.6, c=200.0, standardize=False).fit(X[-W:], Y[-W:])
    np.testing.assert_array_equal(w.window_X_, X[-W:])
    assert rel_err(w.alpha_, fresh.alpha_) <= 1e-9
    assert rel_err(w.bias_, fresh.bias_) <= 1e-9
    Xt = rng.uniform(-2, 2, size=(50, d))
    assert rel_err(w.predict(Xt), fresh.predict(Xt)) <= 1e-9
    assert rel_err(w.predict_one(Xt[0]), fresh.predict_one(Xt[0])) <= 1e-9
    assert rel_err(w.jacobian(Xt[0]), fresh.jacobian(Xt[0])) <= 1e-8
    assert rel_err(w.loo_residuals(), fresh.loo_residuals()) <= 1e-8
    assert w.lipschitz_bound() == pytest.approx(fresh.lipschitz_bound(), rel=1e-9)


@given(st.integers(0, 2**32 - 1), st.integers(2, 12), st.integers(1, 60))
def test_window_equals_fresh_fit_while_filling_and_sliding(seed, W, steps):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, size=(steps, 2))
    y = rng.normal(size=steps)
    w = etmpc.OnlineLSSVR(window=W, gamma=0.8, c=50.0)
    for x, yi in zip(X, y):
        w.update(x, yi)
    keep = slice(max(0, steps - W), steps)
    fresh = etmpc.LSSVR(gamma=0.8, c=50.0, standardize=False).fit(X[keep], y[keep])
    np.testing.assert_allclose(w.alpha_, fresh.alpha_, rtol=1e-9, atol=1e-12)
    assert w.bias_ == pytest.approx(fresh.bias_, rel=1e-9, abs=1e-12)


def test_input_scale_equals_fit_on_scaled_inputs(rng):
    scale = np.array([10.0, 0.5])
    w = etmpc.OnlineLSSVR(window=25, gamma=0.7, c=100.0, input_scale=scale)
    X = rng.uniform(-5, 5, size=(80, 2))
    y = np.sin(X[:, 0] / 10) + X[:, 1]
    w.extend(X, y)
    fresh = etmpc.LSSVR(gamma=0.7, c=100.0, standardize=False).fit(X[-25:] / scale, y[-25:])
    Xt = rng.uniform(-5, 5, size=(10, 2))
    np.testing.assert_allclose(w.predict(Xt), fresh.predict(Xt / scale), rtol=1e-9)
    # chain rule through the scaling
    np.testing.assert_allclose(w.jacobian(Xt[0]), fresh.jacobian(Xt[0] / scale) / scale, rtol=1e-8)
    assert w.lipschitz_bound() == pytest.approx(fresh.lipschitz_bound() / scale.min(), rel=1e-9)


def test_refit_agrees_with_incremental_factor(rng):
    w = etmpc.OnlineLSSVR(window=40, gamma=0.5, c=1e3)
    X = rng.normal(size=(500, 4))
    Y = rng.normal(size=(500, 3))
    w.extend(X, Y)
    before_alpha, before = w.alpha_.copy(), w.n_refactors_
    w.refit()
    assert w.n_refactors_ == before + 1
    np.testing.assert_allclose(w.alpha_, before_alpha, rtol=1e-9, atol=1e-12)


def test_drift_is_detected_and_repaired(rng):
    # An impossible tolerance makes every step look drifted: each update must then refactor
    # and still give the fresh-fit answer.
    w = etmpc.OnlineLSSVR(window=10, gamma=0.5, c=100.0, drift_tol=1e-300)
    X = rng.normal(size=(30, 2))
    y = rng.normal(size=30)
    w.extend(X, y)
    assert w.n_refactors_ >= 20
    fresh = etmpc.LSSVR(gamma=0.5, c=100.0, standardize=False).fit(X[-10:], y[-10:])
    np.testing.assert_allclose(w.alpha_, fresh.alpha_, rtol=1e-9, atol=1e-12)
    quiet = etmpc.OnlineLSSVR(window=10, gamma=0.5, c=100.0)
    quiet.extend(X, y)
    assert quiet.n_refactors_ == 0


# --- a failed update changes nothing ------------------------------------------------------------


def test_a_failed_update_leaves_the_model_as_it_was():
    w = etmpc.OnlineLSSVR(window=10, gamma=0.5, c=1e16)
    w.update([0.0, 0.0], [1.0, 2.0])
    w.update([1.0, 0.5], [0.5, 0.1])
    Zq = np.array([[0.2, 0.1], [0.9, -0.3]])
    before, alpha = w.predict(Zq), w.alpha_.copy()
    with pytest.raises(etmpc.NumericalError):
        w.update([1.0, 0.5], [0.7, 0.2])  # a duplicate: K + I/c is singular at c = 1e16
    assert w.n_samples_ == 2 and w.n_updates_ == 2
    np.testing.assert_allclose(w.predict(Zq), before, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(w.alpha_, alpha, rtol=1e-6, atol=1e-8)
    w.jacobian([0.3, 0.3]), w.loo_residuals()
    w.update([2.0, -1.0], [0.0, 0.0])
    assert w.n_samples_ == 3


def test_a_failed_update_of_a_full_window_restores_the_dropped_sample():
    w = etmpc.OnlineLSSVR(window=3, gamma=0.5, c=1e16)
    for x in ([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]):
        w.update(x, 1.0 + x[0])
    X_before, y_before, p_before = w.window_X_.copy(), w.window_y_.copy(), w.predict([[0.5, 0.5]])
    with pytest.raises(etmpc.NumericalError):
        w.update([0.0, 1.0], 3.0)  # drops [0, 0] and duplicates [0, 1]
    np.testing.assert_array_equal(w.window_X_, X_before)
    np.testing.assert_array_equal(w.window_y_, y_before)
    np.testing.assert_allclose(w.predict([[0.5, 0.5]]), p_before, rtol=1e-8)


def test_a_first_update_that_fails_leaves_the_model_unfitted():
    w = etmpc.OnlineLSSVR(window=5, c=1e-310)
    with pytest.raises(etmpc.EtmpcError):
        w.update([0.0, 1.0], 1.0)
    assert w.n_samples_ == 0
    with pytest.raises(etmpc.NotFittedError):
        w.predict([[0.0, 1.0]])


def test_extend_is_all_or_nothing_and_names_the_row():
    w = etmpc.OnlineLSSVR(window=20, gamma=0.5, c=1e3)
    w.extend(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([0.0, 1.0]))
    X = np.array([[2.0, 0.0], [3.0, 0.0], [np.nan, 0.0], [4.0, 0.0]])
    with pytest.raises(etmpc.InvalidArgumentError, match="row 2"):
        w.extend(X, np.zeros(4))
    assert w.n_samples_ == 2
    np.testing.assert_array_equal(w.window_X_, [[0.0, 0.0], [1.0, 1.0]])
    w.extend(X[[0, 1, 3]], np.zeros(3))
    assert w.n_samples_ == 5


def test_extend_names_its_argument_and_the_batch_row_of_a_non_finite_value():
    # as LSSVR.fit does: the argument, then the row of the batch once (not "x: row 3: ... at row 0")
    rng = np.random.default_rng(0)
    Z, D = rng.normal(size=(10, 3)), rng.normal(size=(10, 2))
    Z[3, 1] = np.nan
    with pytest.raises(etmpc.InvalidArgumentError) as batch:
        etmpc.LSSVR().fit(Z, D)
    with pytest.raises(etmpc.InvalidArgumentError) as online:
        etmpc.OnlineLSSVR(window=300).extend(Z, D)
    assert str(online.value) == str(batch.value) == "X: contains a non-finite value (NaN) at row 3, column 1"
    Z[3, 1], D[7, 0] = 0.0, -np.inf
    with pytest.raises(etmpc.InvalidArgumentError) as online:
        etmpc.OnlineLSSVR(window=300).extend(Z, D)
    assert str(online.value) == "Y: contains a non-finite value (-inf) at row 7, column 0"


def test_predictions_and_updates_from_several_threads_neither_fail_nor_starve():
    import threading

    rng = np.random.default_rng(0)
    w = etmpc.OnlineLSSVR(window=300, gamma=0.5, c=1e3)
    w.extend(rng.normal(size=(300, 3)), rng.normal(size=300))
    errors, counts, stop = [], {"pred": 0, "upd": 0}, threading.Event()
    Zq = rng.normal(size=(50, 3))

    def reader():
        try:
            while not stop.is_set():
                assert w.predict(Zq).shape == (50,)
                w.predict_one(Zq[0]), w.jacobian(Zq[0])
                counts["pred"] += 1
        except Exception as exc:  # noqa: BLE001 - any failure is the test's finding
            errors.append(exc)

    def writer():
        try:
            for z in rng.normal(size=(200, 3)):
                w.update(z, float(z.sum()))
                counts["upd"] += 1
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=reader) for _ in range(3)] + [threading.Thread(target=writer)]
    for t in threads:
        t.start()
    threads[-1].join(timeout=60)
    stop.set()
    for t in threads[:-1]:
        t.join(timeout=10)
    assert not errors, errors
    assert counts["upd"] == 200 and counts["pred"] > 0
    assert w.n_updates_ == 300 + 200


def test_a_tuned_window_picks_the_loo_best_pair_in_its_own_units_and_equals_the_batch_fit():
    rng = np.random.default_rng(5)
    Z = rng.uniform([-2.0, -4.0], [2.0, 4.0], size=(120, 2))
    D = np.stack([np.sin(Z[:, 0]) * 0.1, 0.05 * np.cos(Z[:, 1])], axis=1)
    scale = np.array([2.0, 4.0])
    gammas, cs = [0.1, 0.5, 2.0], [1e2, 1e4]
    w = etmpc.OnlineLSSVR.tune(Z, D, gammas, cs, window=100, input_scale=scale)
    # The pair is the LOO minimiser of batch fits on Z / scale without standardising (explicit grid).
    loo = {
        (g, c): np.mean(etmpc.LSSVR(gamma=g, c=c, standardize=False).fit(Z / scale, D).loo_residuals() ** 2)
        for g in gammas
        for c in cs
    }
    assert (w.gamma, w.c) == min(loo, key=loo.get)
    assert w.n_samples_ == 100
    batch = etmpc.LSSVR(gamma=w.gamma, c=w.c, standardize=False).fit(Z[-100:] / scale, D[-100:])
    np.testing.assert_allclose(w.predict(Z[:10]), batch.predict(Z[:10] / scale), atol=1e-9)
    # Tuned with standardisation instead (LSSVR.tune's default), γ is in other units.
    assert etmpc.LSSVR.tune(Z, D, gammas, cs).input_scale_.tolist() != [1.0, 1.0]
    with pytest.raises(etmpc.InvalidArgumentError, match="^input_scale:"):
        etmpc.OnlineLSSVR.tune(Z, D, gammas, cs, input_scale=[1.0, -1.0])


def test_a_tuned_window_warns_when_the_best_value_is_at_the_grids_edge_and_not_inside():
    rng = np.random.default_rng(0)
    Z = rng.uniform(-2, 2, size=(60, 1))
    D = np.sin(2 * Z[:, 0])
    noisy = D + 0.3 * rng.normal(size=60)
    gammas = [0.03, 0.3, 3.0]
    with pytest.warns(etmpc.errors.EtmpcWarning) as record:
        w = etmpc.OnlineLSSVR.tune(Z, D, gammas, [1e2, 1e4, 1e8], window=50)
    assert (w.gamma, w.c) == (0.3, 1e8)
    (message,) = [str(r.message) for r in record]
    assert message.startswith(
        "OnlineLSSVR.tune: the best c = 1e+08 is the largest value of cs, the grid's edge; "
        "the leave-one-out error may be lower beyond it: extend cs above 1e+08 (at c = 1e+08 it is "
    )
    assert record[0].filename == __file__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        w = etmpc.OnlineLSSVR.tune(Z, noisy, gammas, [1e0, 1e2, 1e4, 1e6, 1e8], window=50)
    assert (w.gamma, w.c) == (0.3, 1e4)


@pytest.mark.parametrize("outputs", [None, 2])
def test_an_online_model_pickles_and_predicts_as_before(outputs):
    import pickle

    rng = np.random.default_rng(5)
    X = rng.normal(size=(60, 3))
    Y = rng.normal(size=(60,) if outputs is None else (60, outputs))
    w = etmpc.OnlineLSSVR(window=40, gamma=0.7, c=1e3, input_scale=[1.0, 2.0, 0.5])
    w.extend(X, Y)
    copy = pickle.loads(pickle.dumps(w))
    assert copy.window == 40 and copy.n_samples_ == 40 and copy.input_scale == w.input_scale
    np.testing.assert_allclose(copy.predict(X[:7]), w.predict(X[:7]), rtol=1e-9, atol=1e-12)
    assert copy.predict(X[:7]).shape == w.predict(X[:7]).shape
    # it goes on learning like the original
    copy.update(X[0], Y[0])
    w.update(X[0], Y[0])
    np.testing.assert_allclose(copy.predict(X[:7]), w.predict(X[:7]), rtol=1e-9, atol=1e-12)
    # an empty model pickles too and stays empty
    empty = pickle.loads(pickle.dumps(etmpc.OnlineLSSVR(window=5)))
    assert empty.n_samples_ == 0 and empty.window == 5


@pytest.mark.parametrize("outputs", [None, 2])
def test_a_saved_window_loads_with_its_samples_parameters_and_predictions(outputs, tmp_path):
    rng = np.random.default_rng(6)
    X = rng.normal(size=(70, 3))
    Y = rng.normal(size=(70,) if outputs is None else (70, outputs))
    w = etmpc.OnlineLSSVR(window=50, kernel="laplacian", gamma=0.7, c=1e3, input_scale=[1.0, 2.0, 0.5], drift_tol=1e-8)
    w.extend(X, Y)
    path = tmp_path / "window.json"
    w.save(path)
    back = etmpc.OnlineLSSVR.load(path)
    params = ("window", "kernel", "gamma", "c", "input_scale", "drift_tol")
    assert [getattr(back, k) for k in params] == [50, "laplacian", 0.7, 1e3, [1.0, 2.0, 0.5], 1e-8]
    np.testing.assert_array_equal(back.window_X_, X[-50:])
    np.testing.assert_array_equal(back.window_y_, Y[-50:])
    assert back.predict(X[:5]).shape == w.predict(X[:5]).shape
    np.testing.assert_allclose(back.predict(X[:5]), w.predict(X[:5]), rtol=1e-10, atol=1e-13)
    # the loaded window slides on as the original does
    back.update(X[0], Y[0])
    w.update(X[0], Y[0])
    np.testing.assert_allclose(back.predict(X[:5]), w.predict(X[:5]), rtol=1e-10, atol=1e-13)
    # an empty window round-trips empty
    etmpc.OnlineLSSVR(window=5).save(path)
    assert etmpc.OnlineLSSVR.load(path).n_samples_ == 0


def _case(name):
    """Names the failing case of a loop in the failure's notes."""
    import contextlib

    @contextlib.contextmanager
    def named():
        try:
            yield
        except BaseException as exc:
            exc.add_note(f"case: {name}")
            raise

    return named()


def test_a_damaged_window_file_is_refused_by_the_field_it_gets_wrong(tmp_path):
    import json

    w = etmpc.OnlineLSSVR(window=10, c=1e3)
    w.extend(np.linspace(0, 1, 12)[:, None], np.sin(np.linspace(0, 1, 12)))
    path = tmp_path / "window.json"
    w.save(path)
    good = json.loads(path.read_text())
    cases = {
        "format": ({**good, "format": "etmpc.LSSVR"}, "not a saved etmpc OnlineLSSVR"),
        "params": ({**good, "params": {**good["params"], "extra": 1}}, "params must hold exactly"),
        "gamma": ({**good, "params": {**good["params"], "gamma": -1.0}}, "params: gamma"),
        "single": ({**good, "single_output": "yes"}, "single_output"),
        "rows": ({**good, "X": good["X"] + good["X"]}, "1 … 10 rows"),
        "string": ({**good, "X": [["0.5"]] + good["X"][1:]}, "X must be rows \\(lists\\) of numbers"),
        "bool": ({**good, "Y": [[True]] + good["Y"][1:]}, "Y must be rows"),
        "null gamma": ({**good, "params": {**good["params"], "gamma": None}}, "params: gamma: must be a real"),
        "string c": ({**good, "params": {**good["params"], "c": "1"}}, "params: c: must be a real"),
        "scale": ({**good, "params": {**good["params"], "input_scale": "1"}}, "params: input_scale"),
        "kind": ({**good, "Y": [[1.0, 2.0]] * len(good["Y"])}, "each row of Y must hold one target"),
        "pairing": ({**good, "Y": good["Y"][:-1]}, "samples:"),
    }
    for name, (doc, message) in cases.items():
        path.write_text(json.dumps(doc))
        with pytest.raises(etmpc.errors.ModelFormatError, match=message), _case(name):
            etmpc.OnlineLSSVR.load(path)
    etmpc.LSSVR(c=1e3).fit(np.linspace(0, 1, 12)[:, None], np.linspace(0, 1, 12)).save(path)
    with pytest.raises(etmpc.errors.ModelFormatError, match=r"holds an etmpc.LSSVR: load it with etmpc.LSSVR.load"):
        etmpc.OnlineLSSVR.load(path)
    w.save(path)
    with pytest.raises(etmpc.errors.ModelFormatError, match=r"holds an etmpc.OnlineLSSVR: load it with"):
        etmpc.LSSVR.load(path)
    path.write_text("not json")
    with pytest.raises(etmpc.errors.ModelFormatError, match="not a saved etmpc OnlineLSSVR"):
        etmpc.OnlineLSSVR.load(path)


def test_bad_parameters_are_named_by_the_constructor():
    for kwargs, name in (({"gamma": None}, "gamma"), ({"c": "1"}, "c"), ({"drift_tol": True}, "drift_tol"),
                         ({"input_scale": ["a"]}, "input_scale")):  # fmt: skip
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{name}:"):
            etmpc.OnlineLSSVR(**kwargs)


def test_the_window_and_the_fixed_size_model_give_the_batch_models_hessian(rng):
    X = rng.uniform(-2, 2, size=(40, 3))
    Y = np.column_stack([np.sin(X[:, 0]) * X[:, 1], np.cos(X[:, 2])])
    w = etmpc.OnlineLSSVR(window=40, gamma=0.6, c=200.0)
    w.extend(X, Y)
    batch = etmpc.LSSVR(gamma=0.6, c=200.0, standardize=False).fit(X, Y)
    z, y = np.array([0.3, -0.4, 1.1]), np.array([0.7, -1.3])
    np.testing.assert_allclose(w.hessian(z, y), batch.hessian(z, y), rtol=1e-8, atol=1e-10)
    # the fixed-size model's against central differences of its own Jacobian
    fs = etmpc.FixedSizeLSSVR(prototypes=20, gamma=0.6, c=200.0).fit(X, Y)
    h, eps = fs.hessian(z, y), 1e-6
    fd = np.column_stack([(y @ fs.jacobian(z + eps * e) - y @ fs.jacobian(z - eps * e)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(h, fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(h, h.T, rtol=0, atol=0)
    for y_bad in ([1.0], None, [np.nan, 1.0], [[0.7, -1.3]], [True, False]):
        with pytest.raises(etmpc.errors.InvalidArgumentError, match="^y:"):
            w.hessian(z, y_bad)
