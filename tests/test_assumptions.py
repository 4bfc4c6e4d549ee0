"""The nominal event-triggered controller on a swing-up (issue 20): it ends upright, and where an
assumption of the analysis fails it says so at run time, with an AssumptionWarning naming the
assumption and the step; a run inside the constants' box with its bound holding says nothing."""

import warnings

import numpy as np
import pytest

import etmpc
from etmpc.errors import AssumptionWarning

pytest.importorskip("casadi")
import kappa_systems  # noqa: E402


def run_recording(setup, kind, **options):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ctrl = setup.controller(kind, **options)
        res = etmpc.simulate(setup.plant, ctrl, setup.x0, setup.steps, setup.ref)
    found = [str(w.message) for w in caught if issubclass(w.category, AssumptionWarning)]
    return res, ctrl, found


@pytest.fixture(scope="module")
def swing():
    return kappa_systems.pendulum_swing_up()


def test_the_nominal_controller_swings_the_pendulum_up_and_names_the_box_it_starts_outside(swing):
    res, ctrl, found = run_recording(swing, "standard_etmpc")
    theta = res.states[:, 0]
    assert np.abs(theta[-20:]).max() < 0.05  # upright and held
    periodic = swing.run("periodic_mpc")
    assert res.triggered.sum() <= 0.5 * periodic.triggered.sum()
    assert res.closed_loop_cost() <= 1.02 * periodic.closed_loop_cost()
    # hanging is outside |θ| ≤ 0.5, the box the constants hold on: said at step 0, once
    box = [m for m in found if "outside the box the constants were computed over" in m]
    assert len(box) == 1 and box[0].startswith("assumption failed at step 0") and "x[0] = 3.042" in box[0]
    assert "rule 'left_box'" in box[0]
    assert ctrl.assumption_violations["box"] == 0
    # the recorded violation of the bound is the first step whose one-step error passes γ
    err = np.linalg.norm(res.disturbance - res.disturbance_predicted, axis=1)
    first = int(np.argmax(err > swing.gamma * (1 + 1e-9)))
    assert err.max() > swing.gamma and ctrl.assumption_violations["bound"] == first
    (bound,) = [m for m in found if "one-step error" in m]
    assert bound.startswith(f"assumption failed at step {first}")
    assert "γ, the nominal model's disturbance bound" in bound


def test_without_the_safety_rule_it_falls_and_the_warnings_say_nothing_forces_a_solve(swing):
    """The negative control: the paper's rules alone run the stale plan and the pendulum is not
    held; the same assumptions fail, and the warnings say that nothing acts on them."""
    res, ctrl, found = run_recording(swing, "standard_etmpc", safety=False)
    assert np.abs(res.states[-20:, 0]).max() > 1.0
    assert set(ctrl.assumption_violations) == {"box", "bound"}
    assert len(found) == 2 and all("nothing forces a solve" in m for m in found)


def test_a_run_inside_the_box_whose_bound_holds_warns_of_nothing():
    s = kappa_systems.pendulum()
    res, ctrl, found = run_recording(s, "standard_etmpc")
    assert found == [] and ctrl.assumption_violations == {}
    assert np.all(np.abs(res.states[:, 0]) <= 0.4)
    # a periodic MPC makes no claim to check, even outside the box
    _, periodic, found = run_recording(kappa_systems.pendulum_swing_up(steps=10), "periodic_mpc")
    assert found == [] and periodic.assumption_violations == {}


def test_the_learned_controller_names_epsilon_when_its_estimate_is_exceeded():
    s = kappa_systems.pendulum_swing_up(steps=60)
    res, ctrl, found = run_recording(s, "lssvr_etmpc")
    err = np.linalg.norm(res.disturbance - res.disturbance_predicted, axis=1)
    exceeded = np.flatnonzero(err > res.eps[: len(err)] * (1 + 1e-9))
    if exceeded.size:
        (m,) = [m for m in found if "one-step error" in m]
        assert ctrl.assumption_violations["bound"] == exceeded[0] and "ε, the learned model's bound (3)" in m
    else:
        assert "bound" not in ctrl.assumption_violations


def test_the_cartpole_swing_up_of_the_issue_ends_upright():
    """The issue's swing-up: the plant's pole 30 % heavier. Under default settings the nominal
    controller swings the pole up and holds it, with half the periodic MPC's solves."""
    s = kappa_systems.cartpole_swing_up()
    res, ctrl, found = run_recording(s, "standard_etmpc")
    assert np.abs(res.states[-20:, 1]).max() < 0.05
    assert res.triggered.sum() <= 0.6 * s.steps
    assert "box" in ctrl.assumption_violations and any("x[1] = 3.142" in m for m in found)


def test_a_stale_plan_whose_cost_decrease_failed_is_named_and_its_error_ratio_reported():
    # A leaky plant (A = 0.6 against the model's 0.9) settles 0.75 off r* under the plan's holding
    # input; with the default ν the rules never fire (2 solves: the first and the lapse), yet
    # (1 − σ) α Σ‖x − r*‖^w passes the plan's cost J*, which Theorem 1 bounds it by while they hold.
    model, plant = etmpc.LinearSystem([[0.9]], [0.1]), etmpc.LinearSystem([[0.6]], [0.1])
    box = dict(x_min=[-2.0], x_max=[4.0], u_min=[0.0], u_max=[3.0])
    kw = dict(Q=np.eye(1), R=[[1.0]], P=5 * np.eye(1), horizon=20)
    consts = etmpc.Constants.compute(model, reference=[1.0], **kw, **box)
    mpc = etmpc.MPC(model, **kw, **box)

    def run(c):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ctrl = etmpc.EventTriggeredMPC(mpc, c.paper_trigger(0.5, 0.4), constants=c)
            res = etmpc.simulate(plant, ctrl, [0.0], 40, [1.0], u_ref=[1.0])
        return res, ctrl, [str(w.message) for w in caught if issubclass(w.category, AssumptionWarning)]

    res, ctrl, found = run(consts)
    assert res.triggered.sum() == 2 and res.summary()["final_error"] > 0.7
    (message,) = found
    k = ctrl.assumption_violations["decrease"]
    assert f"assumption failed at step {k}" in message and "exceeds the plan's cost J*" in message
    # the numbers, by hand: the solve at 0, no quiet step, σ = 0.5, α and w of the constants
    d = np.abs(res.states[: k + 1, 0] - 1.0)
    promised = 0.5 * consts.alpha * np.sum(d**consts.w)
    cost = mpc.solve([0.0], [1.0], u_ref=[1.0]).cost
    assert promised > cost and 0.5 * consts.alpha * np.sum(d[:-1] ** consts.w) <= cost
    assert f"{promised:.4g}" in message
    ratio = res.summary()["max_error_ratio"]
    assert ratio == pytest.approx(np.max(res.prediction_errors / res.eps)) and ratio > 1
    # the negative control: κ = 1, whose rules fire, keeps its promise and says nothing
    res, ctrl, found = run(consts.with_kappa(1.0))
    assert res.triggered.sum() > 30 and found == [] and "decrease" not in ctrl.assumption_violations
    # a periodic trigger has no bound: the ratio is NaN
    periodic = etmpc.simulate(plant, etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger()), [0.0], 5, [1.0])
    assert np.isnan(periodic.summary()["max_error_ratio"])


def test_constants_for_another_reference_or_system_are_named():
    """Constants hold around the reference they were computed for: a run towards another one
    warns once at step 0 ("reference"), the same reference says nothing; constants of a system
    with another number of states are refused by name (they had surfaced as a safety_box error)."""
    system = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]])
    box = dict(x_min=[-2, -2], x_max=[2, 2], u_min=[-1], u_max=[1])
    weights = dict(Q=np.eye(2), R=[[0.1]], P=np.eye(2))
    mpc = etmpc.MPC(system, horizon=10, **weights, **box)
    constants = etmpc.Constants.compute(system, **weights, **box, reference=[0.5, 0.0], horizon=10)

    def warned_on(reference):
        ctrl = etmpc.EventTriggeredMPC(mpc, constants.paper_trigger(0.5, 0.01), constants=constants)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ctrl.reset(reference)
        return [str(w.message) for w in caught if issubclass(w.category, AssumptionWarning)], ctrl

    found, ctrl = warned_on([0.0, 0.0])
    assert ctrl.assumption_violations == {"reference": 0}
    assert len(found) == 1 and "computed around r* = [0.5, 0.0], this run tracks [0.0, 0.0]" in found[0]
    found, ctrl = warned_on([0.5, 0.0])
    assert found == [] and ctrl.assumption_violations == {}
    unicycle = etmpc.Constants.compute(etmpc.Unicycle(dt=0.2), Q=np.eye(3), R=np.eye(2), P=np.eye(3),
                                       x_min=[-10, -10, -3], x_max=[10, 10, 6], u_min=[-2, -2], u_max=[2, 2],
                                       reference=[5, 8, 3], horizon=10)  # fmt: skip
    with pytest.raises(
        etmpc.InvalidArgumentError, match=r"^constants: computed for a system with 3 states, the MPC's has 2"
    ):
        etmpc.EventTriggeredMPC(mpc, unicycle.paper_trigger(0.5, 0.16), constants=unicycle)
    # constants of other weights (a new user's identity Q and P beside the MPC's) had L_V and L_c
    # silently wrong; each weight that a computed constant used is checked, and only those
    for name, other in (("Q", 2 * np.eye(2)), ("R", [[0.2]]), ("P", 3 * np.eye(2))):
        c = etmpc.Constants.compute(system, **{**weights, name: other}, **box, reference=[0.5, 0.0], horizon=10)
        with pytest.raises(etmpc.InvalidArgumentError, match=rf"^constants: computed with another {name} than"):
            etmpc.EventTriggeredMPC(mpc, c.paper_trigger(0.5, 0.01), constants=c)
    given = etmpc.Constants.compute(system, **{**weights, "P": 3 * np.eye(2)}, **box, reference=[0.5, 0.0],
                                    horizon=10, lv=constants.lv)  # fmt: skip
    assert set(given.weights) == {"Q", "R"}
    etmpc.EventTriggeredMPC(mpc, given.paper_trigger(0.5, 0.01), constants=given)  # L_V given: P unused
    assert constants.weights["P"] == ((1.0, 0.0), (0.0, 1.0)) and constants.to_dict()["weights"]["R"] == ((0.1,),)


def test_a_learned_bound_passed_before_any_measured_error_names_the_initial_eps_and_its_data():
    # The swing-up starts at θ = π − 0.1, far outside the pre-training's |θ| ≤ 0.5: the first
    # error (0.37) passes ε₀ = 1.5 × the largest leave-one-out residual (0.0176) there. That is a
    # true failure, but no error has been measured yet: the warning says where ε₀ came from.
    s = kappa_systems.pendulum_swing_up(steps=2)
    res, ctrl, found = run_recording(s, "lssvr_etmpc")
    (m,) = [m for m in found if "one-step error" in m]
    assert ctrl.assumption_violations["bound"] == 0
    g = s.learner()
    g.extend(s.Z, s.D)
    loo = float(np.max(np.linalg.norm(g.loo_residuals(), axis=1)))
    assert res.eps[0] == pytest.approx(1.5 * loo, rel=1e-12)
    assert f"exceeds {1.5 * loo:.4g} = ε" in m and "before any error was measured" in m
    held = f"the {len(s.Z)} samples it holds"
    assert f"eps_safety 1.5 × the largest leave-one-out residual of the learner on {held} ({loo:.4g})" in m
    assert "measured so far" not in m
    lo, hi = s.Z[:, 0].min(), s.Z[:, 0].max()
    assert f"z[0] = {s.x0[0]:.4g}, the samples' range [{lo:.4g}, {hi:.4g}]" in m
    # A failure after the first step is against the running estimate, and says so.
    later = kappa_systems.vanderpol(steps=4)
    later.x0 = np.array([-1.78, 2.69])
    res, ctrl, found = run_recording(later, "lssvr_etmpc")
    (m,) = [m for m in found if "one-step error" in m]
    assert ctrl.assumption_violations["bound"] == 1 and "estimated from the errors measured so far" in m
    assert "before any error was measured" not in m


def test_a_state_just_outside_the_box_is_not_printed_as_its_bound():
    # A trial's quadrotor read "x[5] = 6 outside [-6, 6]" for θ̇ = 6.0000358.
    from types import SimpleNamespace

    from etmpc.safety import AssumptionChecks, SafetyRule

    box = (np.array([-1.0, -6.0]), np.array([1.0, 6.0]))
    consts = SimpleNamespace(x_min=box[0], x_max=box[1], lfhat=1.0, w=2.0, kappa_rel=1e-2)
    rule = SafetyRule(on=True, box=box, threshold="measured", constants=consts, horizon=5)
    checks = AssumptionChecks(consts, SimpleNamespace(bound=0.1), rule)
    for x, shown in (
        ([0.0, 6.0000358], "x[1] = 6.0000358 outside [-6, 6]"),
        ([0.0, 7.5], "x[1] = 7.5 outside [-6, 6]"),
    ):
        run = SimpleNamespace(violations={}, states=[np.zeros(2)])
        with pytest.warns(AssumptionWarning) as record:
            checks.check_box(run, np.array(x))
        assert shown in str(record[0].message) and run.violations == {"box": 0}
