"""MPC.solve_multistart: the core's search (parallel where the model is native, one start after
the other where a Python object is in it) against solving each start with ``MPC.solve`` and
keeping the best; the early drop against the full search, with a too aggressive drop as the
negative control; the errors.

The oracle of "best" is written here from the documented order (success first, then the cost;
without any success, the least constraint violation, then the cost; the earliest among
equals), not taken from the package."""

from __future__ import annotations

import numpy as np
import pytest
from fixtures import UNICYCLE, PythonUnicycle, paper_lssvr

import etmpc
from etmpc.experiments import paper

SETTING = paper.Setting()
REF = np.array([5.0, 8.0, np.pi])


def best_of_single_solves(mpc, x0, ref, starts=None, **options):
    """Each start solved by MPC.solve on its own, and the first best by the documented order."""
    best = None
    for start in mpc.input_corner_guesses() if starts is None else starts:
        sol = mpc.solve(x0, ref, warm_start=start, **options)
        if best is None:
            best = sol
        elif sol.success != best.success:
            best = sol if sol.success else best
        elif sol.success and sol.cost < best.cost:
            best = sol
        elif not sol.success and (sol.constraint_violation, sol.cost) < (best.constraint_violation, best.cost):
            best = sol
    return best


def same(a, b):
    assert a.status == b.status
    assert abs(a.cost - b.cost) <= 1e-12 * max(1.0, abs(b.cost)), (a.cost, b.cost)


def random_x0s(count, seed):
    rng = np.random.default_rng(seed)
    return [np.array([rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-np.pi, np.pi)]) for _ in range(count)]


@pytest.fixture(scope="module")
def lssvr():
    return paper_lssvr()


class Delegate:
    """A Python-object compensator (not an etmpc model): predict, jacobian and hessian of one."""

    def __init__(self, model):
        self.model, self.calls = model, 0

    def predict(self, Z):
        self.calls += 1
        return self.model.predict(Z)

    def jacobian(self, z):
        return self.model.jacobian(z)

    def hessian(self, z, y):
        return self.model.hessian(z, y)


X0S = [[0, 0, 0], [-5, 2, -1], [9, -9, 1.5], [-8, 8, -2], [6, 2, -1]]


@pytest.mark.parametrize("x0", X0S)
def test_the_paper_unicycle_multistart_is_the_best_of_the_single_solves(x0):
    mpc = paper.mpc()
    single = best_of_single_solves(mpc, x0, REF)
    same(mpc.solve_multistart(x0, REF), single)
    # without the early drop, in parallel and one start after the other: the same plan
    for parallel in (True, False):
        plan = mpc._multistart(x0, REF, mpc.input_corner_guesses(), {}, early_drop=False, parallel=parallel)
        same(plan, single)
        np.testing.assert_array_equal(plan.inputs, single.inputs)


def test_other_problems_give_the_best_of_the_single_solves(lssvr):
    mpc = paper.mpc()
    # the compensated model (native LSSVR: solved in parallel), tightened boxes, an input reference
    radii = np.linspace(0, 0.5, SETTING.horizon + 1)
    for x0 in ([-5, 2, -1], [3, -4, 2]):
        for options in ({"compensator": lssvr}, {"tightening": radii}, {"u_ref": [0.3, -0.2]}, {"mode": "rti"}):
            same(mpc.solve_multistart(x0, REF, **options), best_of_single_solves(mpc, x0, REF, **options))
    # the unicycle written in Python (the starts one after the other, under the GIL)
    py = etmpc.MPC(PythonUnicycle(), **UNICYCLE)
    same(py.solve_multistart([-5, 2, -1], REF), best_of_single_solves(py, [-5, 2, -1], REF))
    # a linear system: one QP per start
    lin = etmpc.MPC(
        etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]]),
        horizon=10,
        Q=np.eye(2),
        R=[[0.1]],
        P=np.eye(2),
        u_min=[-1],
        u_max=[1],
    )
    same(lin.solve_multistart([1.0, -0.5], [0.0, 0.0]), best_of_single_solves(lin, [1.0, -0.5], [0.0, 0.0]))
    # given starting points: a Solution, a WarmStart and an array
    first = mpc.solve([-5, 2, -1], REF)
    starts = [None, first, first.shifted(), np.ones((SETTING.horizon, 2))]
    same(
        mpc.solve_multistart([-5, 2, -1], REF, warm_starts=starts), best_of_single_solves(mpc, [-5, 2, -1], REF, starts)
    )


def test_the_bicycle_from_casadi_gives_the_best_of_the_single_solves():
    pytest.importorskip("casadi")
    from fixtures import bicycle

    system, setup = bicycle()
    mpc = etmpc.MPC(system, **setup)
    for x0 in ([10.0, -8.0, 2.0, 1.0], [-12.0, 5.0, -1.0, 4.0]):
        same(mpc.solve_multistart(x0, np.zeros(4)), best_of_single_solves(mpc, x0, np.zeros(4)))


def test_a_python_object_compensator_is_solved_one_start_after_the_other(lssvr):
    mpc = paper.mpc()
    wrapper = Delegate(lssvr)
    for x0 in ([-5, 2, -1], [0, 0, 0]):
        found = mpc.solve_multistart(x0, REF, compensator=wrapper)
        same(found, best_of_single_solves(mpc, x0, REF, compensator=wrapper))
        # the wrapper delegates to the native model: the same plan as the native path
        same(found, mpc.solve_multistart(x0, REF, compensator=lssvr))
    assert wrapper.calls > 0


def test_the_early_drop_never_loses_the_full_searchs_plan_and_a_too_aggressive_one_does():
    mpc = paper.mpc()
    starts = mpc.input_corner_guesses()
    lost_aggressive, dropped_any = 0, False
    for x0 in random_x0s(30, 5):
        full = mpc._multistart(x0, REF, starts, {}, early_drop=False, parallel=False)
        for parallel in (False, True):
            out = mpc._core.solve_multistart(
                x0.tolist(), REF.tolist(), [mpc._warm_parts(s) for s in starts], parallel=parallel
            )
            dropped_any |= out["dropped"] > 0
            assert out["cost"] <= full.cost * (1 + 1e-12), (x0, parallel, out["cost"], full.cost)
        same(mpc._multistart(x0, REF, starts, {}), full)
        # the negative control: drop any start above half the best finished cost after one QP
        rash = mpc._multistart(x0, REF, starts, {}, early_drop=(1, 0.0, -0.5, 0.0, 0.0), parallel=False)
        lost_aggressive += rash.cost > full.cost * (1 + 1e-9)
    assert dropped_any, "the default drop never fired: nothing was tested"
    assert lost_aggressive > 0, "the too aggressive drop lost nothing: the test has no teeth"


def test_bad_input_still_raises_the_named_errors():
    mpc = paper.mpc()
    with pytest.raises(etmpc.InvalidArgumentError, match="warm_starts"):
        mpc.solve_multistart([0, 0, 0], REF, warm_starts=[])
    with pytest.raises(etmpc.InvalidArgumentError, match="warm_start: give"):
        mpc.solve_multistart([0, 0, 0], REF, warm_start=None)
    with pytest.raises(etmpc.InvalidArgumentError, match="warm_starts: give a list"):
        mpc.solve_multistart([0, 0, 0], REF, warm_starts=np.zeros((SETTING.horizon, 2)))
    with pytest.raises(etmpc.InvalidTypeError, match="warm_starts"):
        mpc.solve_multistart([0, 0, 0], REF, warm_starts=3)
    with pytest.raises(etmpc.InvalidArgumentError, match=r"warm_start: expected shape"):
        mpc.solve_multistart([0, 0, 0], REF, warm_starts=[None, np.zeros((3, 2))])
    with pytest.raises(etmpc.InvalidArgumentError, match="x0"):
        mpc.solve_multistart([0, 0], REF)
    with pytest.raises(etmpc.InvalidArgumentError, match="x0"):
        mpc.solve_multistart([np.nan, 0, 0], REF)
    with pytest.raises(etmpc.InvalidArgumentError, match="reference"):
        mpc.solve_multistart([0, 0, 0], [1, 2])
    with pytest.raises(etmpc.InvalidArgumentError, match="tightening"):
        mpc.solve_multistart([0, 0, 0], REF, tightening=[0.1])
    with pytest.raises(etmpc.InvalidArgumentError, match="mode"):
        mpc.solve_multistart([0, 0, 0], REF, mode="fast")
    with pytest.raises(TypeError, match="unexpected keyword"):
        mpc.solve_multistart([0, 0, 0], REF, horizon=3)
    with pytest.raises(etmpc.SolveError):
        etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, "horizon": 3}).solve_multistart(
            [15, 0, 0], REF, raise_on_failure=True
        )

    # a Python system's exception comes through as it was raised
    class Broken(PythonUnicycle):
        def f(self, x, u):
            raise RuntimeError("broken model")

    with pytest.raises(RuntimeError, match="broken model"):
        etmpc.MPC(Broken(), **UNICYCLE).solve_multistart([1, 1, 0], REF, warm_starts=[np.zeros((SETTING.horizon, 2))])
    # and the MPC is still usable
    assert mpc.solve_multistart([0, 0, 0], REF).success
