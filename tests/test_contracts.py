"""One owner for every contract: the defaults and statuses are the core's, and every layer above
reads them from there (issue 21)."""

import inspect
import re

import numpy as np
import pytest

import etmpc
from etmpc import _core

OWNERS = [
    (etmpc.LSSVR, "lssvr", ["kernel", "gamma", "c", "standardize"]),
    (etmpc.OnlineLSSVR, "online_lssvr", ["window", "kernel", "gamma", "c", "drift_tol"]),
    (etmpc.MPC, "mpc", ["mode", "max_iter", "tol", "line_search"]),
]


@pytest.mark.parametrize("cls, owner, names", OWNERS)
def test_python_signatures_take_their_defaults_from_the_core(cls, owner, names):
    core = _core.defaults()[owner]
    assert sorted(core) == sorted(names)
    params = inspect.signature(cls).parameters
    for name in names:
        assert params[name].default == core[name], name


@pytest.mark.parametrize("cls, owner, names", OWNERS)
def test_the_documented_defaults_are_the_core_s(cls, owner, names):
    """The numpydoc line "name : type, default X" of each parameter states the core's value."""
    core = _core.defaults()[owner]
    doc = inspect.getdoc(cls) or ""
    for name in names:
        found = re.search(rf"^{name} : .*default (\S+)", doc, re.M)
        if found is None:
            continue  # documented without a default line (e.g. a choice list)
        text = found.group(1).strip('"').rstrip(",")
        value = core[name]
        if isinstance(value, (str, bool)):
            assert text == str(value), (name, text, value)
        else:
            assert float(text) == float(value), (name, text, value)


def test_a_constructed_object_uses_the_core_defaults():
    """A wrong default in either layer would show here: the core's own default object (built
    from the Rust `Default`) and the Python one agree on a fit."""
    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(40, 2)), rng.normal(size=40)
    d = _core.defaults()["lssvr"]
    a = etmpc.LSSVR().fit(X, y)
    b = etmpc.LSSVR(kernel=d["kernel"], gamma=d["gamma"], c=d["c"], standardize=d["standardize"]).fit(X, y)
    np.testing.assert_array_equal(a.predict(X), b.predict(X))
    assert etmpc.OnlineLSSVR().window == _core.defaults()["online_lssvr"]["window"]


def test_status_is_the_core_s_list_of_codes_and_successes():
    codes = dict(_core.status_codes())
    assert {s.value for s in etmpc.Status} == set(codes)
    for status in etmpc.Status:
        assert status.success is codes[status.value]
    assert not etmpc.Status.QP_FAILED.success and etmpc.Status.CONVERGED.success


def test_a_solution_s_success_is_its_status_s():
    mpc = etmpc.MPC(
        etmpc.Unicycle(dt=0.2), horizon=10, Q=np.eye(3), R=np.eye(2), P=np.eye(3), u_min=[-2, -2], u_max=[2, 2]
    )
    for x0, mode in (([0, 0, 0], "sqp"), ([1, 1, 0], "rti")):
        sol = mpc.solve(x0, [1, 2, 0], mode=mode)
        assert sol.success is sol.status.success


def test_a_system_owns_its_lipschitz_constant():
    """Constants.compute asks the system (no isinstance on a concrete class): the Unicycle's exact
    L_f, and any object's own state_lipschitz, recorded as computed; without one, sampling."""
    box = dict(x_min=[-10, -10, -np.pi], x_max=[10, 10, 2 * np.pi], u_min=[-2, -2], u_max=[2, 2])
    weights = dict(Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3), reference=[5, 8, np.pi], horizon=5)
    uni = etmpc.Unicycle(dt=0.2, delta=0.4)
    c = etmpc.Constants.compute(uni, **weights, **box)
    assert c.lf == etmpc.bounds.unicycle_state_lipschitz(0.2, 2.0, 0.4) == uni.state_lipschitz([-2, -2], [2, 2])
    assert c.sources["lf"] == "computed"

    class Own:
        nx, nu = 3, 2

        def f(self, x, u):
            return uni.f(x, u)

        def jacobians(self, x, u):
            return uni.jacobians(x, u)

        def state_lipschitz(self, u_min, u_max):
            return 1.75

    own = etmpc.Constants.compute(Own(), **weights, **box)
    assert (own.lf, own.sources["lf"]) == (1.75, "computed")
    del Own.state_lipschitz
    sampled = etmpc.Constants.compute(Own(), **weights, **box)
    assert sampled.sources["lf"] == "sampled" and sampled.lf <= c.lf * 1.0001
