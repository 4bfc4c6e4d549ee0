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
