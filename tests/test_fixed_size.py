"""FixedSizeLSSVR: oracles (a dense numpy ridge on the Nyström features, the exact LSSVR at M = l),
streaming against one fit, derivatives, bounds, persistence, refusals, and the MPC / controller /
Constants paths."""

import pickle
import warnings

import numpy as np
import pytest
from conftest import KERNELS

import etmpc


def _nystrom_ridge(X, y, P, kernel, gamma, c, Xt, mean, scale):
    """An independent solve: Nyström features from numpy's eigendecomposition of K_PP (not the
    Cholesky the core uses) and the bordered ridge with bias [ΦᵀΦ + I/c, Φᵀ1; 1ᵀΦ, l] on them."""
    k = KERNELS[kernel]
    Xs, Ps, Ts = (X - mean) / scale, (P - mean) / scale, (Xt - mean) / scale
    lam, U = np.linalg.eigh(k(Ps, Ps, gamma))
    T = U / np.sqrt(lam)  # φ(z) = Λ^(-1/2) Uᵀ k_P(z)
    Phi, Phit = k(Xs, Ps, gamma) @ T, k(Ts, Ps, gamma) @ T
    n, M = Phi.shape
    A = np.zeros((M + 1, M + 1))
    A[:M, :M] = Phi.T @ Phi + np.eye(M) / c
    A[:M, M] = A[M, :M] = Phi.sum(0)
    A[M, M] = n
    Y = y.reshape(n, -1)
    sol = np.linalg.solve(A, np.vstack([Phi.T @ Y, Y.sum(0, keepdims=True)]))
    return Phit @ sol[:M] + sol[M]


def _data(rng, n, d=3, m=2):
    X = rng.uniform(-2, 2, size=(n, d))
    Y = np.column_stack([np.sin(X[:, 0]) * X[:, 1], np.cos(X[:, -1]) + 0.2 * X[:, 0]])[:, :m]
    return X, Y + 0.01 * rng.normal(size=Y.shape)


@pytest.mark.parametrize("kernel", ["rbf", "laplacian"])
def test_all_samples_as_prototypes_match_a_dense_ridge_and_the_exact_lssvr(rng, kernel):
    X, Y = _data(rng, 40)
    Xt = rng.uniform(-2.5, 2.5, size=(25, 3))
    m = etmpc.FixedSizeLSSVR(prototypes=40, kernel=kernel, gamma=0.4, c=50.0).fit(X, Y)
    assert m.n_prototypes_ == 40 and m.n_samples_ == 40
    # the prototypes are the samples (in the greedy's order)
    dist = np.linalg.norm(m.prototypes_[:, None, :] - X[None, :, :], axis=2)
    assert np.all(dist.min(1) < 1e-12) and sorted(dist.argmin(1)) == list(range(40))
    dense = _nystrom_ridge(X, Y, X, kernel, 0.4, 50.0, Xt, m.input_mean_, m.input_scale_)
    np.testing.assert_allclose(m.predict(Xt), dense, rtol=0, atol=1e-9 * np.abs(dense).max())
    # with every sample a prototype the fixed-size problem is the exact LSSVR's
    exact = etmpc.LSSVR(kernel=kernel, gamma=0.4, c=50.0).fit(X, Y)
    np.testing.assert_allclose(m.predict(Xt), exact.predict(Xt), atol=1e-8)


def test_given_prototypes_match_a_dense_ridge(rng):
    X, Y = _data(rng, 300)
    P = X[::10] + 0.01  # 30 prototypes, not samples
    Xt = rng.uniform(-2, 2, size=(50, 3))
    m = etmpc.FixedSizeLSSVR(prototypes=P, gamma=0.5, c=200.0).fit(X, Y)
    assert m.n_prototypes_ == 30
    np.testing.assert_array_equal(m.prototypes_.shape, P.shape)
    np.testing.assert_allclose(m.prototypes_, P, atol=1e-12)
    dense = _nystrom_ridge(X, Y, P, "rbf", 0.5, 200.0, Xt, m.input_mean_, m.input_scale_)
    np.testing.assert_allclose(m.predict(Xt), dense, atol=1e-9)
    # the greedy's choice at M < l is also the dense ridge on its prototypes
    g = etmpc.FixedSizeLSSVR(prototypes=25, gamma=0.5, c=200.0).fit(X, Y)
    assert g.n_prototypes_ == 25
    dense = _nystrom_ridge(X, Y, g.prototypes_, "rbf", 0.5, 200.0, Xt, g.input_mean_, g.input_scale_)
    np.testing.assert_allclose(g.predict(Xt), dense, atol=1e-9)


def test_rmse_within_25_percent_of_the_exact_lssvr_at_5000_samples():
    rng = np.random.default_rng(7)

    def f(X):
        return np.column_stack([np.sin(X[:, 0]) * X[:, 1] + np.cos(X[:, 2]), 0.3 * X[:, 3] * X[:, 4] - X[:, 1]])

    X = rng.uniform(-2, 2, size=(5000, 5))
    Y = f(X) + 0.05 * rng.normal(size=(5000, 2))
    Xt = rng.uniform(-2, 2, size=(2000, 5))
    fs = etmpc.FixedSizeLSSVR(prototypes=500, gamma=0.1, c=1e3).fit(X, Y)
    exact = etmpc.LSSVR(gamma=0.1, c=1e3).fit(X, Y)
    rmse_fs = np.sqrt(np.mean((fs.predict(Xt) - f(Xt)) ** 2))
    rmse_exact = np.sqrt(np.mean((exact.predict(Xt) - f(Xt)) ** 2))
    assert fs.n_prototypes_ == 500
    assert rmse_fs <= 1.25 * rmse_exact, (rmse_fs, rmse_exact)


def test_partial_fit_over_chunks_equals_one_fit(rng):
    X, Y = _data(rng, 1500)
    Xt = rng.uniform(-2, 2, size=(40, 3))
    P, scale = X[:60], [2.0, 2.0, 2.0]
    one = etmpc.FixedSizeLSSVR(prototypes=P, gamma=0.5, c=1e3, input_scale=scale).fit(X, Y)
    streamed = etmpc.FixedSizeLSSVR(prototypes=P, gamma=0.5, c=1e3, input_scale=scale)
    # chunks that refactor (long) and that update the factor by rank-r updates (short)
    cuts = [0, 700, 703, 704, 720, 1100, 1101, 1500]
    for a, b in zip(cuts[:-1], cuts[1:]):
        streamed.partial_fit(X[a:b], Y[a:b])
    assert streamed.n_samples_ == 1500
    ref = one.predict(Xt)
    np.testing.assert_allclose(streamed.predict(Xt), ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    # prototypes chosen by the first chunk (M reached there): the rest streams as one fit would
    first = etmpc.FixedSizeLSSVR(prototypes=40, gamma=0.5, c=1e3, input_scale=scale)
    first.partial_fit(X[:500], Y[:500])
    assert first.n_prototypes_ == 40
    for a in range(500, 1500, 250):
        first.partial_fit(X[a : a + 250], Y[a : a + 250])
    again = etmpc.FixedSizeLSSVR(prototypes=first.prototypes_, gamma=0.5, c=1e3, input_scale=scale).fit(X, Y)
    np.testing.assert_allclose(first.predict(Xt), again.predict(Xt), rtol=0, atol=1e-9)


@pytest.mark.parametrize("kernel", ["rbf", "laplacian"])
def test_jacobian_matches_finite_differences(rng, kernel):
    X, Y = _data(rng, 400)
    m = etmpc.FixedSizeLSSVR(prototypes=60, kernel=kernel, gamma=0.3, c=1e3).fit(X, Y)
    h = 1e-6
    for z in rng.uniform(-2, 2, size=(5, 3)):
        J = m.jacobian(z)
        assert J.shape == (2, 3)
        fd = np.column_stack([(m.predict_one(z + h * e) - m.predict_one(z - h * e)) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(J, fd, atol=1e-5 * max(1.0, np.abs(fd).max()))


def test_lipschitz_bound_exceeds_every_sampled_slope(rng):
    X, Y = _data(rng, 800)
    for kernel in ("rbf", "laplacian"):
        m = etmpc.FixedSizeLSSVR(prototypes=80, kernel=kernel, gamma=0.5, c=1e4).fit(X, Y)
        L = m.lipschitz_bound()
        Z = rng.uniform(-4, 4, size=(500, 3))
        grads = max(np.linalg.norm(m.jacobian(z), 2) for z in Z)
        i, j = rng.integers(0, 500, size=(2, 2000))
        keep = i != j
        quot = np.linalg.norm(m.predict(Z[i[keep]]) - m.predict(Z[j[keep]]), axis=1) / np.linalg.norm(
            Z[i[keep]] - Z[j[keep]], axis=1
        )
        assert L >= grads and L >= quot.max(), (kernel, L, grads, quot.max())
    # the RKHS bound makes the Gaussian's far tighter than the exact LSSVR's on the same data
    exact = etmpc.LSSVR(gamma=0.5, c=1e4).fit(X, Y)
    fs = etmpc.FixedSizeLSSVR(prototypes=80, gamma=0.5, c=1e4).fit(X, Y)
    assert fs.lipschitz_bound() < exact.lipschitz_bound()


def test_save_load_round_trip(rng, tmp_path):
    X, Y = _data(rng, 600)
    m = etmpc.FixedSizeLSSVR(prototypes=50, gamma=0.5, c=1e3).fit(X, Y[:, 0])
    m.partial_fit(X[:3], Y[:3, 0])  # a rank-updated factor
    m.save(tmp_path / "fs.json")
    back = etmpc.FixedSizeLSSVR.load(tmp_path / "fs.json")
    Xt = rng.uniform(-2, 2, size=(30, 3))
    np.testing.assert_array_equal(back.predict(Xt), m.predict(Xt))
    assert back.get_params() == m.get_params() and back.n_samples_ == m.n_samples_ == 603
    assert isinstance(back.predict_one(Xt[0]), float)
    # the statistics come along: both go on learning alike
    for model in (m, back):
        model.partial_fit(X[100:400], Y[100:400, 0])
    np.testing.assert_allclose(back.predict(Xt), m.predict(Xt), atol=1e-12)
    pickled = pickle.loads(pickle.dumps(m))
    np.testing.assert_array_equal(pickled.predict(Xt), m.predict(Xt))
    (tmp_path / "bad.json").write_text('{"format": "etmpc.LSSVR"}')
    with pytest.raises(etmpc.ModelFormatError, match="path"):
        etmpc.FixedSizeLSSVR.load(tmp_path / "bad.json")


def test_bad_inputs_are_named_and_change_nothing(rng):
    X, Y = _data(rng, 100)
    cases = [
        (dict(gamma=-1.0), "gamma"),
        (dict(c=0.0), "c"),
        (dict(tol=2.0), "tol"),
        (dict(prototypes=0), "prototypes"),
        (dict(prototypes=2**70), "prototypes"),
        (dict(prototypes="many"), "prototypes"),
        (dict(candidates=0), "candidates"),
        (dict(input_scale=[1.0, 2.0]), "input_scale"),
        (dict(input_scale=[1.0, -2.0, 1.0]), "input_scale"),
        (dict(prototypes=np.vstack([X[:3], X[:1]])), "prototypes"),  # a repeated prototype
        (dict(kernel="cubic"), "kernel"),
    ]
    for params, name in cases:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{name}"):
            etmpc.FixedSizeLSSVR(**params).fit(X, Y)
    m = etmpc.FixedSizeLSSVR(prototypes=20).fit(X, Y)
    before = m.predict(X[:5])
    bad = X[:4].copy()
    bad[2, 1] = np.nan
    for args, name in [
        ((bad, Y[:4]), "X"),
        ((X[:4, :2], Y[:4]), "X"),
        ((X[:4], Y[:3]), "y"),
        ((X[:4], Y[:4, 0]), "y"),  # 1-D targets for a 2-D fit
        ((X[:4], np.full((4, 2), 1.7e308)), "Y"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{name}"):
            m.partial_fit(*args)
        np.testing.assert_array_equal(m.predict(X[:5]), before)
        assert m.n_samples_ == 100
    with pytest.raises(etmpc.InvalidArgumentError, match="^X"):
        m.fit(bad, Y[:4])
    np.testing.assert_array_equal(m.predict(X[:5]), before)
    with pytest.raises(etmpc.NotFittedError):
        etmpc.FixedSizeLSSVR().predict(X)


def _linear_problem():
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.05], [1.0]])
    system = etmpc.LinearSystem(A, B)
    mpc = etmpc.MPC(system, horizon=10, Q=np.eye(2), R=0.1 * np.eye(1), P=np.eye(2), u_min=[-1], u_max=[1])

    def disturbance(x):
        return 0.05 * np.array([np.sin(2 * x[0]), 1 - np.cos(2 * x[0])])

    def plant(x, u):
        return A @ x + B @ u + disturbance(x)

    return system, mpc, disturbance, plant


def test_fit_warns_when_it_uses_fewer_prototypes_than_asked_and_says_why(rng):
    X, Y = _data(rng, 30)
    cases = [
        (X, Y, "the fit had 30 samples, and each becomes at most one prototype"),  # l < M, every sample used
        (np.vstack([X, X]), np.vstack([Y, Y]), "the fit had 60 samples"),  # each row twice: 30 at most
    ]
    for Xs, Ys, why in cases:
        with pytest.warns(etmpc.errors.EtmpcWarning) as caught:
            m = etmpc.FixedSizeLSSVR(prototypes=100, gamma=0.5, c=1e3).fit(Xs, Ys)
        (w,) = caught
        used = m.n_prototypes_
        assert used <= 30 and str(w.message).startswith(f"prototypes: 100 asked, {used} used: {why}")
        assert w.filename == __file__  # the user's fit call, not etmpc's code
    assert "the other 30 within tol = 1e-06" in str(w.message)  # the repeats say why they are not used
    # l >= M: the greedy stops where no residual exceeds tol (the class example's data)
    X2 = rng.uniform(-2, 2, size=(5000, 2))
    greedy = r"^prototypes: 100 asked, (\d+) used: the greedy .* tol = 1e-06"
    with pytest.warns(etmpc.errors.EtmpcWarning, match=greedy):
        m = etmpc.FixedSizeLSSVR(prototypes=100, gamma=0.5, c=1e4).fit(X2, np.sin(X2[:, 0]) * X2[:, 1])
    assert m.n_prototypes_ < 100


def test_fit_is_silent_when_it_uses_the_prototypes_asked_and_while_streaming(rng):
    X, Y = _data(rng, 200)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert etmpc.FixedSizeLSSVR(prototypes=40, gamma=0.5, c=1e3).fit(X, Y).n_prototypes_ == 40
        assert etmpc.FixedSizeLSSVR(prototypes=30, gamma=0.5, c=1e3).fit(X[:30], Y[:30]).n_prototypes_ == 30
        assert etmpc.FixedSizeLSSVR(prototypes=X[:25], gamma=0.5, c=1e3).fit(X, Y).n_prototypes_ == 25
        # a learner fed row by row starts below M and grows: its first partial_fit does not warn
        streamed = etmpc.FixedSizeLSSVR(prototypes=40, gamma=0.5, c=1e3)
        for i in range(0, 60, 10):
            streamed.partial_fit(X[i : i + 10], Y[i : i + 10])
        assert streamed.n_prototypes_ == 40


def test_mpc_and_constants_take_it_where_they_take_an_lssvr(rng):
    system, mpc, disturbance, _ = _linear_problem()
    Z = rng.uniform([-4, -2, -1], [4, 2, 1], size=(60, 3))
    D = np.array([disturbance(z[:2]) for z in Z])
    fs = etmpc.FixedSizeLSSVR(prototypes=60, gamma=0.5, c=1e3).fit(Z, D)
    exact = etmpc.LSSVR(gamma=0.5, c=1e3).fit(Z, D)
    a = mpc.solve([3.0, 0.0], [0.0, 0.0], compensator=fs)
    b = mpc.solve([3.0, 0.0], [0.0, 0.0], compensator=exact)
    assert a.success and b.success
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-6)
    with_fs = etmpc.MPC(
        system, horizon=10, Q=np.eye(2), R=0.1 * np.eye(1), P=np.eye(2), u_min=[-1], u_max=[1], compensator=fs
    )
    np.testing.assert_allclose(with_fs.solve([3.0, 0.0], [0.0, 0.0]).inputs, a.inputs, atol=1e-12)
    box = dict(Q=np.eye(2), R=0.1 * np.eye(1), P=np.eye(2), x_min=[-4, -2], x_max=[4, 2], u_min=[-1], u_max=[1])
    consts = etmpc.Constants.compute(system, **box, reference=[0, 0], horizon=8, compensator=fs)
    assert consts.lg == pytest.approx(fs.lipschitz_bound())
    sampled = etmpc.Constants.compute(
        system, **box, reference=[0, 0], horizon=8, compensator=fs, lg="sampled", lg_samples=Z
    )
    assert 0 < sampled.lg <= fs.lipschitz_bound()


def test_closed_loop_the_window_forgets_the_early_region_and_the_fixed_size_model_does_not():
    _, mpc, disturbance, plant = _linear_problem()
    scale = [4.0, 2.0, 1.0]
    learners = {
        "window": etmpc.OnlineLSSVR(window=40, gamma=0.5, c=1e3, input_scale=scale),
        "fixed_size": etmpc.FixedSizeLSSVR(prototypes=100, gamma=0.5, c=1e3, input_scale=scale, tol=1e-5),
    }
    errors = {}
    for name, learner in learners.items():
        ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), learner=learner, name=name)
        res = etmpc.simulate(plant, ctrl, [3.5, 0.0], 200, [0.0, 0.0])
        early = np.column_stack([res.states[:10], res.inputs[:10]])  # the transient from x1 = 3.5
        assert np.min(early[:, 0]) > 1.5 and np.max(np.abs(res.states[-150:, 0])) < 1.0  # left, never back
        truth = np.array([disturbance(z[:2]) for z in early])
        errors[name] = np.max(np.linalg.norm(learner.predict(early) - truth, axis=1))
    assert learners["fixed_size"].n_samples_ == 200
    # the window (40 samples, all from the later region) has forgotten the transient
    assert errors["fixed_size"] < 0.2 * errors["window"], errors
