"""The relative κ (docs/design.md item 17): κ = ν σ α D^w / (L_Z_0 · bound), against an independent
computation of (17), of D and of the rule (19)'s two sides; the raw κ kept as it was; bad input
named; and the default ν in the closed loop against calibrate_kappa."""

import math
import warnings

import numpy as np
import pytest

import etmpc
from etmpc import bounds

A, B = [[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1]
MODEL = etmpc.LinearSystem(A, B)
BOX = dict(x_min=[-2.0, -1.0], x_max=[3.0, 2.0], u_min=[-1.0], u_max=[1.0])
REF = [0.5, 0.25]  # D = min(0.5 + 2, 3 − 0.5, 0.25 + 1, 2 − 0.25) = 1.25
Q, R = np.diag([2.0, 1.0]), [[0.5]]
N = 8


def compute(**kw):
    return etmpc.Constants.compute(MODEL, Q=Q, R=R, P=np.eye(2), reference=REF, horizon=N, **BOX, **kw)


def lz0_by_hand(c):
    """(17) at j = 0 from its definition: L_V L^(N−1) + L_c Σ_{i<N−1} Lⁱ, L = L_f + L_g."""
    L = c.lf + c.lg
    return c.lv * L ** (N - 1) + c.lc * sum(L**i for i in range(N - 1))


def test_the_default_is_relative_and_its_kappa_is_the_formula():
    c = compute()
    assert c.kappa is None and c.kappa_rel == bounds.DEFAULT_KAPPA_REL == 1e-3
    assert c.box_distance == 1.25 and c.alpha == 0.5 and c.w == 2.0
    for sigma, bound in ((0.5, 0.01), (0.2, 0.3)):
        expected = 1e-3 * sigma * 0.5 * 1.25**2 / (lz0_by_hand(c) * bound)
        assert c.kappa_for(sigma, bound) == pytest.approx(expected, rel=1e-12)
        np.testing.assert_allclose(c.lz_for(sigma, bound), expected * bounds.lz(c.lfhat, c.lv, c.lc, N), rtol=1e-12)


@pytest.mark.parametrize("nu", [1e-3, 0.25, 0.9])
def test_nu_is_the_ratio_of_the_two_sides_of_19_at_the_box_distance_and_fixes_the_quiet_radius(nu):
    """What ν means, computed by the compiled trigger itself: (19) for an error of size `bound`
    after a solve at distance D has lhs/rhs = ν, and its quiet region has the radius ν^(1/w) D."""
    c = compute(kappa_rel=nu)
    sigma, bound = 0.5, 0.02
    assert c.paper_trigger(sigma=sigma, bound=bound).quiet_radius == pytest.approx(math.sqrt(nu) * 1.25, rel=1e-12)
    trig = c.paper_trigger(sigma=sigma, bound=bound, quiet=False)
    x_s = np.array([1.25, 0.0])  # ‖x_s − r*‖ = D
    trig.check(x_s, 0.0)
    trig.solved(x_s)
    d = trig.check(x_s * 0.99, bound)
    assert d.rule == "eq19" and d.lhs / d.rhs == pytest.approx(nu, rel=1e-12)
    # negative controls: the raw κ = 1 of the old default, and a formula without σ, give other ratios
    raw = compute(kappa=1.0).paper_trigger(sigma=sigma, bound=bound, quiet=False)
    raw.check(x_s, 0.0)
    raw.solved(x_s)
    assert not d.solve and raw.check(x_s * 0.99, bound).solve  # ν < 1 tolerates the error, κ = 1 does not
    assert c.kappa_for(sigma, bound) != pytest.approx(nu * 0.5 * 1.25**2 / (lz0_by_hand(c) * bound))


def test_the_raw_kappa_is_kept_as_before():
    direct = etmpc.Constants(lf=1.2, lg=0.1, lv=10.0, lc=20.0, alpha=0.5, w=2.0, horizon=5)
    assert direct.kappa == 1.0 and direct.kappa_rel is None
    np.testing.assert_array_equal(direct.lz, bounds.lz(1.3, 10.0, 20.0, 5))
    raw = compute(kappa=1e-3)
    assert raw.kappa == 1e-3 and raw.kappa_rel is None
    np.testing.assert_allclose(raw.lz, 1e-3 * raw.lz_unscaled)
    np.testing.assert_allclose(raw.paper_trigger(0.5, 0.01).lz, raw.lz)
    assert raw.kappa_for(0.2, 123.0) == 1e-3  # a raw κ ignores σ and the bound
    rel = compute()
    # relative constants: .lz is the unscaled L_Z_j, as compute() gave before the relative κ
    np.testing.assert_array_equal(rel.lz, rel.lz_unscaled)
    assert rel.with_kappa(2e-3).kappa == 2e-3 and rel.with_kappa(2e-3).kappa_rel is None
    again = raw.with_kappa_rel(0.5)
    assert again.kappa is None and again.kappa_rel == 0.5
    resolved = rel.resolve(0.5, 0.01)
    assert resolved.kappa == rel.kappa_for(0.5, 0.01) and resolved.sources["kappa"].startswith("relative")
    assert raw.resolve(0.5, 0.01) is raw
    d = rel.to_dict()
    assert d["kappa"] is None and d["kappa_rel"] == 1e-3 and d["reference"] == tuple(REF)
    assert d["lz_unscaled"] == rel.lz_unscaled.tolist()


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True, "0.1", None])
def test_a_bad_kappa_rel_is_named(bad):
    with pytest.raises(etmpc.InvalidArgumentError, match="^kappa_rel:"):
        compute().with_kappa_rel(bad)
    if bad is not None:
        with pytest.raises(etmpc.InvalidArgumentError, match="^kappa_rel:"):
            compute(kappa_rel=bad)


def test_a_kappa_rel_of_one_or_more_warns_that_the_quiet_region_is_void():
    with pytest.warns(etmpc.errors.EtmpcWarning, match=r"^kappa_rel = 5 >= 1: the quiet region .* turns void"):
        compute().with_kappa_rel(5.0)
    with warnings.catch_warnings():  # just below: a quiet region, and no word
        warnings.simplefilter("error", etmpc.errors.EtmpcWarning)
        compute().with_kappa_rel(0.99)


def test_the_other_misuses_are_named():
    with pytest.raises(etmpc.InvalidArgumentError, match="^kappa_rel: give a raw kappa or a relative"):
        compute(kappa=1e-3, kappa_rel=0.1)
    with pytest.raises(etmpc.InvalidArgumentError, match="^kappa_rel: give a raw kappa or a relative"):
        etmpc.Constants(lf=1.0, lg=0.0, lv=1.0, lc=1.0, alpha=1.0, w=2.0, horizon=3, kappa=1.0, kappa_rel=0.1)
    with pytest.raises(etmpc.InvalidArgumentError, match="^kappa:"):
        compute(kappa="1e-3")
    # built directly without a box or a reference: no D
    direct = etmpc.Constants(lf=1.0, lg=0.0, lv=1.0, lc=1.0, alpha=1.0, w=2.0, horizon=3, kappa=None, kappa_rel=0.1)
    with pytest.raises(etmpc.InvalidArgumentError, match="^kappa_rel: a relative κ needs the box and the reference"):
        direct.paper_trigger(0.5, 0.1)
    c = compute()
    with pytest.raises(etmpc.InvalidArgumentError, match="^bound:"):
        c.measured_error_trigger(0.5)  # bound 0: no error scale
    with pytest.raises(etmpc.InvalidArgumentError, match="^sigma:"):
        c.paper_trigger(1.5, 0.1)
    edge = etmpc.Constants.compute(MODEL, Q=Q, R=R, P=np.eye(2), reference=[3.0, 0.0], horizon=N, **BOX)
    with pytest.raises(etmpc.InvalidArgumentError, match="^kappa_rel: the reference must lie inside"):
        edge.paper_trigger(0.5, 0.1)


def test_the_results_record_the_kappa_the_trigger_used():
    c = compute()
    mpc = etmpc.MPC(MODEL, horizon=N, Q=Q, R=R, P=np.eye(2), **BOX)
    ctrl = etmpc.EventTriggeredMPC(mpc, c.paper_trigger(sigma=0.5, bound=0.01), constants=c)
    res = etmpc.simulate(etmpc.LinearSystem(A, [0.006, 0.12]), ctrl, [1.0, 0.0], 5, REF)
    assert res.constants["kappa"] == pytest.approx(c.kappa_for(0.5, 0.01), rel=1e-12)
    # and the ν it came from, as the constants and the sources say (both, though Constants holds one)
    assert res.constants["kappa_rel"] == c.kappa_rel == 1e-3
    assert res.constants["sources"]["kappa"] == "relative: kappa_rel = 0.001"
    np.testing.assert_allclose(res.constants["lz"], c.lz_for(0.5, 0.01), rtol=1e-12)
    assert ctrl.constants is c  # as given


# The closed loop: the default ν, uncalibrated, against calibrate_kappa(target=0.25) on the
# example's pendulum (tuned on) and the Van der Pol oscillator (held out of the choice of ν).
CASES = [("pendulum", "standard_etmpc"), ("pendulum", "lssvr_etmpc"), ("vanderpol", "lssvr_etmpc")]


@pytest.fixture(scope="module")
def systems():
    pytest.importorskip("casadi")
    import kappa_systems

    return {"pendulum": kappa_systems.pendulum(), "vanderpol": kappa_systems.vanderpol()}


@pytest.mark.parametrize("name, kind", CASES)
def test_the_default_solves_within_twice_the_calibrated_count_and_the_old_default_does_not(systems, name, kind):
    s = systems[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", etmpc.errors.CalibrationWarning)  # the target is met
        # (what the count costs is said apart: the nominal pendulum's calibrated run costs 3.9× its
        # cheapest trial's; tests/test_calibrate_search.py tests that warning)
        warnings.filterwarnings("ignore", "calibrate_kappa: the run of κ", etmpc.errors.CalibrationWarning)
        kappa, calibrated = etmpc.calibrate_kappa(
            lambda k: s.controller(kind, kappa=k), s.plant, s.x0, s.steps, s.ref, target=0.25, full_output=True
        )
    assert abs(calibrated - 0.25 * s.steps) <= 0.2 * 0.25 * s.steps
    default = s.run(kind)
    # At most twice the calibrated count; the nominal controller also at least half of it. The
    # learned one may solve far less: the quiet lapse (design note 21) leaves its runs at rest
    # unsolved, which calibrating to a solve rate of 25 % does not (Van der Pol: 1 solve against 22).
    assert default.triggered.sum() / calibrated <= 2.0
    if kind == "standard_etmpc":
        assert default.triggered.sum() / calibrated >= 0.5
    assert default.constants["kappa"] == pytest.approx(1e-3 * s.consts.kappa_unit(0.5, s.gamma))
    # no worse than the calibrated κ's control, and the learned controller's within 2 % of the periodic MPC's
    assert default.closed_loop_cost() <= 1.02 * s.run(kind, kappa=kappa).closed_loop_cost()
    if kind == "lssvr_etmpc":
        assert default.closed_loop_cost() <= 1.02 * s.run("periodic_mpc").closed_loop_cost()
    # the negative control: κ = 1, the default before, solves at (nearly) every step
    assert s.run(kind, kappa=1.0).triggered.sum() > 2 * calibrated
