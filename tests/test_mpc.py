"""The linearised MPC against CasADi + IPOPT, a Riccati recursion, and numpy rollouts."""

import numpy as np
import pytest

import etmpc
from etmpc.experiments import paper

# the paper's set-up (etmpc.experiments.paper owns it): N = 20, T = 0.2, Q = 2I, R = 0.5I, P = I
SETUP = paper.Setting().mpc_options()
N, T = SETUP["horizon"], paper.Setting().dt
Q, R, P = SETUP["Q"], SETUP["R"], SETUP["P"]
REF = np.array([5.0, 8.0, np.pi])
BOXES = {k: SETUP[k] for k in ("u_min", "u_max", "x_min", "x_max")}


def paper_mpc(**kw):
    return paper.mpc(**kw)


def rollout(x0, U, delta=0.0):
    xs = [np.array(x0, float)]
    for u in U:
        x = xs[-1]
        xs.append(x + T * np.array([(1 + delta) * u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]]))
    return np.array(xs)


def cost(X, U):
    e = X - REF
    return float(sum(e[i] @ Q @ e[i] + U[i] @ R @ U[i] for i in range(N)) + e[N] @ P @ e[N])


def ipopt(x0, U0, terminal_alpha=None):
    ca = pytest.importorskip("casadi")
    opti = ca.Opti()
    U, X = opti.variable(2, N), opti.variable(3, N + 1)
    opti.subject_to(X[:, 0] == x0)
    J = 0
    for i in range(N):
        x, u = X[:, i], U[:, i]
        opti.subject_to(
            X[:, i + 1] == ca.vertcat(x[0] + T * u[0] * ca.cos(x[2]), x[1] + T * u[0] * ca.sin(x[2]), x[2] + T * u[1])
        )
        J += ca.mtimes([(x - REF).T, Q, (x - REF)]) + ca.mtimes([u.T, R, u])
        opti.subject_to(opti.bounded(-2, u, 2))
        opti.subject_to(opti.bounded(-10, X[0:2, i + 1], 10))
    J += ca.mtimes([(X[:, N] - REF).T, P, (X[:, N] - REF)])
    if terminal_alpha is not None:
        opti.subject_to(ca.mtimes([(X[:, N] - REF).T, P, (X[:, N] - REF)]) <= terminal_alpha)
    opti.minimize(J)
    opti.set_initial(U, U0.T)
    opti.set_initial(X, rollout(x0, U0).T)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-10, "sb": "yes"})
    sol = opti.solve()
    return float(sol.value(J)), np.atleast_2d(sol.value(U)).T


STARTS = [[0, 0, 0], [4, 7, 3], [9, -9, 1.5], [5, 8, np.pi + 0.1], [1, 1, 0.5], [-8, 8, -2]]


def test_converged_sqp_ends_at_local_minima_mostly_ipopts():
    # Each converged plan is a local minimum (IPOPT started from it stays at its cost), and from
    # all but one of these cold starts it is the one IPOPT reaches from the same cold start:
    # from (−8, 8, −2) the SQP's path ends in another minimum of this non-convex problem (the
    # fixed-point test below shows IPOPT's is one of the SQP's too).
    at_ipopt = 0
    for x0 in STARTS:
        sol = paper_mpc().solve(x0, REF)
        assert sol.status == "converged", x0
        J_local, _ = ipopt(x0, sol.inputs)
        assert abs(sol.cost - J_local) <= 1e-6 * J_local, x0
        J_ipopt, _ = ipopt(x0, np.zeros((N, 2)))
        at_ipopt += abs(sol.cost - J_ipopt) <= 1e-6 * J_ipopt
    assert at_ipopt >= len(STARTS) - 1


@pytest.mark.parametrize("x0", [[0, 0, 0], [-5, 2, -1], [-8, 8, -2], [9, -9, 1.5]])
def test_ipopt_optimum_is_a_fixed_point_of_the_sqp(x0):
    # From (−5, 2, −1) with a zero guess the SQP reaches a different (worse) local minimum of
    # this non-convex problem than IPOPT; started at IPOPT's optimum it stays there, so both
    # points satisfy the SQP's optimality conditions.
    J_ipopt, U_ipopt = ipopt(x0, np.zeros((N, 2)))
    sol = paper_mpc().solve(x0, REF, warm_start=np.clip(U_ipopt, -2, 2))
    assert sol.status == "converged"
    assert abs(sol.cost - J_ipopt) <= 1e-6 * J_ipopt
    np.testing.assert_allclose(sol.inputs, U_ipopt, atol=1e-4)


@pytest.mark.parametrize("x0, max_iterations", [([4, 7, 3], 8), ([0, 0, 0], 6)])
def test_sqp_converges_quadratically_near_a_solution(x0, max_iterations):
    # Started 1e-2 away from IPOPT's optimum, the SQP reaches tol 1e-8 in a few steps (measured:
    # 6 and 4; the first QP has no multipliers yet and is Gauss–Newton). With each stage block
    # convexified on its own, the unicycle's indefinite (θ, v) blocks make the tail linear: 18
    # from (4, 7, 3). From the origin inputs sit at their bounds, and without pinning them in the
    # convexification the exact QP is never available: 11.
    J_ipopt, U_ipopt = ipopt(x0, np.zeros((N, 2)))
    rng = np.random.default_rng(1)
    guess = np.clip(U_ipopt + 1e-2 * rng.standard_normal(U_ipopt.shape), -2, 2)
    sol = paper_mpc().solve(x0, REF, warm_start=guess)
    assert sol.status == "converged"
    assert sol.iterations <= max_iterations
    assert abs(sol.cost - J_ipopt) <= 2e-8 * J_ipopt
    np.testing.assert_allclose(sol.inputs, U_ipopt, atol=1e-5)


def test_the_warm_started_paper_loop_needs_two_qps_per_step_and_plans_to_tol():
    # The paper's loop solved at every step (plant δ = 0.4), each solve warm-started from the
    # shifted plan with its multipliers. The stopping certificate ends a solve where the next
    # QP's step (a Riccati sweep) is below tol: without it the third QP of most steps only
    # confirmed the second (median 3). Every plan stays within tol of a tol = 1e-13 solve from
    # the same guess, so the certificate does not stop early.
    plant, mpc, exact = etmpc.Unicycle(dt=T, delta=0.4), paper_mpc(), paper_mpc(tol=1e-13)
    x = np.zeros(3)
    sol = mpc.solve(x, REF)
    qps, errors = [], []
    for _ in range(59):
        x = plant.f(x, sol.inputs[0])
        guess = sol.shifted()
        sol = mpc.solve(x, REF, warm_start=guess)
        ref = exact.solve(x, REF, warm_start=guess)
        assert sol.status == "converged"
        qps.append(sol.iterations)
        scale = 1 + max(np.abs(ref.inputs).max(), np.abs(ref.states).max())
        errors.append(np.abs(sol.inputs - ref.inputs).max() / scale)
    assert np.median(qps) <= 2 and max(qps) <= 4, np.bincount(qps)
    assert max(errors) <= 2e-8, max(errors)


def test_a_solve_does_not_depend_on_what_the_mpc_solved_before():
    # One Clarabel solver is kept and updated between QPs; nothing of an earlier problem (such
    # as a data scaling computed at setup) may leak into a later one.
    used = paper_mpc()
    used.solve([0, 0, 0], REF)
    used.solve([-8, 8, -2], REF)
    a = used.solve([4, 7, 3], REF)
    b = paper_mpc().solve([4, 7, 3], REF)
    assert (a.iterations, a.qp_iterations) == (b.iterations, b.qp_iterations)
    np.testing.assert_array_equal(a.inputs, b.inputs)


def test_plan_is_a_rollout_of_the_prediction_model_and_the_cost_is_j():
    sol = paper_mpc().solve([0, 0, 0], REF)
    np.testing.assert_allclose(sol.states, rollout([0, 0, 0], sol.inputs), rtol=0, atol=1e-12)
    assert sol.cost == pytest.approx(cost(sol.states, sol.inputs), rel=1e-12)
    assert np.all(np.abs(sol.inputs) <= 2 + 1e-8)
    assert sol.iterations >= 2 and sol.qp_time <= sol.solve_time


def test_with_compensator_the_prediction_model_is_exactly_f_plus_g():
    rng = np.random.default_rng(0)
    Z = np.column_stack([rng.uniform(-10, 10, (300, 2)), rng.uniform(-np.pi, np.pi, 300), rng.uniform(-2, 2, (300, 2))])
    D = np.column_stack([0.4 * T * Z[:, 3] * np.cos(Z[:, 2]), np.zeros(300), np.zeros(300)])
    g = etmpc.LSSVR(gamma=0.2, c=1e4).fit(Z, D)
    mpc = paper_mpc(compensator=g)
    sol = mpc.solve([0, 0, 0], REF)
    assert sol.success
    xs = [np.zeros(3)]
    for u in sol.inputs:
        x = xs[-1]
        xs.append(etmpc.Unicycle(dt=T).f(x, u) + g.predict(np.concatenate([x, u])[None, :])[0])
    np.testing.assert_allclose(sol.states, np.array(xs), rtol=0, atol=1e-12)
    np.testing.assert_allclose(mpc.predict([0, 0, 0], sol.inputs), sol.states, atol=1e-12)
    # learning the x-velocity gain makes the plan of f + g track the perturbed plant better
    nominal = paper_mpc().solve([0, 0, 0], REF)
    plant_err = lambda s: np.abs(rollout([0, 0, 0], s.inputs, delta=0.4) - s.states).max()  # noqa: E731
    assert plant_err(sol) < 0.2 * plant_err(nominal)


def test_linear_system_with_inactive_constraints_is_finite_horizon_lqr():
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    Qs, Rs, Ps = np.diag([1.0, 0.5]), np.array([[0.1]]), np.diag([2.0, 1.0])
    n = 15
    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=n, Q=Qs, R=Rs, P=Ps, u_min=[-100], u_max=[100])
    x0 = np.array([1.0, -0.5])
    sol = mpc.solve(x0, np.zeros(2))
    # backward Riccati recursion
    S, K = Ps, []
    for _ in range(n):
        Kt = np.linalg.solve(Rs + B.T @ S @ B, B.T @ S @ A)
        S = Qs + A.T @ S @ (A - B @ Kt)
        K.append(Kt)
    K = K[::-1]
    x, U = x0, []
    for Kt in K:
        U.append(-Kt @ x)
        x = A @ x + B @ U[-1]
    np.testing.assert_allclose(sol.inputs, np.array(U), atol=1e-7)
    # the optimal cost is the Riccati value function x0ᵀ S₀ x0
    assert sol.cost == pytest.approx(float(x0 @ S @ x0), rel=1e-8)
    assert sol.status == "converged"


class PyUnicycle:
    """The unicycle written in Python."""

    def f(self, x, u):
        return x + T * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])

    def jacobians(self, x, u):
        A = np.eye(3)
        A[0, 2], A[1, 2] = -T * u[0] * np.sin(x[2]), T * u[0] * np.cos(x[2])
        B = np.array([[T * np.cos(x[2]), 0], [T * np.sin(x[2]), 0], [0, T]])
        return A, B


def test_python_system_gives_a_stationary_point_of_the_same_problem():
    builtin = paper_mpc().solve([4, 7, 3], REF)
    py = etmpc.MPC(PyUnicycle(), horizon=N, Q=Q, R=R, P=P, **BOXES).solve([4, 7, 3], REF)
    assert py.success
    # Without second derivatives the Python system runs Gauss–Newton: same optimum.
    assert py.cost == pytest.approx(builtin.cost, rel=1e-6)
    np.testing.assert_allclose(py.inputs, builtin.inputs, atol=1e-3)


def test_rti_takes_one_qp_and_is_stationary_at_the_optimum():
    mpc = paper_mpc()
    sqp = mpc.solve([4, 7, 3], REF)
    rti = mpc.solve([4, 7, 3], REF, warm_start=sqp.inputs, mode="rti")
    assert rti.iterations == 1 and rti.status == "rti"
    # the SQP stops once the predicted decrease is below tol·J, so one more QP barely moves
    np.testing.assert_allclose(rti.inputs, sqp.inputs, atol=1e-3)
    assert rti.cost == pytest.approx(sqp.cost, rel=1e-7)
    cold = mpc.solve([4, 7, 3], REF, mode="rti")
    assert cold.iterations == 1 and cold.cost > sqp.cost


def test_tightening_and_terminal_set_are_enforced():
    mpc = paper_mpc(x_min=[-1, -1, -np.inf], x_max=[6, 9, np.inf], terminal_alpha=0.5)
    radii = np.linspace(0, 0.9, N + 1)
    sol = mpc.solve([2, 3, 1.5], REF, tightening=radii)
    assert sol.success, sol.status
    X = sol.states
    for j in range(1, N + 1):
        assert np.all(X[j, :2] >= np.array([-1, -1]) + radii[j] - 1e-5)
        assert np.all(X[j, :2] <= np.array([6, 9]) - radii[j] + 1e-5)
    e = X[-1] - REF
    assert e @ P @ e <= 0.5 + 1e-5
    with pytest.raises(etmpc.InvalidArgumentError, match="^tightening:.*empty"):
        mpc.solve([0, 0, 0], REF, tightening=np.full(N + 1, 4.0))


@pytest.mark.parametrize("x0, alpha", [([4, 7, 3], 0.5), ([1, 1, 1], 2.0), ([2, 3, 1.5], 0.5)])
def test_cold_start_with_a_terminal_set_reaches_the_ipopt_cost(x0, alpha):
    # At u = 0 the linearised unicycle cannot turn its position, so the first QP with a hard
    # terminal cone is infeasible; the elastic cone lets the SQP get there.
    sol = paper_mpc(terminal_alpha=alpha).solve(x0, REF)
    J_ipopt, _ = ipopt(x0, np.zeros((N, 2)), terminal_alpha=alpha)
    assert sol.status == "converged", sol.status
    assert abs(sol.cost - J_ipopt) <= 1e-6 * J_ipopt
    e = sol.states[-1] - REF
    assert e @ P @ e <= alpha * (1 + 1e-6)


def test_a_terminal_set_that_never_binds_changes_nothing():
    # The elastic cone's price follows the multipliers; a fixed large price made Clarabel's
    # relative tolerances loose for everything else (69 instead of 16 SQP iterations here).
    free = paper_mpc().solve([2, 3, 1.5], REF)
    loose = paper_mpc(terminal_alpha=1e4).solve([2, 3, 1.5], REF)
    assert loose.status == "converged"
    assert loose.iterations <= free.iterations + 2
    assert abs(loose.cost - free.cost) <= 1e-8 * free.cost


def test_an_unreachable_terminal_set_is_reported():
    # From the origin the goal is 9.43 m away and 20 steps at |v| <= 2 cover 8 m.
    mpc = paper_mpc(terminal_alpha=0.5)
    sol = mpc.solve([0, 0, 0], REF, raise_on_failure=False)
    assert not sol.success and sol.status == etmpc.Status.TERMINAL_SET_NOT_REACHED
    assert sol.constraint_violation > 0 and "terminal set" in sol.message
    e = sol.states[-1] - REF
    assert e @ P @ e > 0.5
    np.testing.assert_allclose(sol.states, rollout([0, 0, 0], sol.inputs), atol=1e-12)
    assert np.all(np.abs(sol.inputs) <= 2)
    with pytest.raises(etmpc.SolveError, match="terminal_set_not_reached"):
        mpc.solve([0, 0, 0], REF, raise_on_failure=True)
    assert mpc.solve([4, 7, 3], REF).success


def test_infeasible_problem_reports_raises_on_request_and_stays_usable():
    mpc = etmpc.MPC(etmpc.Unicycle(dt=T), horizon=3, Q=Q, R=R, P=P, **BOXES)
    bad = mpc.solve([15, 0, 0], REF)
    assert not bad.success and bad.status == etmpc.Status.STATE_BOX_VIOLATED and "state boxes" in bad.message
    assert np.all(np.isfinite(bad.inputs)) and np.all(np.abs(bad.inputs) <= 2)
    with pytest.raises(etmpc.SolveError):
        mpc.solve([15, 0, 0], REF, raise_on_failure=True)
    assert isinstance(etmpc.SolveError("x"), RuntimeError)
    assert mpc.solve([0, 0, 0], REF).success


def test_shifted_is_the_control_law_13():
    sol = paper_mpc().solve([0, 0, 0], REF)
    h = lambda x: np.array([0.5, -0.1])  # noqa: E731
    ws = sol.shifted(h)
    np.testing.assert_array_equal(ws.inputs[:-1], sol.inputs[1:])
    np.testing.assert_array_equal(ws.inputs[-1], [0.5, -0.1])
    np.testing.assert_array_equal(ws.states[:-1], sol.states[1:])
    np.testing.assert_array_equal(ws.multipliers[:-1], sol.multipliers[1:])
    np.testing.assert_array_equal(sol.shifted(steps=3).inputs[-3:], np.tile(sol.inputs[-1], (3, 1)))
    assert sol.shifted().inputs.shape == (N, 2) and sol.shifted(steps=3).states.shape == (N + 1, 3)


@pytest.mark.parametrize(
    "kwargs, arg",
    [
        ({"Q": np.ones((2, 3))}, "Q"),
        ({"Q": -np.eye(3)}, "Q"),
        ({"R": np.zeros((2, 2))}, "R"),
        ({"P": np.eye(2)}, "P"),
        ({"P": np.array([[1, 2, 0], [0, 1, 0], [0, 0, 1.0]])}, "P"),
        ({"u_min": [3, -2]}, "u_min"),
        ({"u_min": [-2]}, "u_min"),
        ({"x_max": [10, np.nan, 1]}, "x_max"),
        ({"horizon": 0}, "horizon"),
        ({"mode": "fast"}, "mode"),
        ({"tol": -1.0}, "tol"),
        ({"compensator": "nope"}, "compensator"),
    ],
)
def test_bad_set_up_names_the_argument(kwargs, arg):
    with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
        etmpc.MPC(etmpc.Unicycle(dt=T), **{**SETUP, **kwargs})


def test_bad_solve_input_names_the_argument():
    mpc = paper_mpc()
    for call, arg in [
        (lambda: mpc.solve([0, 0], REF), "x0"),
        (lambda: mpc.solve([0, np.nan, 0], REF), "x0"),
        (lambda: mpc.solve([0, 0, 0], [1, 2]), "reference"),
        (lambda: mpc.solve([0, 0, 0], REF, warm_start=np.zeros((N, 3))), "warm_start"),
        (lambda: mpc.solve([0, 0, 0], REF, tightening=np.zeros(N)), "tightening"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
            call()
    assert mpc.solve([0, 0, 0], REF).success


def test_compensator_with_wrong_dimensions_is_rejected():
    g = etmpc.LSSVR().fit(np.random.default_rng(0).normal(size=(20, 3)), np.zeros((20, 3)))
    with pytest.raises(etmpc.InvalidArgumentError, match="^compensator:"):
        paper_mpc(compensator=g).solve([0, 0, 0], REF)


# --- always-feasible QPs: softened state boxes ----------------------------------------------------


def pendulum():
    """An inverted pendulum (θ = 0 upright, unstable) from its ODE, |θ| ≤ 0.5, |u| ≤ 2."""
    ca = pytest.importorskip("casadi")
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    system = etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(x[1], 19.62 * ca.sin(x[0]) - 0.1 * x[1] + 4 * u[0]), dt=0.05)
    setup = dict(
        horizon=30,
        Q=np.diag([10.0, 1.0]),
        R=np.array([[0.1]]),
        P=np.diag([100.0, 10.0]),
        u_min=[-2],
        u_max=[2],
        x_min=[-0.5, -5],
        x_max=[0.5, 5],
    )
    return system, setup


def test_an_unstable_plant_with_a_state_box_solves_from_a_falling_guess_like_ipopt():
    # The guess is zero inputs and their rollout: the pendulum falls through the box, and the
    # first linearised QP with the hard box is infeasible (it was qp_failed: PrimalInfeasible).
    from fixtures import Peer

    system, s = pendulum()
    mpc = etmpc.MPC(system, **s)
    ipopt = Peer(
        "ipopt", system._f, 2, 1, 30, s["Q"], s["R"], s["P"], s["u_min"], s["u_max"], s["x_min"], s["x_max"], tol=1e-10
    )
    for th in (0.1, 0.2, 0.3, 0.4):
        U0 = np.zeros((30, 1))
        X0 = system.rollout([th, 0.0], U0)
        assert np.abs(X0[:, 0]).max() > 0.5
        sol = mpc.solve([th, 0.0], [0, 0], warm_start=U0)
        J, _, U, ok = ipopt.solve([th, 0.0], X0, U0, [0, 0])
        assert ok and sol.status == etmpc.Status.CONVERGED, (th, sol.status, sol.message)
        assert sol.constraint_violation <= 1e-9
        # the exact penalty: the soft problem's solution is the hard one's
        assert abs(sol.cost - J) <= 1e-6 * J, (th, sol.cost, J)


def test_soft_and_hard_boxes_give_the_same_solution_where_the_hard_qp_is_feasible():
    # From a cold start the hard QPs are feasible; from the falling guess the SQP switches to
    # softened boxes. Both must end at the same optimum.
    system, s = pendulum()
    hard = etmpc.MPC(system, **s).solve([0.3, 0.0], [0, 0])
    soft = etmpc.MPC(system, **s).solve([0.3, 0.0], [0, 0], warm_start=np.zeros((30, 1)))
    assert hard.status == soft.status == "converged"
    np.testing.assert_allclose(soft.inputs, hard.inputs, atol=1e-6)


def test_loose_finite_bounds_behave_like_infinite_ones():
    mpc = paper_mpc(u_min=[-1e8, -1e8], u_max=[1e8, 1e8], x_min=[-1e9] * 3, x_max=[1e9] * 3)
    free = paper_mpc(u_min=None, u_max=None, x_min=None, x_max=None)
    a, b = mpc.solve([0, 0, 0], REF), free.solve([0, 0, 0], REF)
    assert a.status == b.status == "converged"
    assert a.cost == pytest.approx(b.cost, rel=1e-9)


def test_qps_without_the_state_boxes_are_used_only_where_their_plan_keeps_the_boxes():
    # A box the optimum presses against (x ≤ 2.5 with the reference at x = 5): the QPs without the
    # state bounds, tried first from a start well inside, give plans that leave it, so the SQP
    # must fall back to the boxed QPs and end at IPOPT's optimum of the boxed problem. Where the
    # boxes stay inactive the solve is that of the same problem without them.
    ca = pytest.importorskip("casadi")
    from fixtures import Peer

    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    f = ca.Function("f", [x, u], [x + T * ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])])
    tight = dict(x_min=[-10, -10, -np.inf], x_max=[2.5, 10, np.inf])
    peer = Peer("ipopt", f, 3, 2, N, Q, R, P, [-2, -2], [2, 2], tight["x_min"], tight["x_max"], tol=1e-10)
    mpc = paper_mpc(**tight)
    for x0 in ([0.0, 0.0, 0.0], [1.0, -3.0, 0.5], [0.0, 5.0, 1.0]):
        sol = mpc.solve(x0, REF)
        J, _, _, ok = peer.solve(np.array(x0), np.tile(x0, (N + 1, 1)), np.zeros((N, 2)), REF)
        assert ok and sol.status == "converged"
        assert 2.5 - 1e-3 < sol.states[:, 0].max() <= 2.5 + 1e-7  # active
        assert sol.cost == pytest.approx(J, rel=1e-7)
    boxed, free = paper_mpc().solve([1, 1, 1], REF), paper_mpc(x_min=None, x_max=None).solve([1, 1, 1], REF)
    assert np.abs(boxed.states[:, :2]).max() < 10
    np.testing.assert_array_equal(boxed.inputs, free.inputs)


def test_an_unrecoverable_pendulum_gets_the_least_violating_plan_and_its_status():
    # From θ₀ ≥ 0.45 no input keeps |θ| ≤ 0.5 (IPOPT and fatrop report infeasibility). The softened
    # SQP must say so and still return the plan that leaves the box least, full torque against
    # the fall, from a cold start and from the falling guess alike; it used to stop on a failed
    # QP (InsufficientProgress at the price ceiling) or stall with zero torque.
    system, s = pendulum()
    mpc = etmpc.MPC(system, **s)
    for th in (0.45, 0.48):
        max_effort = system.rollout([th, 0.0], -2 * np.ones((30, 1)))
        least = np.sum(np.maximum(np.abs(max_effort[1:]) - [0.5, 5.0], 0))
        for guess in (None, np.zeros((30, 1))):
            sol = mpc.solve([th, 0.0], [0, 0], warm_start=guess)
            assert sol.status == etmpc.Status.STATE_BOX_VIOLATED, (th, sol.status, sol.message)
            assert sol.iterations <= 30
            assert sol.constraint_violation <= least * (1 + 1e-9), (th, sol.constraint_violation, least)
            assert sol.inputs[0, 0] == pytest.approx(-2.0)


def test_cold_starts_converge_without_crawling():
    # The 68 cold starts of benches/compare.py (paper_ocp). With stage-wise clipping as the only
    # fallback for an indefinite reduced Hessian, the tail crawled linearly: 1 start stopped at
    # max_iter = 100 and 17 took over 3× fatrop's time. Mirroring R̃ₖ in the Riccati sweep after
    # the first iterations keeps the Newton coupling along the dynamics.
    rng = np.random.default_rng(7)
    starts = [[0, 0, 0], [4, 7, 3], [9, -9, 1.5], [1, 1, 1], [-5, 2, -1], [6, 2, -1], [2, 6, 1], [-8, 8, -2]]
    starts += [[rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-np.pi, np.pi)] for _ in range(60)]
    mpc = paper_mpc()
    sols = [mpc.solve(x0, REF) for x0 in starts]
    assert all(s.status == "converged" for s in sols)
    iterations = [s.iterations for s in sols]
    assert max(iterations) <= 50 and np.median(iterations) <= 10, sorted(iterations)[-5:]


def test_a_badly_scaled_infeasible_reactor_gets_a_least_violation_plan_not_a_failed_qp():
    # A runaway CSTR (C_A in mol/L next to T in K, ∂T⁺/∂C_A ≈ 10³) that no input in ±20 keeps
    # inside 300 ≤ T ≤ 420 (IPOPT reports it infeasible): Clarabel's unequilibrated interior
    # point stalled or called the softened QP infeasible (qp_failed after 5 iterations); with the
    # equilibrated retry the SQP ends at a plan that leaves the box less than full cooling does.
    ca = pytest.importorskip("casadi")
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    rate = 7.2e10 * ca.exp(-8750.0 / x[1]) * x[0]
    heat = 5e4 / 239.0 * rate + 5e4 / (1e5 * 0.239) * (u[0] + 300 - x[1])
    model = etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(1.0 - x[0] - rate, 350.0 - x[1] + heat), dt=0.1, substeps=20)
    P = np.array([[548.175196, 4.0963812], [4.0963812, 0.323452032]])
    box = dict(u_min=[-20], u_max=[20], x_min=[0.0, 300.0], x_max=[1.0, 420.0])
    mpc = etmpc.MPC(model, horizon=20, Q=np.diag([100.0, 0.1]), R=[[0.01]], P=P, **box)
    x0 = np.array([0.6373002309366975, 363.0215138678786])  # from a closed loop of this reactor
    sol = mpc.solve(x0, [0.49991829, 350.00552869])
    assert sol.status == etmpc.Status.STATE_BOX_VIOLATED
    full = model.rollout(x0, np.full((20, 1), -20.0))
    full_violation = np.sum(np.maximum(full[1:] - [1.0, 420.0], 0) + np.maximum([0.0, 300.0] - full[1:], 0))
    assert sol.constraint_violation < 0.7 * full_violation


def test_multistart_reaches_ipopts_better_minimum_and_is_the_best_of_its_solves():
    x0 = [-5, 2, -1]
    J_ipopt, _ = ipopt(x0, np.zeros((N, 2)))
    mpc = paper_mpc()
    cold = mpc.solve(x0, REF)
    assert cold.cost > 1.05 * J_ipopt  # the cold start's worse local minimum (3723.7 vs 3502.4)
    best = mpc.solve_multistart(x0, REF)
    assert best.success and best.cost <= J_ipopt * (1 + 1e-6)
    # It is the cheapest of the explicit solves from its default starting points.
    guesses = mpc.input_corner_guesses()
    assert len(guesses) == 1 + 4 and guesses[0] is None
    np.testing.assert_array_equal(guesses[4], np.tile([1.0, 1.0], (N, 1)))
    costs = [mpc.solve(x0, REF, warm_start=g).cost for g in guesses]
    assert best.cost == min(costs)
    # Given starting points only: the cold one alone is the cold solve.
    assert mpc.solve_multistart(x0, REF, warm_starts=[None]).cost == cold.cost


def test_multistart_of_an_infeasible_problem_returns_the_least_violating_plan():
    mpc = etmpc.MPC(etmpc.Unicycle(dt=T), horizon=3, Q=Q, R=R, P=P, **BOXES)
    plans = [mpc.solve([15, 0, 0], REF, warm_start=g) for g in mpc.input_corner_guesses()]
    best = mpc.solve_multistart([15, 0, 0], REF)
    assert not best.success and best.constraint_violation == min(p.constraint_violation for p in plans)
    with pytest.raises(etmpc.SolveError):
        mpc.solve_multistart([15, 0, 0], REF, raise_on_failure=True)
    with pytest.raises(etmpc.InvalidArgumentError, match="warm_starts"):
        mpc.solve_multistart([0, 0, 0], REF, warm_starts=[])
    with pytest.raises(etmpc.InvalidArgumentError, match="warm_start: give"):
        mpc.solve_multistart([0, 0, 0], REF, warm_start=None)
    with pytest.raises(etmpc.InvalidArgumentError, match="fraction"):
        mpc.input_corner_guesses(fraction=0)


def test_predict_takes_a_single_inputs_steps_as_a_vector_and_names_bad_shapes():
    mpc = etmpc.MPC(etmpc.LinearSystem([[0.9]], [[1.0]]), horizon=3, Q=[[1.0]], R=[[1.0]], P=[[1.0]])
    U = np.array([0.5, -0.2, 0.1])
    np.testing.assert_array_equal(mpc.predict([1.0], U), mpc.predict([1.0], U[:, None]))
    np.testing.assert_allclose(mpc.predict([1.0], U)[-1], [((0.9 * 1 + 0.5) * 0.9 - 0.2) * 0.9 + 0.1])
    paper = paper_mpc()
    np.testing.assert_allclose(paper.predict([0, 0, 0], [1.0, 0.5]), rollout([0, 0, 0], [[1.0, 0.5]]))
    for x0, U, arg in [
        ([0, 0, 0], [[1, 2, 3]], "inputs"),
        ([0, 0, 0], [np.nan, 0], "inputs"),
        ([0, 0], [[1, 0]], "x0"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
            paper.predict(x0, U)


def test_the_line_search_takes_the_full_steps_of_a_swing_up_and_converges_where_they_fail():
    # A cart-pole swung up from hanging (N = 20, |F| <= 80, weights 1e3): the full SQP steps raise
    # the dynamics' defects tenfold while they lower the cost, and a merit bound of 10 % cut them
    # to an eighth (58 SQP iterations against 21). The default must stay within 1.3x of full
    # steps where full steps converge, and converge from the starts where they do not.
    ca = pytest.importorskip("casadi")
    from fixtures import cartpole_ode

    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    system = etmpc.CasadiSystem.from_ode(x, u, cartpole_ode(x, u), dt=0.05, method="rk4")
    Qs = np.diag([1e3, 1e3, 1.0, 1.0])
    setup = dict(horizon=20, Q=Qs, R=[[1e-2]], P=Qs, u_min=[-80], u_max=[80])
    default, full = etmpc.MPC(system, **setup), etmpc.MPC(system, **setup, line_search=False)
    rng = np.random.default_rng(0)
    ratios, rescued = [], 0
    for _ in range(12):
        x0 = np.array([0.0, np.pi, 0.0, 0.0]) + rng.normal(scale=0.1, size=4)
        a, b = default.solve(x0, np.zeros(4)), full.solve(x0, np.zeros(4))
        assert a.status == "converged"
        if b.status == "converged":
            ratios.append(a.iterations / b.iterations)
            assert a.cost <= b.cost * (1 + 1e-6)  # the same minimum or a better one
        else:
            rescued += 1
    assert rescued >= 1, "the negative control: some start must defeat full steps"
    assert np.median(ratios) <= 1.3, ratios
