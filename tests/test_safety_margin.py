"""The safety rule's default error threshold "margin" (etmpc.safety.SafetyRule.allowed_error):
Lemma 1 for one step against the box, plus the "measured" amplification check outside a ball
around r*. Checked against a hand computation, recomputed from a closed loop's records, and
against "measured" at rest (the negative control: it fires there on amplified errors)."""

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import etmpc
from etmpc.safety import SafetyRule

pytest.importorskip("casadi")
import kappa_systems  # noqa: E402


def _rule(lfhat=2.0, kappa_rel=1e-2):
    consts = SimpleNamespace(x_min=np.array([-1.0, -2.0]), x_max=np.array([1.0, 2.0]), lfhat=lfhat, w=2.0,
                             kappa_rel=kappa_rel)  # fmt: skip
    return SafetyRule(on=True, box=(consts.x_min, consts.x_max), threshold="margin", constants=consts, horizon=5)


def _run(x, plan_states, since, error_sum, beyond=()):
    """A run's state as the rule reads it: the plan's states, then those f̂ and h predict beyond."""
    xs = [np.asarray(p, float) for p in [*plan_states, *beyond]]
    return SimpleNamespace(prediction=lambda k: xs[k], since=since, states=[np.asarray(x, float)],
                           reference=np.zeros(2), error_sum=error_sum)  # fmt: skip


def test_margin_allows_the_error_that_keeps_the_next_planned_state_in_the_box_by_hand():
    rule = _rule()
    plan = [[0.0, 0.0], [0.5, 0.0], [0.7, 1.0], [0.9, 0.0], [0.0, 0.0], [0.0, 0.0]]
    # inside the ball ν^(1/w)·D = 0.1 · 1 (D = 1: r* to the box's nearest face): the margin only.
    # The next planned state (since = 1 → plan[2] = (0.7, 1.0)) is 0.3 from the face x0 = 1.
    x = [0.05, 0.0]
    assert rule.amplification_radius(np.zeros(2)) == pytest.approx(0.1)
    assert rule.allowed_error(_run(x, plan, 1, 1e-6), 0.1) == pytest.approx((0.3 - 0.1) / 2.0)
    # a next state closer to the face than the bound: nothing allowed (a solve at once)
    assert rule.allowed_error(_run(x, plan, 2, 1e-6), 0.15) == 0.0
    # outside the ball the measured sum applies too, where it is the smaller
    far = [0.5, 0.0]
    assert rule.allowed_error(_run(far, plan, 1, 0.01), 0.1) == pytest.approx(0.01 + 1e-9 * (1 + 0.5))
    assert rule.allowed_error(_run(far, plan, 1, 5.0), 0.1) == pytest.approx(0.1)
    # the plan spent: the state f̂ and h predict next, 0.4 from the face x0 = 1
    assert rule.allowed_error(_run(x, plan, 5, 0.0, beyond=[[0.6, 0.0]]), 0.1) == pytest.approx((0.4 - 0.1) / 2.0)


def test_the_auto_threshold_is_margin_with_constants_and_measured_without():
    s = kappa_systems.pendulum(steps=10)
    assert s.controller("lssvr_etmpc").safety_threshold == "margin"
    trig = s.constants().paper_trigger(0.5, s.gamma)
    assert etmpc.EventTriggeredMPC(s.mpc, trig).safety_threshold == "measured"
    with pytest.raises(etmpc.InvalidArgumentError, match="safety_threshold: 'margin' needs constants"):
        etmpc.EventTriggeredMPC(s.mpc, trig, safety_threshold="margin")


@pytest.fixture(scope="module")
def at_rest():
    s = kappa_systems.pendulum(steps=80)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the runs' AssumptionWarnings are tested elsewhere
        return s, s.run("lssvr_etmpc"), s.run("lssvr_etmpc", safety_threshold="measured")


def test_the_recorded_margin_threshold_is_recomputed_from_the_run(at_rest):
    s, res, _ = at_rest
    c = s.constants()
    lo, hi, L = np.asarray(c.x_min), np.asarray(c.x_max), c.lfhat
    radius = c.kappa_rel ** (1 / c.w) * c.box_distance
    m = np.linalg.norm(res.disturbance - res.disturbance_predicted, axis=1)
    checked, total = 0, 0.0
    for k in range(1, len(res.triggered)):
        total = (0.0 if res.triggered[k - 1] else total) + m[k - 1]
        if res.triggered[k]:
            continue  # the next planned state is the old plan's: not in the records once it is replaced
        nxt = res.predicted_states[k + 1]  # the plan in force at k, one step on
        expected = max(0.0, (np.min(np.minimum(nxt - lo, hi - nxt)) - res.eps[k]) / L)
        if np.linalg.norm(res.states[k] - res.reference) > radius:
            expected = min(expected, total + 1e-9 * (1 + np.linalg.norm(res.states[k])))
        assert res.safety_threshold[k] == pytest.approx(expected, rel=1e-9, abs=1e-15), k
        assert res.prediction_errors[k] <= res.safety_threshold[k] or res.trigger_rules[k] == "quiet"
        checked += 1
    assert checked > 40


def test_at_rest_margin_stops_the_safety_solves_that_measured_makes(at_rest):
    s, margin, measured = at_rest
    safety = ("bound_exceeded", "left_box")

    def tail_safety(res):
        return sum(r in safety for r, t in zip(res.trigger_rules[-30:], res.triggered[-30:]) if t)

    # the negative control: the amplification check fires at rest on the pendulum's tiny errors
    assert tail_safety(measured) >= 3
    assert tail_safety(margin) == 0 and margin.triggered[-30:].sum() <= 2  # a horizon lapse or so
    assert margin.triggered.sum() < measured.triggered.sum()
    # at the same closed-loop cost, inside the constants' box
    assert margin.summary()["closed_loop_cost"] <= 1.02 * measured.summary()["closed_loop_cost"]
    assert np.all(np.abs(margin.states[:, 0]) <= 0.4)


def test_a_bound_as_large_as_the_box_distance_warns_that_the_margin_is_void():
    """A new user's ball-and-beam: γ = max‖d‖ = 0.99 against a box distance of 0.5 made the
    "margin" threshold 0 at every step, and the nominal controller a periodic MPC, silently.
    The warning comes at the run's start, where r* and the bound are known; its negative control
    is the same controller with a bound below the distance."""
    s = kappa_systems.pendulum(steps=10)
    c = s.constants()
    D = c.box_distance  # 0.4: r* = 0 to the face θ = ±0.4
    assert D == pytest.approx(0.4)

    def run(bound):
        ctrl = etmpc.EventTriggeredMPC(s.mpc, c.paper_trigger(0.5, bound), constants=c)
        assert ctrl.safety_threshold == "margin"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = etmpc.simulate(s.plant, ctrl, s.x0, s.steps, s.ref)
        void = [w for w in caught if "allows no prediction error near r*" in str(w.message)]
        return res, void

    res, void = run(1.5 * D)
    assert len(void) == 1 and issubclass(void[0].category, etmpc.errors.EtmpcWarning)
    assert f"the bound in force {1.5 * D:.4g} is at least the distance {D:.4g}" in str(void[0].message)
    assert void[0].filename == __file__  # the caller's simulate
    # what it warns of: no error allowed at any step with a plan in force
    assert np.nanmax(res.safety_threshold) == 0.0
    _, void = run(0.5 * D)
    assert not void
    # nor with the rule off or another threshold
    for options in ({"safety": False}, {"safety_threshold": "measured"}):
        ctrl = etmpc.EventTriggeredMPC(s.mpc, c.paper_trigger(0.5, 1.5 * D), constants=c, **options)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            etmpc.simulate(s.plant, ctrl, s.x0, s.steps, s.ref)
        assert not [w for w in caught if "allows no prediction error" in str(w.message)], options


def test_solves_forced_by_a_void_margin_on_the_way_warn_once_at_the_tenth():
    """A new user's quadruple tank: the nominal model settled at an offset whose next planned
    state lay within the bound of the box's face, so "margin" allowed no error and the rule
    solved at every step, whatever κ, without a word (the start's warning looks at r* only).
    The warning's step is recomputed from the run's records; the negative control is a bound
    below every distance the plan comes to."""
    from etmpc.safety import VOID_MARGIN_SOLVES

    s = kappa_systems.pendulum(steps=40)
    c = s.constants()

    def run(bound):
        ctrl = etmpc.EventTriggeredMPC(s.mpc, c.paper_trigger(0.5, bound), constants=c)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = etmpc.simulate(s.plant, ctrl, s.x0, s.steps, s.ref)
        return res, [w for w in caught if "times because the plan's next state lies within" in str(w.message)]

    res, void = run(1.5 * c.box_distance)
    assert len(void) == 1 and issubclass(void[0].category, etmpc.errors.EtmpcWarning)
    assert void[0].filename == __file__
    forced = np.flatnonzero((res.trigger_rules == "bound_exceeded") & (res.safety_threshold == 0.0))
    assert len(forced) >= VOID_MARGIN_SOLVES
    assert f"at step {forced[VOID_MARGIN_SOLVES - 1]})" in str(void[0].message)
    res, void = run(0.05 * c.box_distance)
    assert not void and not np.any((res.trigger_rules == "bound_exceeded") & (res.safety_threshold == 0.0))


def test_safety_solves_at_twenty_consecutive_steps_warn_once_that_the_controller_is_periodic():
    """A new user's CSTR: L_f̂ = 1300 made the margin 2·10⁻⁴ against errors of 10⁻², and the
    learned controller solved at every step of 3200 by the safety rule, without a word. The
    warning's step is recomputed from the run; the negative control is the example's own run."""
    from etmpc.safety import SAFETY_STREAK

    s = kappa_systems.pendulum(steps=40)
    c = s.constants()

    def run(bound, constants=c, **options):
        trigger = constants.paper_trigger(0.5, bound)
        ctrl = etmpc.EventTriggeredMPC(s.mpc, trigger, constants=constants, **options)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = etmpc.simulate(s.plant, ctrl, s.x0, s.steps, s.ref)
        return res, [w for w in caught if "has forced a solve at each of the last" in str(w.message)]

    quiet_rules = c.with_kappa(1e-30)  # the paper's rules never fire: only the safety rule solves
    res, streak = run(1e-9, safety_threshold="linear", constants=quiet_rules)  # every error passes 1e-9
    assert len(streak) == 1 and issubclass(streak[0].category, etmpc.errors.EtmpcWarning)
    assert streak[0].filename == __file__
    safety = res.trigger_rules == "bound_exceeded"
    run_ends = [k for k in range(SAFETY_STREAK, len(safety)) if safety[k - SAFETY_STREAK + 1 : k + 1].all()]
    assert f"(the latest at step {run_ends[0]})" in str(streak[0].message)
    assert "one-step error" in str(streak[0].message) and "passes the bound the rules assume" in str(streak[0].message)
    # the negative control: the example's nominal controller, its safety solves spread out
    res, streak = run(s.gamma)
    assert not streak and res.triggered.sum() < len(res.triggered)
