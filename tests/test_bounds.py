"""The bounds of Sections III–IV on real rollouts, and the trigger rules against numpy."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import etmpc
from etmpc import bounds

DT, V_MAX, W_MAX = 0.2, 2.0, 2.0
Q, R, P = 2 * np.eye(3), 0.5 * np.eye(2), np.eye(3)
X_MIN, X_MAX = [-10, -10, -np.pi], [10, 10, 2 * np.pi]
U_MIN, U_MAX = [-V_MAX, -W_MAX], [V_MAX, W_MAX]
REF = [5.0, 8.0, np.pi]


def random_inputs(rng, n):
    return rng.uniform(U_MIN, U_MAX, size=(n, 2))


def fit_compensator(delta, rng, n=300):
    """g(x, u) ∈ R³ fit on samples of d = f_δ − f over the boxes."""
    plant, nominal = etmpc.Unicycle(DT, delta), etmpc.Unicycle(DT)
    Z = np.column_stack([rng.uniform(-10, 10, (n, 2)), rng.uniform(-np.pi, np.pi, n), random_inputs(rng, n)])
    D = np.array([plant.f(z[:3], z[3:]) - nominal.f(z[:3], z[3:]) for z in Z])
    return etmpc.LSSVR(gamma=0.2, c=1e4).fit(Z, D)


def rollout_errors(plant, model, x0, U):
    """True states, predictions of `model` from x0 with the same inputs, and the per-step
    compensation errors ε_i = ‖x_{i+1} − model(x_i, u_i)‖ at the true states."""
    x, xh = np.array(x0, float), np.array(x0, float)
    errors, eps = [0.0], []
    for u in U:
        eps.append(np.linalg.norm(plant.f(x, u) - model(x, u)))
        x, xh = plant.f(x, u), model(xh, u)
        errors.append(np.linalg.norm(x - xh))
    return np.array(errors), np.array(eps)


@pytest.mark.parametrize("delta", [0.0, 0.1, 0.25, 0.4, 0.5])
def test_lemma1_holds_on_rollouts_with_the_learned_model(delta):
    rng = np.random.default_rng(int(delta * 100))
    plant, nominal = etmpc.Unicycle(DT, delta), etmpc.Unicycle(DT)
    g = fit_compensator(delta, rng)
    lfhat = bounds.unicycle_state_lipschitz(DT, V_MAX) + g.lipschitz_bound()

    def fhat(x, u):
        return nominal.f(x, u) + g.predict_one(np.concatenate([x, u]))

    for _ in range(10):
        x0 = rng.uniform([-8, -8, -np.pi], [8, 8, np.pi])
        e, eps_i = rollout_errors(plant, fhat, x0, random_inputs(rng, 20))
        eps = eps_i.max()
        for j in range(1, 21):
            assert e[j] <= bounds.growth(lfhat, j) * eps * (1 + 1e-9) + 1e-12
            # the sharper first line of (9)
            assert e[j] <= lfhat ** (j - 1) * e[1] + bounds.growth(lfhat, j - 1) * eps + 1e-9


@pytest.mark.parametrize("delta", [0.1, 0.4, 0.5])
def test_lemma1_is_tight_enough_to_fail_with_a_wrong_constant(delta):
    # With the nominal model (g = 0) the exact L_f and γ = max ‖d‖ bound the error. The heading
    # is unaffected by d, so the error grows like Σ γᵢ: a bound built with a constant below 1
    # must be violated, which shows the assertion above is not vacuous.
    rng = np.random.default_rng(7)
    plant, nominal = etmpc.Unicycle(DT, delta), etmpc.Unicycle(DT)
    lf = bounds.unicycle_state_lipschitz(DT, V_MAX)
    violated_with_one = False  # with L = 0.8
    for _ in range(40):
        x0 = rng.uniform([-8, -8, -np.pi], [8, 8, np.pi])
        U = np.tile([V_MAX, rng.uniform(-W_MAX, W_MAX)], (20, 1))
        e, eps_i = rollout_errors(plant, nominal.f, x0, U)
        gamma = eps_i.max()
        for j in range(1, 21):
            assert e[j] <= bounds.growth(lf, j) * gamma * (1 + 1e-9) + 1e-12
            violated_with_one |= e[j] > bounds.growth(0.8, j) * gamma * (1 + 1e-6)
    assert violated_with_one


def test_lemma2_predictions_from_nearby_states(rng):
    g = fit_compensator(0.4, rng)
    nominal = etmpc.Unicycle(DT)
    lfhat = bounds.unicycle_state_lipschitz(DT, V_MAX) + g.lipschitz_bound()

    def fhat(x, u):
        return nominal.f(x, u) + g.predict_one(np.concatenate([x, u]))

    for _ in range(10):
        x1 = rng.uniform([-8, -8, -np.pi], [8, 8, np.pi])
        x2 = x1 + rng.normal(scale=0.05, size=3)
        e0 = np.linalg.norm(x1 - x2)
        for j, u in enumerate(random_inputs(rng, 20), start=1):
            x1, x2 = fhat(x1, u), fhat(x2, u)
            assert np.linalg.norm(x1 - x2) <= lfhat**j * e0 * (1 + 1e-9)


def test_lemma2_with_the_nominal_model_uses_the_exact_constant(rng):
    nominal = etmpc.Unicycle(DT)
    lf = bounds.unicycle_state_lipschitz(DT, V_MAX)
    worst = 0.0
    for _ in range(200):
        x1 = rng.uniform([-8, -8, -np.pi], [8, 8, np.pi])
        x2 = x1 + rng.normal(scale=1e-3, size=3)
        e0 = np.linalg.norm(x1 - x2)
        u = random_inputs(rng, 1)[0]
        ratio = np.linalg.norm(nominal.f(x1, u) - nominal.f(x2, u)) / e0
        assert ratio <= lf * (1 + 1e-12)
        worst = max(worst, ratio)
    assert worst > 1.0  # a slope above 1 exists, so L = 1 would be wrong


# An unstable linear plant x⁺ = a·x + B·u + d(x) with a smooth disturbance: its exact L_f = a,
# and the compensator's sampled L_g (not the global bound, 10³× larger) make Lemmas 1 and 2
# tight, so a constant slightly too small must fail on the same rollouts.
A_LIN, B_LIN = 1.1 * np.eye(2), 0.1 * np.eye(2)


def _disturbance(x):
    return np.array([0.05 + 0.02 * np.sin(x[1]), -0.03 + 0.02 * np.cos(x[0])])


def _tight_case():
    rng = np.random.default_rng(0)
    Z = np.column_stack([rng.uniform(-3, 3, (400, 2)), rng.uniform(-1, 1, (400, 2))])
    g = etmpc.LSSVR(gamma=0.3, c=1e3).fit(Z, np.array([_disturbance(z[:2]) for z in Z]))
    lfhat = 1.1 + bounds.sampled_lipschitz(g, Z, n_states=2)

    def plant(x, u):
        return A_LIN @ x + B_LIN @ u + _disturbance(x)

    def fhat(x, u):
        return A_LIN @ x + B_LIN @ u + g.predict_one(np.concatenate([x, u]))

    return plant, fhat, lfhat, rng


def test_lemma1_with_sampled_constants_is_tight_and_fails_with_a_smaller_one():
    plant, fhat, lfhat, rng = _tight_case()
    assert lfhat < 1.2  # the global bound would give L_f̂ ≈ 25
    worst, violated = 0.0, False
    for _ in range(20):
        x0, U = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, (8, 2))
        e, eps_i = rollout_errors(SimpleNamespace(f=plant), fhat, x0, U)
        eps = eps_i.max()
        for j in range(1, 9):
            bound = bounds.growth(lfhat, j) * eps
            assert e[j] <= bound * (1 + 1e-9)
            worst = max(worst, e[j] / bound)
            violated |= e[j] > bounds.growth(0.9, j) * eps
    assert worst > 0.5, f"the bound is {1 / worst:.1f}× the worst observed error: not tight"
    assert violated


def test_lemma2_with_sampled_constants_is_tight_and_fails_with_a_smaller_one():
    _, fhat, lfhat, rng = _tight_case()
    worst, violated = 0.0, False
    for _ in range(20):
        x1 = rng.uniform(-1, 1, 2)
        x2 = x1 + rng.normal(scale=0.05, size=2)
        e0 = np.linalg.norm(x1 - x2)
        for j, u in enumerate(rng.uniform(-1, 1, (8, 2)), start=1):
            x1, x2 = fhat(x1, u), fhat(x2, u)
            gap = np.linalg.norm(x1 - x2)
            assert gap <= lfhat**j * e0 * (1 + 1e-9)
            worst = max(worst, gap / (lfhat**j * e0))
            violated |= gap > 1.05**j * e0
    assert worst > 0.7
    assert violated


def test_sampled_lf_never_exceeds_exact_and_approaches_it():
    for delta in (0.0, 0.4):
        sys = etmpc.Unicycle(DT, delta)
        exact = bounds.unicycle_state_lipschitz(DT, V_MAX, delta)
        est = [
            bounds.sampled_state_lipschitz(sys, [-1, -1, -np.pi], [1, 1, np.pi], U_MIN, U_MAX, samples=n, seed=3)
            for n in (10, 100, 3000)
        ]
        assert all(e <= exact * (1 + 1e-12) for e in est)
        assert est[0] <= est[1] <= est[2]
        assert est[2] >= 0.995 * exact
        assert bounds.sampled_state_lipschitz(
            sys, [-1, -1, -np.pi], [1, 1, np.pi], U_MIN, U_MAX, samples=10, safety=2.0, seed=3
        ) == pytest.approx(2 * est[0])


def test_finite_difference_slopes_never_exceed_exact_lf(rng):
    sys = etmpc.Unicycle(DT, 0.3)
    exact = bounds.unicycle_state_lipschitz(DT, V_MAX, 0.3)
    for _ in range(300):
        x = rng.uniform([-5, -5, -4], [5, 5, 4])
        u = random_inputs(rng, 1)[0]
        h = rng.normal(size=3) * 10 ** rng.uniform(-6, 0)
        slope = np.linalg.norm(sys.f(x + h, u) - sys.f(x, u)) / np.linalg.norm(h)
        assert slope <= exact * (1 + 1e-9)


lipschitz = st.floats(0.2, 3.0)
eps_values = st.floats(0.0, 1.0)


@given(lipschitz, lipschitz, eps_values, eps_values, st.integers(1, 25))
def test_radii_and_lz_grow_with_l_and_eps(l1, l2, e1, e2, n):
    (la, lb), (ea, eb) = sorted((l1, l2)), sorted((e1, e2))
    ra, rb = bounds.tightening_radii(la, ea, n), bounds.tightening_radii(lb, eb, n)
    assert np.all(ra <= rb * (1 + 1e-12) + 1e-300)
    assert np.all(np.diff(rb) >= -1e-15)
    za, zb = bounds.lz(la, 2.0, 3.0, n), bounds.lz(lb, 2.0, 3.0, n)
    assert np.all(za <= zb * (1 + 1e-12))


@given(st.floats(0.5, 1.5), st.integers(0, 30))
def test_growth_matches_closed_form_and_is_continuous_at_one(l, j):
    expected = j if l == 1.0 else (l**j - 1) / (l - 1)
    assert bounds.growth(l, j) == pytest.approx(expected, rel=1e-10, abs=1e-12)
    assert bounds.growth(1.0, j) == j
    assert bounds.growth(1.0 + 1e-12, j) == pytest.approx(j, rel=1e-9)


def quiet_reference(lz, lf, alpha, w, sigma, bound, norm, e, j):
    """The quiet region of docs/design.md item 16, directly: (False, "quiet", ‖x − r*‖, ρ) where
    ‖x − r*‖ ≤ ρ = (L_Z0 ε / (σ α))^(1/w) and e ≤ (L^(j+1) − 1)/(L − 1) ε, else None."""
    rho = (lz[0] * bound / (sigma * alpha)) ** (1 / w)
    explained = ((lf ** (j + 1) - 1) / (lf - 1) if lf != 1 else j + 1) * bound
    return (False, "quiet", norm, rho) if norm <= rho and e <= explained else None


def reference_paper_rule(lz, lf, alpha, w, sigma, bound, x_solve, norms, e, quiet=True):
    """(17)–(21) evaluated directly with numpy: the decisions at j = 0, 1, …"""
    N = len(lz)
    # (L^j − 1)/(L − 1) without its cancellation near L = 1 (L = 0.99999 cost (21)'s difference
    # of two growths 2e-10 of relative accuracy written naively, more than the test allows)
    G = lambda j: math.expm1(j * math.log1p(lf - 1)) / (lf - 1) if lf != 1 else j  # noqa: E731
    out = []
    for j in range(len(norms)):
        q = quiet_reference(lz, lf, alpha, w, sigma, bound, norms[j], e[j], j) if quiet else None
        if q is not None:
            out.append(q)
            continue
        if j >= N:
            out.append((True, "horizon_lapse", math.nan, math.nan))
            continue
        if j == 0:
            lhs, rhs = lz[0] * e[0], sigma * alpha * x_solve**w
            out.append((lhs > rhs, "eq19", lhs, rhs))
            continue
        l20, r20 = lz[j] * G(j) * bound, sigma * alpha * np.sum(np.asarray(norms[: j + 1]) ** w)
        l21, r21 = (lz[j] * G(j) - lz[j - 1] * G(j - 1)) * bound, sigma * alpha * norms[0] ** w
        if l20 > r20:
            out.append((True, "eq20", l20, r20))
        elif l21 > r21:
            out.append((True, "eq21", l21, r21))
        elif r20 - l20 <= r21 - l21:
            out.append((False, "eq20", l20, r20))
        else:
            out.append((False, "eq21", l21, r21))
    return out


trigger_cases = st.fixed_dictionaries(
    {
        "seed": st.integers(0, 2**31),
        "n": st.integers(1, 8),
        "lf": st.floats(0.5, 1.6),
        "sigma": st.floats(0.05, 0.95),
        "bound": st.floats(0.0, 0.3),
        "steps": st.integers(1, 12),
    }
)


@given(trigger_cases, st.booleans())
def test_paper_trigger_agrees_with_numpy(p, quiet):
    rng = np.random.default_rng(p["seed"])
    lz = np.sort(rng.uniform(0.1, 5.0, p["n"]))[::-1]
    alpha, w = rng.uniform(0.2, 2.0), rng.choice([1.0, 2.0, 1.5])
    x_solve = rng.uniform(0, 3, 3)
    xs = rng.uniform(-3, 3, (p["steps"], 3))
    es = rng.uniform(0, 0.5, p["steps"])
    trig = etmpc.PaperTrigger(list(lz), p["lf"], alpha, w, p["sigma"], p["bound"], quiet)
    assert trig.check(x_solve, 0.0).rule == "initial"
    trig.solved(x_solve)
    got = [trig.check(x, e) for x, e in zip(xs, es)]
    ref = reference_paper_rule(
        lz, p["lf"], alpha, w, p["sigma"], p["bound"], np.linalg.norm(x_solve), np.linalg.norm(xs, axis=1), es, quiet
    )
    for d, (solve, rule, lhs, rhs) in zip(got, ref):
        assert (d.solve, d.rule) == (solve, rule)
        if not math.isnan(lhs):
            assert d.lhs == pytest.approx(lhs, rel=1e-10, abs=1e-14)
            assert d.rhs == pytest.approx(rhs, rel=1e-10, abs=1e-14)


@given(trigger_cases)
def test_measured_error_trigger_agrees_with_numpy(p):
    rng = np.random.default_rng(p["seed"])
    lz = rng.uniform(0.1, 5.0, p["n"])
    alpha, w = rng.uniform(0.2, 2.0), 2.0
    xs = rng.uniform(-3, 3, (p["steps"], 3))
    es = rng.uniform(0, 0.5, p["steps"])
    trig = etmpc.MeasuredErrorTrigger(list(lz), p["lf"], alpha, w, p["sigma"], p["bound"])
    trig.solved([1.0, 0.0, 0.0])
    norms = np.linalg.norm(xs, axis=1)
    for j, (x, e) in enumerate(zip(xs, es)):
        d = trig.check(x, e)
        q = quiet_reference(lz, p["lf"], alpha, w, p["sigma"], p["bound"], norms[j], e, j)
        if q is not None:
            assert (d.solve, d.rule) == q[:2] and d.lhs == pytest.approx(q[2]) and d.rhs == pytest.approx(q[3])
            continue
        if j >= p["n"]:
            assert d.solve and d.rule == "horizon_lapse"
            continue
        lhs, rhs = lz[j] * e, p["sigma"] * alpha * np.sum(norms[: j + 1] ** w)
        assert d.rule == "measured_error" and d.j == j
        assert d.lhs == pytest.approx(lhs, rel=1e-12) and d.rhs == pytest.approx(rhs, rel=1e-12)
        assert d.solve == (lhs > rhs)


def first_fire(bound, norms, es, lz):
    # The rules as written: the quiet region grows with ε, so with it a larger ε may well delay
    # an event inside it (that is its purpose).
    trig = etmpc.PaperTrigger(list(lz), 1.1, 1.0, 2.0, 0.5, bound, quiet=False)
    trig.solved([1.0, 1.0, 1.0])
    for t, (n, e) in enumerate(zip(norms, es)):
        if trig.check([n, 0.0, 0.0], e).solve:
            return t
    raise AssertionError("the horizon lapse must fire")


@given(st.integers(0, 2**31), st.floats(0.0, 0.2), st.floats(0.0, 0.2))
def test_trigger_fires_no_later_when_eps_grows(seed, e1, e2):
    # From the same solve and the same measurements, a larger ε can only bring the event
    # forward. (Counts over a whole closed loop need not be monotone: an earlier event resets
    # the sums, which can delay the next one.)
    rng = np.random.default_rng(seed)
    norms = rng.uniform(0.0, 2.0, 12)
    es = rng.uniform(0.0, 0.3, 12)
    lz = np.linspace(3.0, 0.5, 10)
    lo, hi = sorted((e1, e2))
    assert first_fire(hi, norms, es, lz) <= first_fire(lo, norms, es, lz)


def test_periodic_trigger():
    t = etmpc.PeriodicTrigger(every=3)
    assert t.check().rule == "initial"
    t.solved()
    assert [t.check().solve for _ in range(3)] == [False, False, True]
    t1 = etmpc.PeriodicTrigger()
    t1.solved()
    assert t1.check().solve


def test_paper_trigger_lapses_after_the_horizon():
    t = etmpc.PaperTrigger([1e-9] * 4, 1.0, 1.0, 2.0, 0.5, 0.0)
    t.solved([1.0, 0, 0])
    decisions = [t.check([1.0, 0, 0], 0.0) for _ in range(5)]
    assert [d.solve for d in decisions] == [False, False, False, False, True]
    assert decisions[-1].rule == "horizon_lapse" and math.isnan(decisions[-1].lhs)


def test_constants_for_the_paper_setting():
    c = etmpc.Constants.compute(
        etmpc.Unicycle(DT), Q=Q, R=R, P=P, x_min=X_MIN, x_max=X_MAX, u_min=U_MIN, u_max=U_MAX, reference=REF, horizon=20
    )
    assert c.lf == pytest.approx((0.4 + math.sqrt(4.16)) / 2)
    assert c.lg == 0.0 and c.lfhat == c.lf
    # L_V = max over the box of ‖2(x − r)‖: the far corner (−10, −10, −π) from (5, 8, π)
    assert c.lv == pytest.approx(2 * math.sqrt(15**2 + 18**2 + (2 * np.pi) ** 2))
    assert c.alpha == 0.5 and c.w == 2.0
    assert c.lz.shape == (20,) and c.lz[-1] == pytest.approx(c.lv)
    np.testing.assert_allclose(c.lz, [c.lv * c.lf ** (19 - j) + c.lc * bounds.growth(c.lf, 19 - j) for j in range(20)])
    assert set(c.sources.values()) == {"computed"}
    scaled = etmpc.Constants.compute(
        etmpc.Unicycle(DT),
        Q=Q,
        R=R,
        P=P,
        x_min=X_MIN,
        x_max=X_MAX,
        u_min=U_MIN,
        u_max=U_MAX,
        reference=REF,
        horizon=20,
        kappa=1e-3,
        lg=0.5,
    )
    np.testing.assert_allclose(scaled.lz, 1e-3 * bounds.lz(c.lf + 0.5, c.lv, c.lc, 20))
    assert scaled.sources["lg"] == "given"
    lo, hi = c.tightened_box(3, 0.1, X_MIN, X_MAX)
    r3 = 0.1 * bounds.growth(c.lf, 3)
    np.testing.assert_allclose(lo, np.array(X_MIN) + r3)
    np.testing.assert_allclose(hi, np.array(X_MAX) - r3)
    assert c.feasibility_eps_bound(2.0, 1.0) == pytest.approx(1.0 / (c.lv * c.lf**19))


def test_cost_decrease_bounds():
    assert bounds.cost_decrease_bound_0(2.0, 0.5, 0.5, 2.0, 2.0) == pytest.approx(1.0 - 2.0)
    norms = [1.0, 2.0, 0.5]
    expected = 3.0 * bounds.growth(1.2, 2) * 0.1 - 0.5 * sum(n**2 for n in norms)
    assert bounds.cost_decrease_bound_j(3.0, 1.2, 0.1, 0.5, 2.0, norms) == pytest.approx(expected)


@pytest.mark.parametrize(
    "call, arg",
    [
        (lambda: bounds.lz(0.0, 1, 1, 5), "lfhat"),
        (lambda: bounds.lz(-1.0, 1, 1, 5), "lfhat"),
        (lambda: bounds.lz(1.1, 1, 1, 0), "horizon"),
        (lambda: bounds.tightening_radii(1.1, -0.1, 5), "eps"),
        (lambda: bounds.tightening_radii(np.nan, 0.1, 5), "lfhat"),
        (lambda: bounds.tighten_box([0, 0], [1, 1], 0.6, 4), "j"),
        (lambda: bounds.tighten_box([0, 2], [1, 1], 0.1, 0), "x_min"),
        (lambda: bounds.tighten_box([0, np.nan], [1, 1], 0.1, 0), "x_min"),
        (lambda: etmpc.PaperTrigger([1.0], 1.1, 1.0, 2.0, 1.0, 0.1), "sigma"),
        (lambda: etmpc.PaperTrigger([1.0], 1.1, 1.0, 2.0, 0.0, 0.1), "sigma"),
        (lambda: etmpc.PaperTrigger([1.0], 1.1, 1.0, 2.0, 0.5, -0.1), "bound"),
        (lambda: etmpc.PaperTrigger([], 1.1, 1.0, 2.0, 0.5, 0.1), "lz"),
        (lambda: etmpc.MeasuredErrorTrigger([1.0], 0.0, 1.0, 2.0, 0.5, 0.1), "lfhat"),
        (lambda: etmpc.PeriodicTrigger(every=0), "every"),
        (lambda: bounds.feasibility_eps_bound(1.0, 2.0, 1.0, 1.1, 5), "alpha_phi"),
        (lambda: bounds.quadratic_lipschitz(np.eye(3), [0, 0, -np.inf], [1, 1, 1], [0, 0, 0]), "x_min"),
        (lambda: bounds.unicycle_state_lipschitz(-0.2, 2.0), "dt"),
        (lambda: etmpc.Constants(lf=1.0, lg=0.0, lv=1.0, lc=1.0, alpha=1.0, w=2.0, horizon=5).lz_at(5), "j"),
        (lambda: etmpc.Constants(lf=0.0, lg=0.0, lv=1.0, lc=1.0, alpha=1.0, w=2.0, horizon=5), "lf"),
        (lambda: etmpc.Constants(lf=1.0, lg=0.0, lv=1.0, lc=1.0, alpha=1.0, w=2.0, horizon=0), "horizon"),
        (lambda: bounds.sampled_state_lipschitz(etmpc.Unicycle(), [0, 0, 0], [1, 1, np.inf], U_MIN, U_MAX), "x_min"),
        (lambda: etmpc.Unicycle(0.2).f([0.0, 0.0], [1.0, 0.0]), "x"),
        (lambda: etmpc.Unicycle(0.2).f([0.0, 0.0, np.nan], [1.0, 0.0]), "x"),
    ],
)
def test_bad_input_names_the_argument(call, arg):
    with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
        call()


def test_trigger_rejects_nan_state():
    t = etmpc.PaperTrigger([1.0], 1.1, 1.0, 2.0, 0.5, 0.1)
    with pytest.raises(etmpc.InvalidArgumentError, match="^x_err:"):
        t.solved([np.nan, 0, 0])
    with pytest.raises(etmpc.InvalidArgumentError, match="^e:"):
        t.check([0, 0, 0], -1.0)


def test_unicycle_jacobians_match_finite_differences(rng):
    sys = etmpc.Unicycle(DT, 0.4)
    for _ in range(20):
        x, u = rng.normal(size=3), rng.normal(size=2)
        A, B = sys.jacobians(x, u)
        h = 1e-6
        Afd = np.column_stack([(sys.f(x + h * e, u) - sys.f(x - h * e, u)) / (2 * h) for e in np.eye(3)])
        Bfd = np.column_stack([(sys.f(x, u + h * e) - sys.f(x, u - h * e)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(A, Afd, atol=1e-8)
        np.testing.assert_allclose(B, Bfd, atol=1e-8)
    lin = etmpc.LinearSystem(np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [0.1]]))
    np.testing.assert_allclose(lin.f([1.0, 2.0], [3.0]), [1.2, 2.3])


def test_a_jacobian_with_nan_inside_the_box_is_named_not_a_linalg_error():
    class Singular:
        nx, nu = 1, 1

        def f(self, x, u):
            return np.sqrt(np.abs(x)) + u

        def jacobians(self, x, u):
            return np.array([[0.5 / np.sqrt(x[0]) if x[0] > 0 else np.nan]]), np.array([[1.0]])

    with pytest.raises(etmpc.InvalidArgumentError, match=r"system: jacobians\(x, u\) returned NaN .* at x = \[-"):
        etmpc.bounds.sampled_state_lipschitz(Singular(), [-1], [1], [-1], [1], samples=50)
    assert etmpc.bounds.sampled_state_lipschitz(Singular(), [0.25], [1], [-1], [1], samples=50) <= 1.0
