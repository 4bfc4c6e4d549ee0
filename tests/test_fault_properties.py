"""Hostile input, generated: every public entry point either works or raises an etmpc error (a
ValueError or RuntimeError subclass, or MemoryError), never a panic or another exception, and a
failed call leaves the object exactly as it was."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import etmpc
from etmpc import bounds

#: Floats a careless caller produces: NaN, ±inf, huge, tiny, subnormal, negative zero.
WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-310, 1e308, -1e308, 5e-324, 1.0]),
)
ALLOWED = (etmpc.EtmpcError, MemoryError)


def wild_arrays(max_rows=6, max_cols=4):
    shapes = hnp.array_shapes(min_dims=1, max_dims=2, min_side=0, max_side=max(max_rows, max_cols))
    return hnp.arrays(np.float64, shapes, elements=WILD)


def call(f, *args, **kwargs):
    """f(...) or the etmpc error it raised; any other exception fails the test."""
    try:
        return f(*args, **kwargs)
    except ALLOWED as exc:
        assert isinstance(exc, (ValueError, RuntimeError, MemoryError)), type(exc)
        return exc


def _fitted():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(20, 2))
    return etmpc.LSSVR(gamma=0.5, c=100.0).fit(X, np.sin(X[:, 0])), X


@settings(max_examples=60)
@given(X=wild_arrays(), y=wild_arrays(), gamma=WILD, c=WILD)
def test_a_failed_fit_keeps_the_previous_one(X, y, gamma, c):
    m, X0 = _fitted()
    before = m.predict(X0)
    m.gamma, m.c = gamma, c
    out = call(m.fit, X, y)
    if isinstance(out, Exception):
        np.testing.assert_array_equal(m.predict(X0), before)
    else:
        pred = m.predict(np.nan_to_num(X, posinf=0, neginf=0) if X.ndim == 2 else X.reshape(-1, 1))
        assert np.all(np.isfinite(pred))


@settings(max_examples=60)
@given(x=wild_arrays(), Xq=wild_arrays())
def test_predictions_on_wild_points_are_finite_or_named(x, Xq):
    m, _ = _fitted()
    for f, arg in ((m.predict_one, x), (m.jacobian, x), (m.predict, Xq)):
        out = call(f, arg)
        if not isinstance(out, Exception):
            assert np.all(np.isfinite(out))


@settings(max_examples=60)
@given(x=wild_arrays(), y=wild_arrays(), c=st.sampled_from([1e-310, 1e-3, 1.0, 1e16, 1e300]))
def test_a_failed_window_update_changes_nothing(x, y, c):
    w = etmpc.OnlineLSSVR(window=5, gamma=0.5, c=c)
    for t in (0.0, 0.5, 1.0):
        call(w.update, [t, -t], np.sin(t))
    state = (w.n_samples_, w.window_X_.copy() if w.n_samples_ else None)
    pred = call(w.predict_one, [0.2, -0.2]) if w.n_samples_ else None
    out = call(w.update, x, y)
    if isinstance(out, Exception):
        assert w.n_samples_ == state[0]
        if state[1] is not None:
            np.testing.assert_array_equal(w.window_X_, state[1])
            assert call(w.predict_one, [0.2, -0.2]) == pred


PAPER = dict(
    horizon=8,
    Q=2 * np.eye(3),
    R=0.5 * np.eye(2),
    P=np.eye(3),
    u_min=[-2, -2],
    u_max=[2, 2],
    x_min=[-10, -10, -np.inf],
    x_max=[10, 10, np.inf],
)


@settings(max_examples=40)
@given(x0=wild_arrays(), reference=wild_arrays(), warm=st.one_of(st.none(), wild_arrays()))
def test_a_solve_from_wild_data_is_named_and_leaves_the_mpc_as_it_was(x0, reference, warm):
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **PAPER)
    good = mpc.solve([1.0, 2.0, 0.5], [5.0, 8.0, np.pi])
    call(mpc.solve, x0, reference, warm_start=warm)
    again = mpc.solve([1.0, 2.0, 0.5], [5.0, 8.0, np.pi])
    np.testing.assert_array_equal(again.inputs, good.inputs)


@settings(max_examples=60)
@given(Q=wild_arrays(), R=wild_arrays(), horizon=st.one_of(st.integers(-3, 10**13), st.floats(-3, 30)))
def test_wild_problem_data_is_rejected_by_name(Q, R, horizon):
    out = call(etmpc.MPC, etmpc.Unicycle(dt=0.2), horizon=horizon, Q=Q, R=R, P=np.eye(3))
    if isinstance(out, Exception):
        assert str(out).split(":")[0] in {"Q", "R", "P", "horizon", "system"}, str(out)


@settings(max_examples=80)
@given(l=WILD, j=st.one_of(st.integers(-3, 2**64), WILD), eps=WILD, lv=WILD)
def test_bound_functions_return_finite_numbers_or_name_the_argument(l, j, eps, lv):
    for f, args in (
        (bounds.growth, (l, j)),
        (bounds.lz, (l, lv, 1.0, j)),
        (bounds.tightening_radii, (l, eps, j)),
        (bounds.feasibility_eps_bound, (1.0, 1.0, lv, l, j)),
    ):
        out = call(f, *args)
        if not isinstance(out, Exception):
            assert np.all(np.isfinite(out)), (f.__name__, args, out)
