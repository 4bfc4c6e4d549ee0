"""The triggers' quiet region near r* (docs/design.md, item 16) in the closed loop: an inverted
pendulum whose plant is 30 % heavier with friction, held by the learned event-triggered MPC."""

import numpy as np
import pytest

import etmpc

ca = pytest.importorskip("casadi")

DT, N = 0.05, 20
X_BOX = ([-0.4, -3.0], [0.4, 3.0])  # where the constants are computed
STEPS = 120


def pendulum(mass, friction):
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    length = 0.5
    xdot = ca.vertcat(
        x[1], 9.81 / length * ca.sin(x[0]) - friction * x[1] / (mass * length**2) + u[0] / (mass * length**2)
    )
    return etmpc.CasadiSystem.from_ode(x, u, xdot, dt=DT, method="rk4")


@pytest.fixture(scope="module")
def setting():
    model, plant = pendulum(1.0, 0.0), pendulum(1.3, 0.2)
    Q, R, P = np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([50.0, 5.0])
    mpc = etmpc.MPC(model, horizon=N, Q=Q, R=R, P=P, u_min=[-3], u_max=[3], x_min=[-1, -6], x_max=[1, 6], max_iter=30)
    rng = np.random.default_rng(0)
    Z = rng.uniform([*X_BOX[0], -3], [*X_BOX[1], 3], size=(300, 3))
    D = np.array([plant.f(z[:2], z[2:]) - model.f(z[:2], z[2:]) for z in Z])
    g = etmpc.OnlineLSSVR(window=300, gamma=0.5, c=1e4, input_scale=[0.4, 3.0, 3.0])
    g.extend(Z, D)
    consts = etmpc.Constants.compute(
        model, Q=Q, R=R, P=P, x_min=X_BOX[0], x_max=X_BOX[1], u_min=[-3], u_max=[3], reference=[0, 0],
        horizon=N, compensator=g, lg="sampled", lg_samples=Z,
    )  # fmt: skip
    gamma = float(np.max(np.linalg.norm(D, axis=1)))

    def run(kappa, quiet=True, learn=True, **options):
        c = consts.with_kappa(kappa)
        learner = dict(learner=etmpc.OnlineLSSVR(window=300, gamma=0.5, c=1e4, input_scale=[0.4, 3.0, 3.0]))
        ctrl = etmpc.EventTriggeredMPC(
            mpc, c.paper_trigger(sigma=0.5, bound=gamma, quiet=quiet), constants=c,
            **{"safety_threshold": "linear", **options}, **(dict(learner | {"pretrain": (Z, D)}) if learn else {}),
        )  # fmt: skip
        return etmpc.simulate(plant, ctrl, [0.25, 0.0], STEPS, [0, 0]), c

    return run


def test_at_rest_the_learned_controller_stops_solving_and_the_rules_as_written_do_not(setting):
    quiet, c = setting(1e-6)
    written, _ = setting(1e-6, quiet=False)
    # the negative control: the rules as written solve at (nearly) every step at rest
    assert written.triggered[-30:].sum() >= 25
    assert quiet.triggered[-30:].sum() == 0
    assert quiet.triggered.sum() <= written.triggered.sum() / 10
    # the same control quality, and the plant stays where the constants hold
    assert quiet.closed_loop_cost() == pytest.approx(written.closed_loop_cost(), rel=0.02)
    assert np.all(np.abs(quiet.states[:, 0]) <= X_BOX[1][0])


def steps_since_solve(res) -> np.ndarray:
    """j of each step's decision: the steps since the last solve, minus one (-1 at a solve's own
    step is never checked: the first step solves)."""
    j, last = np.zeros(len(res.triggered), dtype=int), 0
    for k, solved in enumerate(res.triggered):
        j[k] = k - last - 1
        if solved:
            last = k
    return j


def lqr_unsaturated_radius(model, Q, R, u_bound):
    """The default h's terminal radius by scipy's DARE: the ball where |K x| ≤ u_bound."""
    from scipy.linalg import solve_discrete_are

    A, B = (np.atleast_2d(np.asarray(M, float)) for M in model.jacobians(np.zeros(2), np.zeros(1)))
    B = B.reshape(2, 1)
    P = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return u_bound / np.linalg.norm(K[0])


def test_every_quiet_step_lies_in_the_ball_the_analysis_gives(setting):
    """ρ recomputed from the constants and the bound in force at each step (independently of the
    trigger): each quiet step has ‖x − r*‖ ≤ ρ, or at a lapse (j ≥ N) ≤ min(ρ growth(N)^(1/w),
    D, r_h) with r_h the LQR's unsaturated ball (design note 21); no step outside is quiet."""
    res, c = setting(1e-9)
    rules = np.array(res.trigger_rules)
    assert (rules == "quiet").sum() >= 30
    rho = (c.lz[0] * res.eps / (0.5 * c.alpha)) ** (1 / c.w)
    growth = (c.lfhat**N - 1) / (c.lfhat - 1)
    r_h = lqr_unsaturated_radius(pendulum(1.0, 0.0), np.diag([10.0, 1.0]), np.array([[0.1]]), 3.0)
    lapse = np.maximum(rho, np.minimum(np.minimum(rho * growth ** (1 / c.w), 0.4), r_h))
    radius = np.where(steps_since_solve(res) >= N, lapse, rho)
    norms = np.linalg.norm(res.states[:-1], axis=1)
    quiet = rules == "quiet"
    np.testing.assert_allclose(res.trigger_sides[quiet, 0], norms[quiet], rtol=1e-12)
    np.testing.assert_allclose(res.trigger_sides[quiet, 1], radius[quiet], rtol=1e-9)
    assert np.all(norms[quiet] <= radius[quiet])
    # outside it, no step is quiet
    assert not np.any(quiet & (norms > radius))


def test_at_rest_a_spent_plan_goes_on_with_h_and_without_a_terminal_radius_it_lapses():
    """The example's pendulum under default settings (relative κ, safety on): once settled, no
    solve in its last 30 steps, the lapses quiet within the lapse radius; the negative control,
    terminal_radius=0, re-solves at the lapses (design note 21)."""
    import kappa_systems

    s = kappa_systems.pendulum(steps=80)
    with_h = s.run("lssvr_etmpc")
    without = s.run("lssvr_etmpc", terminal_radius=0.0)
    j = steps_since_solve(with_h)
    assert with_h.triggered[-30:].sum() == 0
    lapsed = j >= N
    assert np.any(lapsed[-30:]), "the last 30 steps include a spent plan"
    assert all(r == "quiet" for r in np.array(with_h.trigger_rules)[lapsed])
    assert "horizon_lapse" in without.trigger_rules[-30:]
    # the same control quality (h near r* is what the re-solve would apply)
    assert with_h.closed_loop_cost() == pytest.approx(without.closed_loop_cost(), rel=0.01)
    # each quiet lapse's radius, recomputed: min(ρ growth(N)^(1/w), D = 0.4, r_h), at least ρ
    k = with_h.constants
    rho = (k["lz"][0] * with_h.eps / (kappa_systems.SIGMA * k["alpha"])) ** (1 / k["w"])
    growth = (k["lfhat"] ** np.arange(N + 2) - 1) / (k["lfhat"] - 1)
    r_h = lqr_unsaturated_radius(s.model, np.diag([10.0, 1.0]), np.array([[0.1]]), 3.0)
    radius = np.maximum(rho, np.minimum(np.minimum(rho * growth[N] ** (1 / k["w"]), 0.4), r_h))
    quiet_lapse = lapsed & (np.linalg.norm(with_h.states[:-1], axis=1) > rho)
    assert quiet_lapse.sum() >= 2, "lapses quiet outside ρ, where the rule as before forced them"
    np.testing.assert_allclose(with_h.trigger_sides[quiet_lapse, 1], radius[quiet_lapse], rtol=1e-9)
    # after the lapse the error is measured against f̂ run on with h: within Lemma 1's growth
    assert np.all(with_h.prediction_errors[lapsed] <= growth[np.minimum(j, N) + 1][lapsed] * with_h.eps[lapsed])


def test_a_quiet_region_wider_than_the_constants_box_is_void_and_the_nominal_controller_holds(setting):
    """With γ (the nominal model's bound) ρ passes the box's half-width: the guarantee is void,
    the rules decide, and the pendulum is held as without the quiet region."""
    quiet, _ = setting(1e-3, learn=False)
    written, _ = setting(1e-3, quiet=False, learn=False)
    assert "quiet" not in quiet.trigger_rules
    np.testing.assert_array_equal(quiet.triggered, written.triggered)
    assert np.abs(quiet.states[-1]).max() < 1e-3


def test_the_plot_shades_exactly_the_quiet_steps(setting):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res, _ = setting(1e-9)
    fig, ax = plt.subplots()
    etmpc.plot.triggers(ax, res)
    (band,) = [c for c in ax.collections if c.get_label().startswith("quiet region")]
    quiet = np.array(res.trigger_rules) == "quiet"
    assert band.get_label() == f"quiet region ({quiet.sum()} steps)"
    # the shaded polygons cover the quiet steps' times and no solve's
    covered = np.zeros(len(quiet), dtype=bool)
    for path in band.get_paths():
        xs = path.vertices[:, 0]
        covered |= (res.time[: len(quiet)] >= xs.min()) & (res.time[: len(quiet)] <= xs.max())
    assert np.all(covered[quiet]) and not np.any(covered & res.triggered & ~quiet)
    plt.close(fig)


@pytest.mark.parametrize("kappa", [1e-9, 1e-8])
def test_under_default_safety_settings_the_nominal_controller_keeps_the_pendulum_up(setting, kappa):
    """With a tiny κ the paper's rules let a stale plan run; the default safety threshold
    ("margin": away from r* the measured one-step errors since the solve, summed, and the
    box's one-step margin) fires at the onset of the divergence. The negative control: the
    linear threshold j·γ lets the pendulum fall (to 3.6 rad)."""
    safe, _ = setting(kappa, learn=False, safety_threshold="auto")
    fallen, _ = setting(kappa, learn=False, safety_threshold="linear")
    assert np.abs(fallen.states[:, 0]).max() > 3
    # held inside the box the constants hold on (an offset or a small oscillation remains: the
    # nominal model is 30 % light and the plan runs between solves)
    assert np.all(np.abs(safe.states[:, 0]) <= X_BOX[1][0]) and abs(safe.states[-1, 0]) < 0.2
    assert "left_box" not in safe.trigger_rules and safe.triggered.sum() < STEPS / 2
