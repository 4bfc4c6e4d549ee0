"""LSSVR against independent computations: dense KKT solves, explicit refits, finite differences."""

import pickle
import warnings

import numpy as np
import pytest
from conftest import KERNELS, dense_kkt, standardize
from hypothesis import given
from hypothesis import strategies as st

import etmpc

problems = st.fixed_dictionaries(
    {
        "seed": st.integers(0, 2**32 - 1),
        "n": st.integers(2, 40),
        "d": st.integers(1, 4),
        "m": st.integers(1, 3),
        "kernel": st.sampled_from(["rbf", "laplacian"]),
        "gamma": st.floats(0.05, 2.0),
        "c": st.floats(1.0, 1e3),
        "standardize": st.booleans(),
    }
)


def make_data(p):
    rng = np.random.default_rng(p["seed"])
    X = rng.uniform(-3, 3, size=(p["n"], p["d"])) * rng.uniform(0.1, 5, size=p["d"])
    Y = rng.normal(size=(p["n"], p["m"]))
    return X, Y


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300)


@given(problems)
def test_fit_matches_dense_bordered_kkt_solve(p):
    X, Y = make_data(p)
    model = etmpc.LSSVR(kernel=p["kernel"], gamma=p["gamma"], c=p["c"], standardize=p["standardize"]).fit(X, Y)
    Z = standardize(X)[0] if p["standardize"] else X
    alpha, bias = dense_kkt(Z, Y, p["kernel"], p["gamma"], p["c"])
    assert rel_err(model.alpha_, alpha) < 1e-8
    assert rel_err(model.bias_, bias) < 1e-8
    rng = np.random.default_rng(p["seed"] + 1)
    Xt = rng.uniform(-3, 3, size=(7, p["d"]))
    Zt = (Xt - X.mean(0)) / standardize(X)[2] if p["standardize"] else Xt
    expected = KERNELS[p["kernel"]](Zt, Z, p["gamma"]) @ alpha + bias
    assert rel_err(model.predict(Xt), expected) < 1e-8
    for i in range(3):
        assert rel_err(model.predict_one(Xt[i]), expected[i]) < 1e-8


def test_single_output_shapes(rng):
    X = rng.normal(size=(30, 3))
    y = rng.normal(size=30)
    m = etmpc.LSSVR().fit(X, y)
    assert m.predict(X).shape == (30,)
    assert isinstance(m.predict_one(X[0]), float)
    assert m.jacobian(X[0]).shape == (1, 3)
    assert m.loo_residuals().shape == (30,)
    assert m.alpha_.shape == (30,) and isinstance(m.bias_, float)
    m2 = etmpc.LSSVR().fit(X, y[:, None])
    assert m2.predict(X).shape == (30, 1)
    np.testing.assert_array_equal(m2.predict(X)[:, 0], m.predict(X))


@pytest.mark.parametrize("kernel", ["rbf", "laplacian"])
@pytest.mark.parametrize("scaled", [False, True])
def test_loo_residuals_equal_explicit_refits(rng, kernel, scaled):
    X = rng.uniform(-2, 2, size=(18, 3)) * [1.0, 4.0, 0.2]
    Y = np.column_stack([np.sin(X[:, 0]) + X[:, 1], X[:, 2] ** 2]) + 0.1 * rng.normal(size=(18, 2))
    # The closed form keeps the input scaling of the full fit, so refit on pre-scaled inputs.
    Z = standardize(X)[0] if scaled else X
    model = etmpc.LSSVR(kernel=kernel, gamma=0.4, c=30.0, standardize=scaled).fit(X, Y)
    loo = model.loo_residuals()
    for i in range(len(X)):
        keep = np.arange(len(X)) != i
        refit = etmpc.LSSVR(kernel=kernel, gamma=0.4, c=30.0, standardize=False).fit(Z[keep], Y[keep])
        np.testing.assert_allclose(loo[i], Y[i] - refit.predict_one(Z[i]), rtol=1e-8, atol=1e-10)


@given(problems)
def test_jacobian_matches_central_differences(p):
    X, Y = make_data(p)
    model = etmpc.LSSVR(kernel=p["kernel"], gamma=p["gamma"], c=p["c"], standardize=p["standardize"]).fit(X, Y)
    rng = np.random.default_rng(p["seed"] + 2)
    z = rng.uniform(-3, 3, size=p["d"])
    # Stay off the kink of the Laplacian kernel at the centers.
    if p["kernel"] == "laplacian" and np.min(np.linalg.norm(X - z, axis=1)) < 1e-3:
        return
    J = model.jacobian(z)
    h = 1e-6
    fd = np.column_stack(
        [(model.predict_one(z + h * e) - model.predict_one(z - h * e)) / (2 * h) for e in np.eye(p["d"])]
    )
    assert J.shape == (p["m"], p["d"])
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(fd).max()))


@given(problems)
def test_lipschitz_bound_is_never_exceeded_by_sampled_slopes(p):
    X, Y = make_data(p)
    model = etmpc.LSSVR(kernel=p["kernel"], gamma=p["gamma"], c=p["c"], standardize=p["standardize"]).fit(X, Y)
    bound = model.lipschitz_bound()
    rng = np.random.default_rng(p["seed"] + 3)
    A = rng.uniform(-4, 4, size=(200, p["d"]))
    # Near pairs probe the local slope, where the kernel is steepest.
    B = np.vstack([rng.uniform(-4, 4, size=(100, p["d"])), A[100:] + 1e-4 * rng.normal(size=(100, p["d"]))])
    ga, gb = model.predict(A).reshape(200, -1), model.predict(B).reshape(200, -1)
    slopes = np.linalg.norm(ga - gb, axis=1) / np.linalg.norm(A - B, axis=1)
    assert np.all(slopes <= bound * (1 + 1e-9))
    # and the Jacobian's spectral norm at sampled points
    for z in A[:10]:
        assert np.linalg.norm(model.jacobian(z), 2) <= bound * (1 + 1e-9)


def test_large_c_interpolates_training_targets(rng):
    X = rng.uniform(-3, 3, size=(40, 2))
    Y = rng.normal(size=(40, 2))
    errors = []
    for c in [1e0, 1e2, 1e4, 1e6, 1e8]:
        model = etmpc.LSSVR(gamma=5.0, c=c).fit(X, Y)
        residual = Y - model.predict(X)
        # KKT: the training residual is alpha / c
        np.testing.assert_allclose(residual, model.alpha_ / c, rtol=1e-6, atol=1e-12)
        errors.append(np.max(np.abs(residual)))
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 1e-4 and errors[0] > 1e-2


@given(problems)
def test_predictions_are_invariant_to_sample_order(p):
    X, Y = make_data(p)
    perm = np.random.default_rng(p["seed"]).permutation(p["n"])
    kw = dict(kernel=p["kernel"], gamma=p["gamma"], c=p["c"], standardize=p["standardize"])
    a = etmpc.LSSVR(**kw).fit(X, Y)
    b = etmpc.LSSVR(**kw).fit(X[perm], Y[perm])
    Xt = np.random.default_rng(p["seed"] + 4).uniform(-3, 3, size=(5, p["d"]))
    np.testing.assert_allclose(b.predict(Xt), a.predict(Xt), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.alpha_, a.alpha_[perm], rtol=1e-8, atol=1e-10)


def test_save_load_round_trips_bit_for_bit(rng, tmp_path):
    X = rng.normal(size=(50, 4))
    for Y in (rng.normal(size=50), rng.normal(size=(50, 3))):
        m = etmpc.LSSVR(kernel="laplacian", gamma=0.3, c=77.0).fit(X, Y)
        path = tmp_path / "model.json"
        m.save(path)
        back = etmpc.LSSVR.load(path)
        assert back.get_params() == m.get_params()
        np.testing.assert_array_equal(back.alpha_, m.alpha_)
        assert np.array_equal(back.bias_, m.bias_)
        Xt = rng.normal(size=(20, 4))
        np.testing.assert_array_equal(back.predict(Xt), m.predict(Xt))
        np.testing.assert_array_equal(back.jacobian(Xt[0]), m.jacobian(Xt[0]))
        np.testing.assert_array_equal(back.loo_residuals(), m.loo_residuals())
        again = pickle.loads(pickle.dumps(m))
        np.testing.assert_array_equal(again.predict(Xt), m.predict(Xt))


def test_tune_picks_least_leave_one_out_error_by_explicit_refits(rng):
    X = rng.uniform(-2, 2, size=(15, 2))
    y = np.sin(2 * X[:, 0]) * X[:, 1] + 0.05 * rng.normal(size=15)
    gammas, cs = [0.05, 0.5, 5.0], [1.0, 100.0]
    best = etmpc.LSSVR.tune(X, y, gammas=gammas, cs=cs)
    Z = standardize(X)[0]
    explicit = np.empty((3, 2))
    for i, g in enumerate(gammas):
        for j, c in enumerate(cs):
            res = [
                y[k]
                - etmpc.LSSVR(gamma=g, c=c, standardize=False)
                .fit(np.delete(Z, k, 0), np.delete(y, k))
                .predict_one(Z[k])
                for k in range(15)
            ]
            explicit[i, j] = np.mean(np.square(res))
    np.testing.assert_allclose(best.tune_results_["loo_mse"], explicit, rtol=1e-7)
    i, j = np.unravel_index(np.argmin(explicit), explicit.shape)
    assert (best.gamma, best.c) == (gammas[i], cs[j])
    np.testing.assert_allclose(best.predict(X), etmpc.LSSVR(gamma=gammas[i], c=cs[j]).fit(X, y).predict(X))


def tune_data():
    """60 samples of sin(2x) on [-2, 2], without and with noise (σ = 0.3)."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, size=(60, 1))
    y = np.sin(2 * X[:, 0])
    return X, y, y + 0.3 * rng.normal(size=60)


TUNE_GAMMAS = [0.03, 0.3, 3.0]


def test_tune_warns_when_the_best_value_is_at_the_grids_edge_and_not_inside():
    X, y, noisy = tune_data()
    # noiseless targets: the least LOO error is at the largest c (1e8), γ = 0.3 inside
    with pytest.warns(etmpc.errors.EtmpcWarning) as record:
        best = etmpc.LSSVR.tune(X, y, gammas=TUNE_GAMMAS, cs=[1e2, 1e4, 1e8])
    assert (best.gamma, best.c) == (0.3, 1e8)
    (message,) = [str(w.message) for w in record]
    assert message.startswith(
        "LSSVR.tune: the best c = 1e+08 is the largest value of cs, the grid's edge; "
        "the leave-one-out error may be lower beyond it: extend cs above 1e+08 (at c = 1e+08 it is "
    )
    # the gain of the last step, recomputed from the grid: γ = 0.3's row, c = 1e4 against 1e8
    mse = best.tune_results_["loo_mse"]
    assert f"{mse[1, 1] / mse[1, 2]:.3g}× lower than at 10000)" in message
    assert "on noise-free data it falls with c" in message
    assert record[0].filename == __file__  # the caller's line
    # noisy targets: both inside, no warning; nor for an axis of one value
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        best = etmpc.LSSVR.tune(X, noisy, gammas=TUNE_GAMMAS, cs=[1e0, 1e2, 1e4, 1e6, 1e8])
        assert (best.gamma, best.c) == (0.3, 1e6)
        etmpc.LSSVR.tune(X, noisy, gammas=[0.3], cs=[1e6])


def test_accepts_integer_and_float32_input(rng):
    X = rng.integers(-5, 5, size=(20, 2))
    y = rng.normal(size=20).astype(np.float32)
    m = etmpc.LSSVR().fit(X, y)
    np.testing.assert_allclose(m.predict(X), etmpc.LSSVR().fit(X.astype(float), y.astype(float)).predict(X))
    # non-contiguous views are read correctly
    Xf = np.asfortranarray(rng.normal(size=(20, 2)))
    np.testing.assert_allclose(m.predict(Xf), m.predict(np.ascontiguousarray(Xf)))
    np.testing.assert_allclose(m.predict_one(Xf[:, 0][:2]), m.predict_one(np.array(Xf[:, 0][:2])))
