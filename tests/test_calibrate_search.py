"""calibrate_kappa meets its target to ±20 % or says why not: a scan and bisection in log κ that
follows the count in either direction, a jump named with the rules that fire on each side (the
quiet region turning void, checked against the κ of ν = 1 computed from the constants), a count
that is not monotone in κ, and solves that only the safety rule makes."""

import re
import warnings

import numpy as np
import pytest

import etmpc
from etmpc.errors import CalibrationWarning

SYS = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
MPC = etmpc.MPC(SYS, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])


def periodic(every_of_kappa):
    def make(kappa):
        return etmpc.EventTriggeredMPC(MPC, etmpc.PeriodicTrigger(every=every_of_kappa(kappa)), safety=False)

    return make


def count(make, kappa, steps=40):
    return int(etmpc.simulate(SYS, make(kappa), [1.0, 0.0], steps, [0, 0]).triggered.sum())


def test_a_count_that_falls_with_kappa_is_followed_to_its_target():
    # every grows with log κ: 40 solves at κ = 1e-30, 1 at κ = 1e5 (the learned controller's shape)
    make = periodic(lambda k: max(1, int(np.log10(k) + 31)))
    with warnings.catch_warnings():
        warnings.simplefilter("error", CalibrationWarning)
        kappa, n = etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 40, [0, 0], target=5, full_output=True)
    assert abs(n - 5) <= 1 and n == count(make, kappa)


def test_a_count_that_is_not_monotone_is_detected():
    # 40 solves below 1e-20 and above 1e-5, 1 between: 20 lies on two jumps
    make = periodic(lambda k: 50 if 1e-20 <= k < 1e-5 else 1)
    with pytest.warns(CalibrationWarning) as caught:
        kappa, n = etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 40, [0, 0], target=20, iters=20, full_output=True)
    (w,) = [w for w in caught if issubclass(w.category, CalibrationWarning)]
    message = str(w.message)
    assert n in (1, 40) and n == count(make, kappa)
    assert re.search(r"jumps from \d+ \(κ = \S+\) to \d+ \(κ = \S+\) and no κ between gives another", message)
    assert "not monotone in κ" in message
    # the negative control: a reachable target on the same controller says nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error", CalibrationWarning)
        etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 40, [0, 0], target=40)


def test_a_count_that_falls_by_a_few_solves_before_a_jump_is_not_monotone():
    """A new user's two-tank plant: 6 solves at small κ, 2 in between, 100 above a jump, target
    25: the closest count is 6, and the warning says that the count fell (6 → 2) as κ grew, not
    only that it jumps (a fall of 4 solves is below the target's ±20 %, which had hidden it)."""
    make = periodic(lambda k: 17 if k < 1e-6 else (50 if k < 1e-3 else 1))
    with pytest.warns(CalibrationWarning) as caught:
        kappa, n = etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 100, [0, 0], target=25, full_output=True)
    (w,) = [w for w in caught if issubclass(w.category, CalibrationWarning)]
    assert n == 6 and "not monotone in κ (6 solves at κ" in str(w.message) and "but 2 at the larger κ" in str(w.message)


def test_a_kappa_whose_count_costs_far_more_than_the_cheapest_trial_says_so():
    """A new user's quadrotor: the nominal controller's calibrated κ met its count at 1.99× the
    periodic MPC's cost, silently. Here a plant with half the model's input gain, and no terminal
    feedback once a plan is spent: one solve in 40 steps costs 2.2× a solve per step. The
    warning's ratio is recomputed from the runs; the negative control is a target whose run costs
    about what the cheapest does."""
    plant = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.0025, 0.05])

    def make_every(every_of_kappa):
        def make(kappa):
            trigger = etmpc.PeriodicTrigger(every=every_of_kappa(kappa))
            return etmpc.EventTriggeredMPC(MPC, trigger, safety=False, terminal_controller=lambda x: np.zeros(1))

        return make

    x0 = [1.0, 0.5]
    make = make_every(lambda k: 1 if k < 1e-5 else 40)  # a solve per step below 1e-5, then one in 40
    with pytest.warns(CalibrationWarning) as caught:
        kappa, n = etmpc.calibrate_kappa(make, plant, x0, 40, [0, 0], target=1, full_output=True)
    (w,) = [w for w in caught if "that of the cheapest trial" in str(w.message)]
    cost = {k: etmpc.simulate(plant, make(k), x0, 40, [0, 0]).closed_loop_cost() for k in (kappa, 1e-30)}
    assert n == 1 and cost[kappa] > 1.5 * cost[1e-30]
    assert f"{cost[kappa] / cost[1e-30]:.3g}× that of the cheapest trial" in str(w.message)
    # the negative control: every second step costs about what every step does
    with warnings.catch_warnings():
        warnings.simplefilter("error", CalibrationWarning)
        etmpc.calibrate_kappa(make_every(lambda k: 1 if k < 1e-5 else 2), plant, x0, 40, [0, 0], target=20)


def lost_below(threshold, every_lost=8, box_lost=1e-9):
    """Periodic controllers whose runs below κ = ``threshold`` end outside their safety box (a box
    of ±``box_lost`` around r* that a run from (1, 0) does not reach in 40 steps: the plant lost,
    as far as calibrate_kappa can tell) after 40 / ``every_lost`` solves; above, 40 solves inside."""

    def make(kappa):
        lost = kappa < threshold
        half = box_lost if lost else 5.0
        trigger = etmpc.PeriodicTrigger(every=every_lost if lost else 1)
        return etmpc.EventTriggeredMPC(MPC, trigger, safety=False, safety_box=([-half] * 2, [half] * 2))

    return make


def test_a_kappa_whose_run_lost_the_plant_is_not_returned():
    """A new user's ball-and-beam: calibrated with safety=False, the κ whose count met the target
    was one whose run lost the ball. Trials that end outside the safety box are not returned
    while another kept the plant, and the warning says how many lost it."""
    make = lost_below(1e-10)
    with pytest.warns(CalibrationWarning) as caught:
        kappa, n = etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 40, [0, 0], target=5, full_output=True)
    (w,) = [w for w in caught if issubclass(w.category, CalibrationWarning)]
    assert kappa >= 1e-10 and n == 40 == count(make, kappa)
    kept = r"of the runs that kept the plant in the safety box \(\d+ of \d+ trial runs ended outside"
    assert re.search(kept, str(w.message))
    assert "(5 solves)" in str(w.message)
    # every run lost: that comes first
    with pytest.warns(CalibrationWarning) as caught:
        etmpc.calibrate_kappa(lost_below(1e300), SYS, [1.0, 0.0], 40, [0, 0], target=5)
    (w,) = [w for w in caught if issubclass(w.category, CalibrationWarning)]
    assert str(w.message).startswith("calibrate_kappa: every trial run ended outside the safety box")
    # the negative control: the same counts inside a box the runs keep meet the target silently
    with warnings.catch_warnings():
        warnings.simplefilter("error", CalibrationWarning)
        kept = lost_below(1e-10, box_lost=5.0)
        kappa, n = etmpc.calibrate_kappa(kept, SYS, [1.0, 0.0], 40, [0, 0], target=5, full_output=True)
    assert kappa < 1e-10 and n == 5


@pytest.fixture(scope="module")
def thermal():
    pytest.importorskip("casadi")
    import kappa_systems

    return kappa_systems.thermal()


def test_the_jump_where_the_quiet_region_turns_void_is_named_at_nu_1(thermal):
    """The nominal thermal model: 1 solve while the quiet region of γ fits in the box, ~79 when
    it is void. The jump the warning names brackets κ₁ = σ α D^w/(L_Z_0 γ), computed here from
    the constants, and its counts are those of runs on either side of κ₁."""
    s = thermal
    with pytest.warns(CalibrationWarning) as caught:
        etmpc.calibrate_kappa(lambda k: s.controller("standard_etmpc", kappa=k, safety=False), s.plant, s.x0,
                              s.steps, s.ref, target=0.25)  # fmt: skip
    (message,) = [str(w.message) for w in caught if issubclass(w.category, CalibrationWarning)]
    m = re.search(r"jumps from (\d+) \(κ = (\S+)\) to (\d+) \(κ = (\S+)\)", message)
    assert m, message
    below, k_below, above, k_above = int(m[1]), float(m[2]), int(m[3]), float(m[4])
    unit = 0.5 * s.consts.alpha * s.consts.box_distance**s.consts.w / (s.consts.lz_unscaled[0] * s.gamma)
    assert k_below < unit * 1.002 and k_above > unit * 0.998 and k_above / k_below < 1.05
    near = {f: s.run("standard_etmpc", kappa=f * unit, safety=False) for f in (0.99, 1.01)}
    assert (near[0.99].triggered.sum(), near[1.01].triggered.sum()) == (below, above)
    assert below <= 4 and above >= 70
    # the cause, read from the runs' trigger_rules: (19) fires at rest once the quiet region is void
    assert "'eq19'" in message and "the quiet region is void" in message
    assert "quiet" in near[0.99].trigger_rules and "quiet" not in near[1.01].trigger_rules


def test_solves_that_only_the_safety_rule_makes_are_named():
    pytest.importorskip("casadi")
    import kappa_systems

    s = kappa_systems.pendulum(steps=40)
    with pytest.warns(CalibrationWarning, match="is the safety rule's .* which κ does not scale") as caught:
        kappa, n = etmpc.calibrate_kappa(lambda k: s.controller("lssvr_etmpc", kappa=k), s.plant, s.x0, s.steps,
                                         s.ref, target=1, iters=6, full_output=True)  # fmt: skip
    res = s.run("lssvr_etmpc", kappa=kappa)
    assert n > 2 and set(np.array(res.trigger_rules)[res.triggered]) <= {"initial", "bound_exceeded"}
    assert len([w for w in caught if issubclass(w.category, CalibrationWarning)]) == 1


def test_the_advice_on_where_to_widen_follows_the_counts_observed():
    # 4 solves at every κ, the target 15: only a larger κ (stricter rules) can add solves; the
    # old advice read "widen downwards" off a tie at the small end
    make = periodic(lambda k: 10)
    with pytest.warns(CalibrationWarning) as caught:
        etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 40, [0, 0], target=15, iters=5)
    (message,) = [str(w.message) for w in caught if issubclass(w.category, CalibrationWarning)]
    assert "widen log10_range upwards" in message and "downwards" not in message, message
    # counts that rise with κ and stay below the target: upwards too
    make = periodic(lambda k: 40 if k < 1e-10 else 20)
    with pytest.warns(CalibrationWarning) as caught:
        etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 40, [0, 0], target=15, iters=5)
    (message,) = [str(w.message) for w in caught if issubclass(w.category, CalibrationWarning)]
    assert "come closer to the target as κ grows: widen log10_range upwards" in message, message
    # the negative control: counts that come closer as κ falls say downwards
    make = periodic(lambda k: 20 if k < 1e-10 else 40)
    with pytest.warns(CalibrationWarning) as caught:
        etmpc.calibrate_kappa(make, SYS, [1.0, 0.0], 40, [0, 0], target=15, iters=5)
    (message,) = [str(w.message) for w in caught if issubclass(w.category, CalibrationWarning)]
    assert "come closer to the target as κ falls: widen log10_range downwards" in message, message


def _learned_double_integrator():
    """A learned controller whose ε (from its pre-training) lies decades below the trigger's γ."""
    plant = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.006, 0.12])
    box = dict(x_min=[-2, -2], x_max=[2, 2], u_min=[-1], u_max=[1])
    consts = etmpc.Constants.compute(SYS, Q=np.eye(2), R=[[0.1]], P=np.eye(2), reference=[0, 0], horizon=10, **box)
    rng = np.random.default_rng(0)
    Z = rng.uniform([-2, -2, -1], [2, 2, 1], size=(60, 3))
    D = np.array([plant.f(z[:2], z[2:]) - SYS.f(z[:2], z[2:]) for z in Z])
    mpc = etmpc.MPC(SYS, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)
    gamma = 1.0  # generous: ‖d‖ ≤ 0.03 here

    def make(kappa):
        return etmpc.EventTriggeredMPC(mpc, consts.with_kappa(kappa).paper_trigger(0.5, gamma),
                                       learner=etmpc.OnlineLSSVR(window=60, gamma=1.0, c=1e4),
                                       pretrain=(Z, D), constants=consts)  # fmt: skip

    return plant, consts, gamma, make


def test_the_default_bracket_reaches_the_kappa_where_a_learned_controllers_rules_come_alive():
    plant, consts, gamma, make = _learned_double_integrator()
    tried = []

    def recording(kappa):
        tried.append(kappa)
        return make(kappa)

    eps = make(1.0).initial_eps()
    assert eps < 0.1 * gamma
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        etmpc.calibrate_kappa(recording, plant, [1.0, 0.0], 20, [0, 0], target=20, iters=5)
    # κ₁(b) = σ α D^w/(L_Z_0 b) by hand; the bracket runs from 1e-8 κ₁(γ) to at least 1e2 κ₁(ε)
    scale = 0.5 * consts.alpha * consts.box_distance**consts.w / consts.lz_unscaled[0]
    trials = tried[1:]  # the first call reads the trigger
    assert min(trials) == pytest.approx(1e-8 * scale / gamma, rel=1e-9)
    assert max(trials) >= 0.999e2 * scale / eps  # the nominal bracket stopped at 1e2 κ₁(γ)
