"""Any system in the MPC: CasADi models against IPOPT, Python systems (batched, checked, with
exact curvature), linear problems against an exact QP solve, references and the status enum."""

import numpy as np
import pytest

import etmpc

ca = pytest.importorskip("casadi")

from fixtures import UNICYCLE, Peer, PythonUnicycle, bicycle, cartpole  # noqa: E402


def peer(solver, system, setup, terminal_alpha=None):
    s = setup
    return Peer(
        solver,
        system._f,
        system.nx,
        system.nu,
        s["horizon"],
        s["Q"],
        s["R"],
        s["P"],
        s["u_min"],
        s["u_max"],
        s["x_min"],
        s["x_max"],
        terminal_alpha=terminal_alpha,
        tol=1e-10,
    )


def cold_guess(x0, N, m):
    """Zero inputs, states at x0: the cold start etmpc makes, given to the peers too."""
    return np.tile(np.asarray(x0, float), (N + 1, 1)), np.zeros((N, m))


# --- CasADi models ------------------------------------------------------------------------------


def test_casadi_derivatives_match_finite_differences():
    system, _ = cartpole()
    rng = np.random.default_rng(1)
    x, u, lam = rng.normal(size=4), rng.normal(size=1), rng.normal(size=4)
    z = np.concatenate([x, u])
    f = lambda z: system.f(z[:4], z[4:])  # noqa: E731
    h = 1e-6
    J_fd = np.array([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(5)]).T
    A, B = system.jacobians(x, u)
    np.testing.assert_allclose(np.hstack([A, B]), J_fd, atol=1e-7)
    grad = lambda z: lam @ np.hstack(system.jacobians(z[:4], z[4:]))  # noqa: E731
    H_fd = np.array([(grad(z + h * e) - grad(z - h * e)) / (2 * h) for e in np.eye(5)])
    np.testing.assert_allclose(system.hessian(x, u, lam), H_fd, atol=1e-6)
    # the horizon-at-once forms equal the per-point ones
    X, U, L = rng.normal(size=(7, 4)), rng.normal(size=(7, 1)), rng.normal(size=(7, 4))
    Ab, Bb = system.jacobians_batch(X, U)
    Ad, Bd, Hd = system.derivatives_batch(X, U, L)
    for k in range(7):
        np.testing.assert_allclose(system.f_batch(X, U)[k], system.f(X[k], U[k]), rtol=1e-14)
        np.testing.assert_allclose(Ab[k], system.jacobians(X[k], U[k])[0], rtol=1e-14)
        np.testing.assert_allclose(Bd[k], system.jacobians(X[k], U[k])[1], rtol=1e-14)
        np.testing.assert_allclose(Hd[k], system.hessian(X[k], U[k], L[k]), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(system.hessian_batch(X, U, L)[k], Hd[k], rtol=1e-14)
    roll = system.rollout(X[0], U)
    for k in range(7):
        np.testing.assert_allclose(roll[k + 1], system.f(roll[k], U[k]), rtol=1e-14)


def test_from_ode_integrates_like_rk4_and_euler():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    # ẋ = A x + B u has the exact discretisation expm; RK4 with 4 substeps is within 1e-9 of it.
    A, B = np.array([[0.0, 1.0], [-2.0, -0.3]]), np.array([[0.0], [1.0]])
    xdot = ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)
    from scipy.linalg import expm

    M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * 0.1)
    x0, u0 = np.array([1.0, -0.5]), np.array([0.3])
    exact = M[:2, :2] @ x0 + M[:2, 2:] @ u0
    rk4 = etmpc.CasadiSystem.from_ode(x, u, xdot, dt=0.1, method="rk4", substeps=4)
    euler = etmpc.CasadiSystem.from_ode(x, u, xdot, dt=0.1, method="euler", substeps=1)
    np.testing.assert_allclose(rk4.f(x0, u0), exact, atol=1e-9)
    np.testing.assert_allclose(euler.f(x0, u0), x0 + 0.1 * (A @ x0 + B @ u0), rtol=1e-15)
    assert np.linalg.norm(euler.f(x0, u0) - exact) > 1e-4  # the two methods differ: the test has teeth
    assert rk4.dt == 0.1


@pytest.mark.parametrize(
    "make, starts",
    [
        (cartpole, [[0.3, -0.3, 0, 0], [-0.9, -0.55, 0, 0], [0.6, 0.5, 0, 0], [0.1, 0.5, 0.5, -1.0]]),
        (bicycle, [[0, 0, 0, 0], [-10, 5, 1.0, 2.0], [12, -8, -2.5, 0], [5, 15, 3.0, 5.0]]),
    ],
)
def test_casadi_cold_start_reaches_the_ipopt_cost(make, starts):
    system, setup = make()
    mpc = etmpc.MPC(system, **setup)
    ipopt = peer("ipopt", system, setup)
    N, m = setup["horizon"], system.nu
    for x0 in starts:
        sol = mpc.solve(x0, np.zeros(4))
        X0, U0 = cold_guess(x0, N, m)
        J, _, U, ok = ipopt.solve(x0, X0, U0, np.zeros(4))
        assert ok and sol.status == etmpc.Status.CONVERGED, (x0, sol.status, sol.message)
        assert abs(sol.cost - J) <= 1e-6 * J, (x0, sol.cost, J)
        np.testing.assert_allclose(sol.inputs, U, atol=1e-4 * (1 + np.abs(U).max()))
        np.testing.assert_allclose(sol.states, system.rollout(x0, sol.inputs), atol=1e-10)


def test_a_cold_start_on_an_unstable_linearisation_reaches_the_ipopt_cost():
    """Van der Pol from x0 = (−1.2, 2.24), where the linearisation at the cold start's constant
    states is unstable (eigenvalue 1.9/s, 3 s horizon): the first QP's multipliers reach 5·10⁵.
    Taken whole after shortened steps, their curvature grew tenfold an iteration and the solve
    ended qp_failed (cost 198.5 against IPOPT's 143.7); stepped with the primal step it converges
    there."""
    xs, us = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    rhs = ca.vertcat(xs[1], (1 - xs[0] ** 2) * xs[1] - xs[0] + us[0])
    system = etmpc.CasadiSystem.from_ode(xs, us, rhs, dt=0.1, method="rk4")
    free = [1e20, 1e20]
    setup = dict(horizon=30, Q=np.eye(2), R=np.array([[0.1]]), P=np.eye(2), u_min=[-1], u_max=[1],
                 x_min=[-v for v in free], x_max=free)  # fmt: skip
    x0 = np.array([-1.199, 2.2413])
    sol = etmpc.MPC(system, **setup).solve(x0, np.zeros(2))
    J, _, U, ok = peer("ipopt", system, setup).solve(x0, *cold_guess(x0, 30, 1), np.zeros(2))
    assert ok and sol.status == etmpc.Status.CONVERGED, (sol.status, sol.message)
    assert abs(sol.cost - J) <= 1e-6 * J, (sol.cost, J)
    np.testing.assert_allclose(sol.inputs, U, atol=1e-4)


class Counting:
    """A CasADi system seen through a Python object that counts its calls and records the
    points f is evaluated at."""

    def __init__(self, inner, methods):
        self.inner, self.calls, self.points = inner, {}, []
        self.nx, self.nu = inner.nx, inner.nu
        for name in methods:
            setattr(self, name, self._wrap(name))

    def _wrap(self, name):
        method = getattr(self.inner, name)

        def call(*args):
            self.calls[name] = self.calls.get(name, 0) + 1
            if name == "f":
                self.points.append({tuple(np.concatenate(args[:2]))})
            elif name == "f_batch":
                self.points.append({tuple(p) for p in np.hstack(args[:2])})
            return method(*args)

        return call


def assert_no_point_in_two_calls(calls):
    """No (x, u) evaluated by two calls (a cold start evaluates its constant guess's N equal
    stages in one call)."""
    seen = set()
    for points in calls:
        assert not (points & seen), "a point was evaluated again"
        seen |= points


BATCHED = ("f", "jacobians", "hessian", "f_batch", "derivatives_batch", "jacobians_batch", "rollout")


def test_a_batched_system_is_called_once_per_iteration_and_never_at_the_same_point_twice():
    system, setup = cartpole()
    counted = Counting(system, BATCHED)
    sol = etmpc.MPC(counted, **setup).solve([0.3, -0.3, 0, 0], np.zeros(4))
    assert sol.status == "converged"
    c = counted.calls
    assert "f" not in c and "jacobians" not in c and "hessian" not in c, c  # no per-stage calls
    # one derivative call per iteration: Jacobians alone for the first (no multipliers yet)
    assert c["jacobians_batch"] == 1 and c["derivatives_batch"] == sol.iterations - 1, c
    assert c["rollout"] == 1
    assert_no_point_in_two_calls(counted.points)


@pytest.mark.parametrize("make", [cartpole, bicycle])
def test_a_casadi_system_read_through_its_buffers_solves_like_its_batch_methods(make):
    """The core evaluates a CasadiSystem in its CasADi buffers (no Python call per evaluation);
    through the public batch methods alone (a wrapper without the buffers) every iterate is the
    same, so a transposed block or a stale buffer would show here."""
    system, setup = make()
    assert hasattr(system, "_stage_evaluators")
    through_methods = Counting(system, BATCHED)
    rng = np.random.default_rng(3)
    for x0 in rng.uniform(-0.5, 0.5, size=(3, system.nx)):
        direct = etmpc.MPC(system, **setup).solve(x0, np.zeros(system.nx))
        wrapped = etmpc.MPC(through_methods, **setup).solve(x0, np.zeros(system.nx))
        assert direct.status == wrapped.status == "converged"
        assert direct.iterations == wrapped.iterations and direct.qp_iterations == wrapped.qp_iterations
        np.testing.assert_array_equal(direct.inputs, wrapped.inputs)
        np.testing.assert_array_equal(direct.states, wrapped.states)
        np.testing.assert_array_equal(direct.multipliers, wrapped.multipliers)
    # every function the core reads in the buffers was called through the methods too
    assert {"f_batch", "jacobians_batch", "derivatives_batch", "rollout"} <= set(through_methods.calls)
    # the layout the core writes in: a mapped argument (n, N), column-major
    f_eval = system._stage_evaluators(setup["horizon"])[0]
    assert f_eval.args[0].shape == (system.nx, setup["horizon"]) and f_eval.args[0].flags.f_contiguous


def test_a_per_stage_python_system_gives_the_batched_result_and_evaluates_no_point_twice():
    system, setup = cartpole()
    per_stage = Counting(system, ("f", "jacobians", "hessian"))
    batched = etmpc.MPC(system, **setup).solve([0.6, 0.5, 0, 0], np.zeros(4))
    sol = etmpc.MPC(per_stage, **setup).solve([0.6, 0.5, 0, 0], np.zeros(4))
    assert sol.iterations == batched.iterations
    np.testing.assert_allclose(sol.inputs, batched.inputs, atol=1e-10)
    # The final rollout revisits plan points; the SQP itself evaluated none twice, apart from the
    # first stages while bounds hold their inputs (x0 is fixed and a bound-held input sits exactly
    # on its bound at every iterate, so those stages' points repeat).
    bounds = {float(setup["u_min"][0]), float(setup["u_max"][0])}
    held = {p for call in per_stage.points for p in call if p[4] in bounds}
    assert held, "the first stages' inputs are held at a bound here (else this exclusion is void)"
    assert_no_point_in_two_calls([call - held for call in per_stage.points[: -setup["horizon"]]])


def test_a_python_system_with_hessian_takes_the_built_in_systems_exact_newton_steps():
    ref = [5, 8, np.pi]
    for x0 in ([0, 0, 0], [4, 7, 3]):
        built_in = etmpc.MPC(etmpc.Unicycle(dt=0.2), **UNICYCLE).solve(x0, ref)
        py = etmpc.MPC(PythonUnicycle(), **UNICYCLE).solve(x0, ref)
        assert py.iterations == built_in.iterations
        np.testing.assert_allclose(py.inputs, built_in.inputs, atol=1e-9)

    # without hessian the Python system is Gauss–Newton: same optimum, more iterations
    class NoHessian(PythonUnicycle):
        hessian = None

    del NoHessian.hessian
    gn = etmpc.MPC(
        type("GN", (), {"nx": 3, "nu": 2, "f": PythonUnicycle.f, "jacobians": PythonUnicycle.jacobians, "dt": 0.2})(),
        **UNICYCLE,
    ).solve([4, 7, 3], ref)
    assert gn.iterations > built_in.iterations


class WrongShapes(PythonUnicycle):
    def __init__(self, which):
        self.which = which

    def f(self, x, u):
        out = super().f(x, u)
        return out[:2] if self.which == "f" else out

    def jacobians(self, x, u):
        A, B = super().jacobians(x, u)
        return (A.T.reshape(-1), B) if self.which == "jacobians" else (A, B[:, :1] if self.which == "B" else B)

    def hessian(self, x, u, lam):
        H = super().hessian(x, u, lam)
        return H[:4, :4] if self.which == "hessian" else H


class WrongBatch(WrongShapes):
    def f_batch(self, X, U):
        return np.array([self.f(x, u) for x, u in zip(X, U)]).T


@pytest.mark.parametrize(
    "which, expected",
    [
        ("f", r"system\.f returned shape \(2,\), expected \(3,\) or \(3, 1\)"),
        ("jacobians", r"output 0 of system\.jacobians returned shape \(9,\), expected \(3, 3\)"),
        ("B", r"output 1 of system\.jacobians returned shape \(3, 1\), expected \(3, 2\)"),
        ("hessian", r"system\.hessian returned shape \(4, 4\), expected \(5, 5\)"),
        ("f_batch", r"system\.f_batch returned shape \(3, 20\), expected \(20, 3\)"),
    ],
)
def test_wrong_shapes_from_a_python_system_name_the_method_and_the_shape(which, expected):
    mpc = etmpc.MPC((WrongBatch if which == "f_batch" else WrongShapes)(which), **UNICYCLE)
    with pytest.raises(etmpc.InvalidArgumentError, match=expected):
        mpc.solve([4, 7, 3], [5, 8, np.pi])
    assert etmpc.MPC(PythonUnicycle(), **UNICYCLE).solve([4, 7, 3], [5, 8, np.pi]).success


def test_an_exception_from_a_python_system_is_raised_as_it_was_and_the_mpc_stays_usable():
    class Raises(PythonUnicycle):
        calls = 0

        def jacobians(self, x, u):
            Raises.calls += 1
            if Raises.calls == 3:
                raise ZeroDivisionError("boom")
            return super().jacobians(x, u)

    mpc = etmpc.MPC(Raises(), **UNICYCLE)
    with pytest.raises(ZeroDivisionError, match="boom") as info:
        mpc.solve([4, 7, 3], [5, 8, np.pi])
    assert "system.jacobians" in "".join(getattr(info.value, "__notes__", ["system.jacobians"]))
    assert mpc.solve([4, 7, 3], [5, 8, np.pi]).success


# --- linear systems: one exact QP ---------------------------------------------------------------


def exact_lq(A, B, Q, R, P, N, x0, r, u_lim):
    """The linear MPC as one sparse QP in (u, x₁ … x_N), solved by the clarabel Python package
    to 1e-12: its inputs."""
    clarabel = pytest.importorskip("clarabel")
    from scipy import sparse

    n, m = B.shape
    nu, nxv = N * m, N * n
    H = sparse.block_diag([2 * R] * N + [2 * Q] * (N - 1) + [2 * P], format="csc")
    q = np.concatenate([np.zeros(nu)] + [-2 * Q @ r] * (N - 1) + [-2 * P @ r])
    Aeq = sparse.lil_matrix((nxv, nu + nxv))
    beq = np.zeros(nxv)
    for i in range(N):
        Aeq[i * n : (i + 1) * n, nu + i * n : nu + (i + 1) * n] = np.eye(n)
        Aeq[i * n : (i + 1) * n, i * m : (i + 1) * m] = -B
        if i == 0:
            beq[:n] = A @ x0
        else:
            Aeq[i * n : (i + 1) * n, nu + (i - 1) * n : nu + i * n] = -A
    Abox = sparse.hstack([sparse.vstack([sparse.eye(nu), -sparse.eye(nu)]), sparse.csc_matrix((2 * nu, nxv))])
    Acon = sparse.vstack([Aeq.tocsc(), Abox]).tocsc()
    b = np.concatenate([beq, np.full(2 * nu, u_lim)])
    s = clarabel.DefaultSettings()
    s.verbose, s.tol_gap_abs, s.tol_gap_rel, s.tol_feas = False, 1e-12, 1e-12, 1e-12
    solver = clarabel.DefaultSolver(
        sparse.triu(H).tocsc(), q, Acon, b, [clarabel.ZeroConeT(nxv), clarabel.NonnegativeConeT(2 * nu)], s
    )
    out = solver.solve()
    assert str(out.status) == "Solved"
    return np.array(out.x[:nu]).reshape(N, m)


def lq_cost(A, B, Q, R, P, x0, U, r):
    x, J = np.asarray(x0, float), 0.0
    for u in U:
        J += (x - r) @ Q @ (x - r) + u @ R @ u
        x = A @ x + B @ u
    return J + (x - r) @ P @ (x - r)


def test_linear_problems_with_active_bounds_are_solved_exactly():
    rng = np.random.default_rng(4)
    A = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]])
    B = np.array([[0.0, 0.005], [0.0, 0.1], [0.1, 0.0]])
    Q, R, P, N, r = np.diag([1.0, 0.5, 0.1]), 0.1 * np.eye(2), 5 * np.eye(3), 25, np.array([1.0, 0.0, 0.0])
    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=N, Q=Q, R=R, P=P, u_min=[-0.5, -0.5], u_max=[0.5, 0.5])
    worst = 0.0
    for _ in range(25):
        x0 = rng.uniform(-3, 3, size=3)
        sol = mpc.solve(x0, r)
        U = exact_lq(A, B, Q, R, P, N, x0, r, 0.5)
        J = lq_cost(A, B, Q, R, P, x0, np.clip(U, -0.5, 0.5), r)
        assert sol.status == etmpc.Status.CONVERGED and sol.iterations == 1
        assert np.any(np.isclose(np.abs(sol.inputs), 0.5)), "the case must have active bounds"
        assert abs(sol.cost - J) <= 1e-9 * J, (sol.cost, J)
        worst = max(worst, np.abs(sol.inputs - U).max())
    assert worst < 1e-6


@pytest.mark.parametrize(
    "convert",
    [
        np.asfortranarray,
        lambda M: M.T.copy().T,
        lambda M: M.tolist(),
        lambda M: M.astype(np.float32) if np.all(M == M.astype(np.float32)) else M,
        lambda M: np.repeat(np.repeat(M, 2, axis=0), 2, axis=1)[::2, ::2],  # a strided view
    ],
)
def test_matrix_arguments_are_read_by_value_whatever_their_layout(convert):
    A = np.array([[1.0, 0.25, 0.0], [0.0, 1.0, 0.5], [0.0, -0.25, 1.0]])
    B = np.array([[0.0], [0.0], [0.5]])
    Q, R, P = np.diag([2.0, 1.0, 0.5]), np.array([[0.5]]), np.diag([4.0, 2.0, 1.0])
    ref = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=10, Q=Q, R=R, P=P, u_min=[-1], u_max=[1]).solve(
        [3, -1, 2], [0, 0, 0]
    )
    sys = etmpc.LinearSystem(convert(A), convert(B))
    np.testing.assert_array_equal(sys.A, A)
    got = etmpc.MPC(sys, horizon=10, Q=convert(Q), R=convert(R), P=convert(P), u_min=[-1], u_max=[1]).solve(
        [3, -1, 2], [0, 0, 0]
    )
    assert got.cost == pytest.approx(ref.cost, rel=1e-12)


def test_linear_system_takes_ints_and_a_vector_b_and_names_bad_shapes():
    sys = etmpc.LinearSystem([[1, 1], [0, 1]], [0, 1])
    assert (sys.nx, sys.nu) == (2, 1) and sys.B.shape == (2, 1)
    for a, b, arg in [
        (np.ones((2, 3)), np.ones((2, 1)), "A"),
        (np.eye(2), np.ones((3, 1)), "B"),
        (np.eye(2), np.ones((2, 1, 1)), "B"),
        ("x", np.ones(2), "A"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
            etmpc.LinearSystem(a, b)


@pytest.mark.parametrize("kwargs, arg", [({"Q": np.eye(4)}, "Q"), ({"R": np.eye(3)}, "R"), ({"P": np.eye(2)}, "P")])
def test_wrong_size_weights_name_the_weight(kwargs, arg):
    with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}: must be"):
        etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, **kwargs})
    with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}: must be"):
        etmpc.MPC(PythonUnicycle(), **{**UNICYCLE, **kwargs})


# --- references ---------------------------------------------------------------------------------


def test_an_input_reference_and_per_stage_references_match_ipopt():
    system, setup = bicycle()
    N = setup["horizon"]
    mpc = etmpc.MPC(system, **setup)
    ipopt = peer("ipopt", system, setup)
    # cruising at 5 m/s needs a = 0 but the reference holds δ at 0.1: u_ref ≠ 0
    t = np.arange(N + 1) * 0.1
    x_ref = np.column_stack([5 * t, 2 * np.sin(t), np.zeros(N + 1), np.full(N + 1, 5.0)])
    u_ref = np.tile([0.0, 0.1], (N, 1))
    x0 = [0, 1, 0.2, 3]
    sol = mpc.solve(x0, x_ref, u_ref=u_ref)
    J, _, U, ok = ipopt.solve(x0, *cold_guess(x0, N, 2), x_ref, u_ref)
    assert ok and sol.status == "converged"
    assert abs(sol.cost - J) <= 1e-6 * J
    np.testing.assert_allclose(sol.inputs, U, atol=1e-5)
    # the defaults are today's behaviour: u_ref = 0 and one reference for every step
    same = mpc.solve(x0, np.tile([10, 0, 0, 0], (N + 1, 1)), u_ref=np.zeros(2))
    assert same.cost == pytest.approx(mpc.solve(x0, [10, 0, 0, 0]).cost, rel=1e-12)
    # and the reference matters (the test has teeth)
    assert abs(mpc.solve(x0, x_ref).cost - sol.cost) > 1e-3 * sol.cost


def test_a_target_needing_nonzero_input_is_reached_with_u_ref():
    # ẋ = −x + u held at x* = 1 needs u* = 1: with ‖u‖²_R the state ends short of it
    A, B = np.array([[0.9]]), np.array([[0.1]])
    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=30, Q=[[1.0]], R=[[1.0]], P=[[10.0]])
    short = mpc.solve([1.0], [1.0])
    exact = mpc.solve([1.0], [1.0], u_ref=[1.0])
    assert abs(short.states[-1, 0] - 1) > 0.05
    np.testing.assert_allclose(exact.states[:, 0], 1.0, atol=1e-9)
    np.testing.assert_allclose(exact.inputs, 1.0, atol=1e-9)


def test_bad_references_name_the_argument():
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **UNICYCLE)
    for kwargs, arg in [
        ({"reference": np.zeros((20, 3))}, "reference"),
        ({"reference": [0, 0]}, "reference"),
        ({"reference": [0, np.nan, 0]}, "reference"),
        ({"u_ref": np.zeros((21, 2))}, "u_ref"),
        ({"u_ref": [1.0]}, "u_ref"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
            mpc.solve([0, 0, 0], **{"reference": [5, 8, 3], **kwargs})


# --- status -------------------------------------------------------------------------------------


def test_status_is_a_str_enum_with_the_old_strings_and_details_go_to_message():
    assert issubclass(etmpc.Status, str)
    assert etmpc.Status.CONVERGED == "converged" and etmpc.Status("qp_failed") is etmpc.Status.QP_FAILED
    assert {s.value for s in etmpc.Status} == {
        "converged",
        "max_iterations",
        "rti",
        "qp_failed",
        "terminal_set_not_reached",
        "state_box_violated",
    }
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, "horizon": 3})
    bad = mpc.solve([15, 0, 0], [5, 8, 3])
    assert bad.status is etmpc.Status.STATE_BOX_VIOLATED and abs(bad.constraint_violation - (4.6 + 4.2 + 3.8)) < 1e-4
    good = mpc.solve([0, 0, 0], [1, 1, 0.5])
    assert good.status is etmpc.Status.CONVERGED and good.constraint_violation == 0
    assert good.multipliers.shape == (3, 3)
    # every QP is Clarabel's or the Riccati recursion's (which takes no interior-point iterations)
    assert good.iterations >= 1 and 0 <= good.riccati_steps <= good.iterations
    assert good.qp_iterations >= good.iterations - good.riccati_steps and 0 <= good.qp_time <= good.solve_time


# --- robustness found by trying it as a user ------------------------------------------------------


def test_a_trial_point_the_model_cannot_evaluate_is_rejected_not_fatal():
    class NanOnce(PythonUnicycle):
        """NaN at the first line-search trial (its second horizon evaluation), as a model
        with a restricted domain gives where a full step overshoots."""

        calls = 0

        def f_batch(self, X, U):
            NanOnce.calls += 1
            out = np.array([self.f(x, u) for x, u in zip(X, U)])
            return out * np.nan if NanOnce.calls == 2 else out

    sol = etmpc.MPC(NanOnce(), **UNICYCLE).solve([4, 7, 3], [5, 8, np.pi])
    ref = etmpc.MPC(PythonUnicycle(), **UNICYCLE).solve([4, 7, 3], [5, 8, np.pi])
    assert NanOnce.calls > 2 and sol.status == "converged"
    assert sol.cost == pytest.approx(ref.cost, rel=1e-9)


def test_iterations_never_exceed_max_iter_with_softened_boxes():
    from test_mpc import pendulum

    system, s = pendulum()
    for max_iter in (1, 3):
        mpc = etmpc.MPC(system, **{**s, "max_iter": max_iter})
        sol = mpc.solve([0.45, 0.0], [0, 0], warm_start=np.zeros((30, 1)))
        assert sol.iterations <= max_iter


def test_rti_reports_a_violated_state_box():
    from test_mpc import pendulum

    system, s = pendulum()
    mpc = etmpc.MPC(system, **{**s, "mode": "rti"})
    # far outside the box: one QP cannot bring the pendulum back inside
    sol = mpc.solve([0.9, 0.0], [0, 0])
    assert sol.constraint_violation > 1e-3
    assert sol.status == etmpc.Status.STATE_BOX_VIOLATED and not sol.success
    with pytest.raises(etmpc.SolveError, match="state_box_violated"):
        mpc.solve([0.9, 0.0], [0, 0], raise_on_failure=True)


def test_built_in_systems_take_scalars_and_columns_and_reject_complex():
    lin = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.0, 0.1])
    np.testing.assert_allclose(lin.f([1, 2], 0.5), lin.f(np.array([[1], [2]]), [0.5]))
    assert etmpc.Unicycle(0.2).f([0, 0, 0], [1.0, 0.0]).shape == (3,)
    with pytest.raises(etmpc.InvalidArgumentError, match="^x:"):
        lin.f(np.ones((2, 2)), 0.5)
    with pytest.raises(etmpc.InvalidArgumentError, match="^A: complex"):
        etmpc.LinearSystem(np.eye(2) + 0j, np.ones(2))


@pytest.mark.parametrize(
    "kwargs, arg",
    [
        ({"max_iter": -1}, "max_iter"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"line_search": "no"}, "line_search"),
        ({"tol": "small"}, "tol"),
    ],
)
def test_constructor_arguments_of_the_wrong_type_are_named(kwargs, arg):
    with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
        etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, **kwargs})


def test_a_compensator_of_the_wrong_shape_is_rejected_at_construction():
    Z = np.random.default_rng(0).normal(size=(30, 5))
    for y in (np.zeros(30), np.zeros((30, 2))):
        with pytest.raises(etmpc.InvalidArgumentError, match="^compensator:"):
            etmpc.MPC(etmpc.Unicycle(dt=0.2), compensator=etmpc.LSSVR().fit(Z, y), **UNICYCLE)
    etmpc.MPC(etmpc.Unicycle(dt=0.2), compensator=etmpc.LSSVR().fit(Z, np.zeros((30, 3))), **UNICYCLE)


def test_bad_casadi_models_name_the_argument():
    x, u, y = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("free")
    for call, arg in [
        (lambda: etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(x[1], y), dt=0.1), "xdot"),
        (lambda: etmpc.CasadiSystem.from_ode(2 * x, u, x, dt=0.1), "x"),
        (lambda: etmpc.CasadiSystem(x, ca.MX.sym("u", 1), x), "u"),
        (lambda: etmpc.CasadiSystem(x, u, x[0]), "x_next"),
        (lambda: etmpc.CasadiSystem(x, u, x + y), "x_next"),
        (lambda: etmpc.CasadiSystem.from_ode(x, u, x, dt=-1), "dt"),
        (lambda: etmpc.CasadiSystem.from_ode(x, u, x, dt=0.1, method="rk45"), "method"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
            call()


def test_a_rollout_that_does_not_start_at_x0_is_rejected():
    class BadRollout(PythonUnicycle):
        def rollout(self, x0, U):
            X = [np.asarray(x0, float) + 1]
            for u in U:
                X.append(self.f(X[-1], u))
            return np.array(X)

    with pytest.raises(etmpc.InvalidArgumentError, match="system.rollout must return x0"):
        etmpc.MPC(BadRollout(), **UNICYCLE).solve([1, 1, 0], [5, 8, 3])


def test_a_jit_compiled_model_evaluates_like_the_interpreted_one():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    xdot = ca.vertcat(x[1], 19.62 * ca.sin(x[0]) - 0.1 * x[1] + 4 * u[0])
    plain = etmpc.CasadiSystem.from_ode(x, u, xdot, dt=0.05)
    compiled = etmpc.CasadiSystem.from_ode(x, u, xdot, dt=0.05, jit=True)
    rng = np.random.default_rng(2)
    X, U, L = rng.normal(size=(6, 2)), rng.normal(size=(6, 1)), rng.normal(size=(6, 2))
    np.testing.assert_allclose(compiled.f_batch(X, U), plain.f_batch(X, U), rtol=1e-13)
    for a, b in zip(compiled.derivatives_batch(X, U, L), plain.derivatives_batch(X, U, L)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_an_affine_casadi_model_is_solved_as_one_qp_like_the_linear_system():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    A, B = np.array([[0.0, 1.0], [-2.0, -0.3]]), np.array([[0.0], [1.0]])
    lin = etmpc.CasadiSystem.from_ode(x, u, ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u), dt=0.1)
    curved = etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(x[1], -2 * ca.sin(x[0]) + u[0]), dt=0.1)
    assert lin.is_affine and not curved.is_affine
    Ad, Bd = lin.jacobians([0, 0], [0])
    setup = dict(horizon=15, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
    a = etmpc.MPC(lin, **setup).solve([1.0, 0.0], [0, 0], u_ref=np.full(15, 0.2))  # (N,) for one input
    b = etmpc.MPC(etmpc.LinearSystem(Ad, Bd), **setup).solve([1.0, 0.0], [0, 0], u_ref=[0.2])
    assert a.iterations == b.iterations == 1
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-9)


def test_a_python_system_may_return_arrays_in_any_memory_order():
    # Returned arrays are read in their logical order whatever their layout (Fortran order and
    # strided views used to be safe only through a generic, slow conversion).
    class Fortran(PythonUnicycle):
        def jacobians(self, x, u):
            A, B = super().jacobians(x, u)
            return np.asfortranarray(A), np.repeat(B, 2, axis=1)[:, ::2]  # a strided view of B

        def hessian(self, x, u, lam):
            return np.asfortranarray(super().hessian(x, u, lam))

    ref, x0 = [5, 8, np.pi], [4, 7, 3]
    plain = etmpc.MPC(PythonUnicycle(), **UNICYCLE).solve(x0, ref)
    other = etmpc.MPC(Fortran(), **UNICYCLE).solve(x0, ref)
    assert other.iterations == plain.iterations
    np.testing.assert_array_equal(other.inputs, plain.inputs)
