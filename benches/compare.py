"""Side-by-side timings of etmpc's LSSVR against its peers, in one run, printed as JSON ratios.

    python benches/compare.py [--quick] [--out FILE]

Peers: scipy (RBF kernel matrix by cdist + exp, then cho_factor / cho_solve for the same bordered
system), scikit-learn's KernelRidge (fit, and predict of one row), and a refit of the window for
the sliding-window step. Every figure is the median of repeated calls; each method is timed in a
block of its own after a pause, because OpenBLAS worker threads keep spinning for a while after a
call and would otherwise take one of the two cores from whichever method runs next.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np
import scipy
import scipy.linalg
import sklearn
from scipy.spatial.distance import cdist
from sklearn.kernel_ridge import KernelRidge

import etmpc
from etmpc.experiments import paper

D, M, GAMMA, C = 5, 3, 0.5, 1e3
PAUSE = 0.3  # seconds between blocks, for spinning BLAS threads to park


def median_time(fn, repeats: int, inner: int = 1) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return float(np.median(times))


def scipy_fit(X, Y):
    """The same LSSVR solve written with scipy: K + I/c, one Cholesky, the bias trick."""
    H = np.exp(-GAMMA * cdist(X, X, "sqeuclidean"))
    H[np.diag_indices_from(H)] += 1.0 / C
    f = scipy.linalg.cho_factor(H, lower=True, check_finite=False)
    eta = scipy.linalg.cho_solve(f, np.ones(len(X)), check_finite=False)
    nu = scipy.linalg.cho_solve(f, Y, check_finite=False)
    b = nu.sum(0) / eta.sum()
    return nu - np.outer(eta, b), b


def bench_fit(rng, n, repeats):
    X, Y = rng.uniform(-2, 2, (n, D)), rng.normal(size=(n, M))
    ours = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False)
    kr = KernelRidge(kernel="rbf", gamma=GAMMA, alpha=1.0 / C)
    # same answer first: the scipy solve is the oracle of the comparison
    a_ref, b_ref = scipy_fit(X, Y)
    ours.fit(X, Y)
    err = float(np.max(np.abs(ours.alpha_ - a_ref)) / np.max(np.abs(a_ref)))
    med = {}
    for name, fn in (
        ("etmpc", lambda: ours.fit(X, Y)),
        ("scipy", lambda: scipy_fit(X, Y)),
        ("sklearn", lambda: kr.fit(X, Y)),
    ):
        time.sleep(PAUSE)
        fn()
        med[name] = median_time(fn, repeats)
    return {
        "l": n,
        "seconds": med,
        "etmpc_over_scipy": med["etmpc"] / med["scipy"],
        "sklearn_over_etmpc": med["sklearn"] / med["etmpc"],
        "alpha_rel_diff_vs_scipy": err,
    }


def bench_window(rng, w, steps):
    X, Y = rng.uniform(-2, 2, (w + steps, D)), rng.normal(size=(w + steps, M))
    online = etmpc.OnlineLSSVR(window=w, gamma=GAMMA, c=C)
    online.extend(X[:w], Y[:w])
    refit = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False)
    upd = []
    for i in range(w, w + steps):
        t0 = time.perf_counter()
        online.update(X[i], Y[i])
        upd.append(time.perf_counter() - t0)
    windows = [slice(i + 1 - w, i + 1) for i in range(w, w + steps, max(1, steps // 20))]
    time.sleep(PAUSE)
    ref = [median_time(lambda: refit.fit(X[win], Y[win]), 1) for win in windows]
    time.sleep(PAUSE)
    ref_scipy = [median_time(lambda: scipy_fit(X[win], Y[win]), 1) for win in windows]
    fresh = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False).fit(X[-w:], Y[-w:])
    err = float(np.max(np.abs(online.alpha_ - fresh.alpha_)) / np.max(np.abs(fresh.alpha_)))
    med = {
        "update": float(np.median(upd)),
        "refit_etmpc": float(np.median(ref)),
        "refit_scipy": float(np.median(ref_scipy)),
    }
    return {
        "window": w,
        "seconds": med,
        "refit_over_update": med["refit_etmpc"] / med["update"],
        "scipy_refit_over_update": med["refit_scipy"] / med["update"],
        "refactors": online.n_refactors_,
        "alpha_rel_diff_vs_fresh_fit": err,
    }


def bench_predict_one(rng, n, repeats):
    X, Y = rng.uniform(-2, 2, (n, D)), rng.normal(size=(n, M))
    ours = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False).fit(X, Y)
    kr = KernelRidge(kernel="rbf", gamma=GAMMA, alpha=1.0 / C).fit(X, Y)
    x = rng.uniform(-2, 2, D)
    row = x[None, :]
    t_ours = median_time(lambda: ours.predict_one(x), repeats, 200)
    time.sleep(PAUSE)
    t_sk = median_time(lambda: kr.predict(row), repeats, 20)
    return {"l": n, "seconds": {"etmpc": t_ours, "sklearn": t_sk}, "sklearn_over_etmpc": t_sk / t_ours}


def bench_mpc(repeats):
    """Cold-start solves of the paper's N = 20 unicycle problem: etmpc's SQP against CasADi +
    IPOPT on the same nonlinear problem from the same initial guess (zero inputs, states at x0),
    both called from Python. CasADi is timed two ways: through `Opti` (convenient, with per-call
    overhead) and through an `nlpsol` function built once from SX expressions (the fastest way
    to call IPOPT from Python; the ratio to it is the one that counts)."""
    import casadi as ca

    s = paper.Setting()  # N = 20, T = 0.2, Q = 2I, R = 0.5I, P = I, |u| ≤ 2, |r^x|, |r^y| ≤ 10
    N, T = s.horizon, s.dt
    Q, R, P, r = s.Q, s.R, s.P, np.array(s.reference)
    mpc = paper.mpc(s)

    def step(x, u):
        return ca.vertcat(x[0] + T * u[0] * ca.cos(x[2]), x[1] + T * u[0] * ca.sin(x[2]), x[2] + T * u[1])

    opti = ca.Opti()
    U, X, x0p = opti.variable(2, N), opti.variable(3, N + 1), opti.parameter(3)
    opti.subject_to(X[:, 0] == x0p)
    J = 0
    for i in range(N):
        x, u = X[:, i], U[:, i]
        opti.subject_to(X[:, i + 1] == step(x, u))
        J += ca.mtimes([(x - r).T, Q, (x - r)]) + ca.mtimes([u.T, R, u])
        opti.subject_to(opti.bounded(-2, u, 2))
        opti.subject_to(opti.bounded(-10, X[0:2, i + 1], 10))
    J += ca.mtimes([(X[:, N] - r).T, P, (X[:, N] - r)])
    opti.minimize(J)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-8})

    def opti_ipopt(x0):
        opti.set_value(x0p, x0)
        opti.set_initial(U, np.zeros((2, N)))
        opti.set_initial(X, np.tile(np.asarray(x0, float)[:, None], (1, N + 1)))
        sol = opti.solve()
        return float(sol.value(J)), int(sol.stats()["iter_count"])

    # The same problem as one SX function: w = (u₀ … u_{N−1}, x₀ … x_N), x₀ fixed by an equality.
    Us, Xs, ps = ca.SX.sym("U", 2, N), ca.SX.sym("X", 3, N + 1), ca.SX.sym("x0", 3)
    Js, g = 0, [Xs[:, 0] - ps]
    for i in range(N):
        x, u = Xs[:, i], Us[:, i]
        g.append(Xs[:, i + 1] - step(x, u))
        Js += ca.mtimes([(x - r).T, Q, (x - r)]) + ca.mtimes([u.T, R, u])
    Js += ca.mtimes([(Xs[:, N] - r).T, P, (Xs[:, N] - r)])
    nlp = {"x": ca.vertcat(ca.vec(Us), ca.vec(Xs)), "f": Js, "g": ca.vertcat(*g), "p": ps}
    nlpsol = ca.nlpsol(
        "unicycle", "ipopt", nlp, {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-8}
    )
    big = np.inf
    lbw = np.r_[np.full(2 * N, -2.0), np.tile([-big, -big, -big], 1), np.tile([-10, -10, -big], N)]
    ubw = np.r_[np.full(2 * N, 2.0), np.tile([big, big, big], 1), np.tile([10, 10, big], N)]

    def nlpsol_ipopt(x0):
        w0 = np.r_[np.zeros(2 * N), np.tile(x0, N + 1)]
        sol = nlpsol(x0=w0, p=x0, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
        return float(sol["f"]), int(nlpsol.stats()["iter_count"])

    starts = [[0, 0, 0], [4, 7, 3], [9, -9, 1.5], [1, 1, 1], [-5, 2, -1]]
    out = []
    for x0 in starts:
        sol = mpc.solve(x0, r)
        J_op, it_op = opti_ipopt(x0)
        J_nl, it_nl = nlpsol_ipopt(x0)
        t_ours = median_time(lambda: mpc.solve(x0, r), repeats * 3)
        time.sleep(PAUSE)
        t_op = median_time(lambda: opti_ipopt(x0), repeats)
        time.sleep(PAUSE)
        t_nl = median_time(lambda: nlpsol_ipopt(x0), repeats * 3)
        out.append(
            {
                "x0": x0,
                "seconds": {"etmpc": t_ours, "casadi_nlpsol_ipopt": t_nl, "casadi_opti_ipopt": t_op},
                "nlpsol_over_etmpc": t_nl / t_ours,
                "opti_over_etmpc": t_op / t_ours,
                "cost": {"etmpc": sol.cost, "casadi_nlpsol_ipopt": J_nl, "casadi_opti_ipopt": J_op},
                "cost_rel_diff_to_nlpsol": (sol.cost - J_nl) / J_nl,
                "status": sol.status.value,
                "iterations": {
                    "etmpc_sqp": sol.iterations,
                    "etmpc_qp_interior_point": sol.qp_iterations,
                    "ipopt_nlpsol": it_nl,
                    "ipopt_opti": it_op,
                },
                "per_iteration_ms": t_ours / sol.iterations * 1e3,
                "per_qp_ms": sol.qp_time / sol.iterations * 1e3,
                "share_outside_clarabel": 1 - sol.qp_time / sol.solve_time,
            }
        )
    return out


def bench_loop():
    """The paper's 60-step closed loop, time-triggered on the nominal model, plant with δ = 0.4:
    etmpc's `periodic_mpc` (warm-started SQP) against do-mpc (CasADi + IPOPT), per step."""
    import warnings

    warnings.simplefilter("ignore")
    import casadi as ca
    import do_mpc

    s = paper.Setting()
    T, N, r = s.dt, s.horizon, np.array(s.reference)
    consts = paper.constants_for(s)
    ours = paper.run_one("periodic_mpc", s, consts)
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", shape=(3, 1))
    u = model.set_variable("_u", "u", shape=(2, 1))
    model.set_rhs("x", ca.vertcat(x[0] + T * u[0] * ca.cos(x[2]), x[1] + T * u[0] * ca.sin(x[2]), x[2] + T * u[1]))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon, mpc.settings.t_step, mpc.settings.store_full_solution = N, T, False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"}
    e = x - r
    mpc.set_objective(mterm=ca.mtimes(e.T, e), lterm=2 * ca.mtimes(e.T, e) + 0.5 * ca.mtimes(u.T, u))
    mpc.set_rterm(u=0.0)
    mpc.bounds["lower", "_u", "u"], mpc.bounds["upper", "_u", "u"] = [-2, -2], [2, 2]
    mpc.bounds["lower", "_x", "x"], mpc.bounds["upper", "_x", "x"] = [-10, -10, -1e20], [10, 10, 1e20]
    mpc.setup()
    plant = etmpc.Unicycle(dt=T, delta=0.4)
    xk = np.zeros(3)
    mpc.x0 = xk.reshape(3, 1)
    mpc.set_initial_guess()
    times, states = [], [xk]
    for _ in range(60):
        t0 = time.perf_counter()
        uk = mpc.make_step(xk.reshape(3, 1)).ravel()
        times.append(time.perf_counter() - t0)
        xk = plant.f(xk, uk)
        states.append(xk)
    states = np.array(states)
    t_ours = float(np.median(ours.solve_times))
    t_do = float(np.median(times))
    return {
        "seconds_per_step_median": {"etmpc_periodic_mpc": t_ours, "do_mpc": t_do},
        "do_mpc_over_etmpc": t_do / t_ours,
        "tracking_cost": {
            "etmpc_periodic_mpc": ours.summary()["tracking_cost"],
            "do_mpc": float(np.sum((states - r) ** 2)),
        },
    }


_FIXTURES = []


def _fixtures():
    """tests/fixtures.py, the set-ups the tests and benches share (the CasADi models, and the
    MPC's problem as a CasADi NLP for IPOPT and fatrop), loaded from its path once: tests/ is not
    put on sys.path, where its modules could shadow others."""
    if not _FIXTURES:
        import importlib.util

        path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures.py")
        spec = importlib.util.spec_from_file_location("etmpc_bench_fixtures", path)
        assert spec is not None and spec.loader is not None, path
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _FIXTURES.append(module)
    return _FIXTURES[0]


def _peer_args(f, setup, n, m):
    """Peer's positional arguments after the solver's name: the same problem as MPC(**setup)."""
    keys = ("Q", "R", "P", "u_min", "u_max", "x_min", "x_max")
    return (f, n, m, setup["horizon"], *(setup[k] for k in keys))


def bench_casadi_systems(starts_per_system: int, repeats: int):
    """Cold starts (zero inputs, states at x0) on two CasADi-defined 4-state systems: a cart-pole
    from its ODE (RK4, 2 substeps, N = 40) and a kinematic bicycle in discrete time (N = 30),
    against IPOPT and fatrop via nlpsol on the same discretisation and initial guess."""
    fixtures = _fixtures()
    rng = np.random.default_rng(11)
    samplers = {
        "cartpole": (
            fixtures.cartpole,
            lambda: [rng.uniform(-1, 1), rng.uniform(-0.6, 0.6), rng.uniform(-0.5, 0.5), rng.uniform(-1, 1)],
        ),
        "bicycle": (
            fixtures.bicycle,
            lambda: [rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(-np.pi, np.pi), rng.uniform(0, 6)],
        ),
    }
    out = {}
    for name, (make, sample) in samplers.items():
        system, setup = make()
        N, n, m = setup["horizon"], system.nx, system.nu
        mpc = etmpc.MPC(system, **setup)
        args = _peer_args(system._f, setup, n, m)
        peers = {"ipopt": fixtures.Peer("ipopt", *args), "fatrop": fixtures.Peer("fatrop", *args)}
        rows = []
        for _ in range(starts_per_system):
            x0 = np.array(sample())
            X0, U0 = np.tile(x0, (N + 1, 1)), np.zeros((N, m))
            sol = mpc.solve(x0, np.zeros(n))
            row = {
                "x0": x0.round(4).tolist(),
                "etmpc": {
                    "cost": sol.cost,
                    "status": sol.status.value,
                    "iterations": sol.iterations,
                    "seconds": median_time(lambda: mpc.solve(x0, np.zeros(n)), repeats),
                },
            }
            for pname, p in peers.items():
                J, _, _, ok = p.solve(x0, X0, U0, np.zeros(n))
                time.sleep(0.05)
                t = median_time(lambda: p.solve(x0, X0, U0, np.zeros(n)), repeats)
                row[pname] = {"cost": J, "success": ok, "seconds": t}
            rows.append(row)
        best = [
            min(r[p]["cost"] for p in ("ipopt", "fatrop") if r[p]["success"])
            if any(r[p]["success"] for p in ("ipopt", "fatrop"))
            else np.nan
            for r in rows
        ]
        med = {k: float(np.median([r[k]["seconds"] for r in rows])) for k in ("etmpc", "ipopt", "fatrop")}
        out[name] = {
            "starts": len(rows),
            "median_seconds": med,
            "ipopt_over_etmpc_median": med["ipopt"] / med["etmpc"],
            "fatrop_over_etmpc_median": med["fatrop"] / med["etmpc"],
            "etmpc_failed_where_ipopt_succeeded": sum(
                r["ipopt"]["success"] and r["etmpc"]["status"] != "converged" for r in rows
            ),
            "cost_equal_to_ipopt_1e-6": sum(
                abs(r["etmpc"]["cost"] - r["ipopt"]["cost"]) <= 1e-6 * abs(r["ipopt"]["cost"]) for r in rows
            ),
            "cost_at_most_best_peer_1e-6": sum(r["etmpc"]["cost"] <= b * (1 + 1e-6) for r, b in zip(rows, best)),
            "worst_time_over_fatrop": max(r["etmpc"]["seconds"] / r["fatrop"]["seconds"] for r in rows),
            "rows": rows,
        }
    return out


def _unicycle_problem():
    import casadi as ca

    s = paper.Setting()
    T = s.dt
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    f = ca.Function("unicycle", [x, u], [x + T * ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])])
    return f, s.mpc_options(), np.array(s.reference)


def paper_ocp_starts(n_random: int = 60) -> list:
    """The paper OCP's cold starts: 8 fixed and `n_random` random ones (x, y ∈ [−9, 9],
    θ ∈ [−π, π], seed 7)."""
    rng = np.random.default_rng(7)
    starts = [[0, 0, 0], [4, 7, 3], [9, -9, 1.5], [1, 1, 1], [-5, 2, -1], [6, 2, -1], [2, 6, 1], [-8, 8, -2]]
    starts += [[rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-np.pi, np.pi)] for _ in range(n_random)]
    return starts


def bench_paper_ocp(repeats: int, n_random: int):
    """The paper's OCP from 8 fixed and `n_random` random cold starts (zero inputs, states at
    x0; x, y ∈ [−9, 9], θ ∈ [−π, π], seed 7): etmpc against fatrop and IPOPT on the same NLP, and
    etmpc's `solve_multistart` (the cold start and 4 constant-input starts) beside them."""
    fixtures = _fixtures()
    f, setup, r = _unicycle_problem()
    N = setup["horizon"]
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **setup)
    args = _peer_args(f, setup, 3, 2)
    peers = {"ipopt": fixtures.Peer("ipopt", *args), "fatrop": fixtures.Peer("fatrop", *args)}
    starts = paper_ocp_starts(n_random)
    rows = []
    for x0 in starts:
        x0 = np.array(x0, float)
        X0, U0 = np.tile(x0, (N + 1, 1)), np.zeros((N, 2))
        sol = mpc.solve(x0, r)
        row = {
            "x0": x0.round(4).tolist(),
            "etmpc": {
                "cost": sol.cost,
                "status": sol.status.value,
                "iterations": sol.iterations,
                "seconds": median_time(lambda: mpc.solve(x0, r), repeats),
            },
        }
        multi = mpc.solve_multistart(x0, r)
        row["etmpc_multistart"] = {
            "cost": multi.cost,
            "status": multi.status.value,
            "seconds": median_time(lambda: mpc.solve_multistart(x0, r), max(1, repeats // 3)),
        }
        for name, p in peers.items():
            J, _, _, ok = p.solve(x0, X0, U0, r)
            row[name] = {"cost": J, "success": ok, "seconds": median_time(lambda: p.solve(x0, X0, U0, r), repeats)}
        rows.append(row)
    best = [min(r_[p]["cost"] for p in peers if r_[p]["success"]) for r_ in rows]
    multi_seconds = float(np.median([r_["etmpc_multistart"]["seconds"] for r_ in rows]))
    med = {k: float(np.median([r_[k]["seconds"] for r_ in rows])) for k in ("etmpc", "ipopt", "fatrop")}
    return {
        "starts": len(rows),
        "median_seconds": med,
        "fatrop_over_etmpc_median": med["fatrop"] / med["etmpc"],
        "ipopt_over_etmpc_median": med["ipopt"] / med["etmpc"],
        "slower_than_3x_fatrop": sum(r_["etmpc"]["seconds"] > 3 * r_["fatrop"]["seconds"] for r_ in rows),
        "cost_at_most_best_peer_1e-6": sum(r_["etmpc"]["cost"] <= b * (1 + 1e-6) for r_, b in zip(rows, best)),
        "fatrop_at_best_1e-6": sum(r_["fatrop"]["cost"] <= b * (1 + 1e-6) for r_, b in zip(rows, best)),
        "ipopt_at_best_1e-6": sum(r_["ipopt"]["cost"] <= b * (1 + 1e-6) for r_, b in zip(rows, best)),
        "etmpc_not_converged": sum(r_["etmpc"]["status"] != "converged" for r_ in rows),
        "multistart_median_seconds": multi_seconds,
        "fatrop_over_multistart_median": med["fatrop"] / multi_seconds,
        "multistart_at_best_1e-6": sum(r_["etmpc_multistart"]["cost"] <= b * (1 + 1e-6) for r_, b in zip(rows, best)),
        "etmpc_median_iterations": float(np.median([r_["etmpc"]["iterations"] for r_ in rows])),
        "rows": rows,
    }


def bench_paper_loop(steps: int = 60):
    """The paper's closed loop solved at every step (plant δ = 0.4, from the origin): etmpc's SQP
    warm-started from the shifted plan with its multipliers (at its default tol = 1e-8 and at
    tol = 1e-7), its RTI likewise, and fatrop and IPOPT warm-started from the same shifted primal
    guess (inputs and states, last row repeated). Each step's plan is also compared with a tol =
    1e-13 etmpc solve from the same guess (untimed): the input error says how accurate each
    solver's plan is, so that times are compared at equal accuracy."""
    fixtures = _fixtures()
    f, setup, r = _unicycle_problem()
    N = setup["horizon"]
    args = _peer_args(f, setup, 3, 2)
    plant = etmpc.Unicycle(dt=0.2, delta=0.4)
    out = {}

    def shift(X, U):
        return np.vstack([X[1:], X[-1:]]), np.vstack([U[1:], U[-1:]])

    exact = etmpc.MPC(etmpc.Unicycle(dt=0.2), **setup, tol=1e-13)
    for name in ("etmpc_sqp", "etmpc_sqp_tol_1e-7", "etmpc_rti", "fatrop", "ipopt"):
        x = np.zeros(3)
        states, times, iters, errors = [x], [], [], []
        if name.startswith("etmpc"):
            tol = 1e-7 if name.endswith("1e-7") else 1e-8
            mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **setup, tol=tol)
            mode = "rti" if name == "etmpc_rti" else "sqp"
            sol = mpc.solve(x, r)  # the first plan is a converged cold start for both modes
            u = sol.inputs[0]
            for k in range(steps):
                if k > 0:
                    guess = sol.shifted()
                    sol = mpc.solve(x, r, warm_start=guess, mode=mode)
                    times.append(median_time(lambda: mpc.solve(x, r, warm_start=guess, mode=mode), 3))
                    iters.append(sol.iterations)
                    errors.append(np.abs(sol.inputs - exact.solve(x, r, warm_start=guess).inputs).max())
                    u = sol.inputs[0]
                x = plant.f(x, u)
                states.append(x)
        else:
            peer = fixtures.Peer(name, *args)
            J, X, U, _ = peer.solve(x, np.tile(x, (N + 1, 1)), np.zeros((N, 2)), r)
            for k in range(steps):
                if k > 0:
                    Xg, Ug = shift(X, U)
                    J, X, U, _ = peer.solve(x, Xg, Ug, r)
                    times.append(median_time(lambda: peer.solve(x, Xg, Ug, r), 3))
                    guess = etmpc.WarmStart(inputs=Ug, states=Xg)
                    errors.append(np.abs(U - exact.solve(x, r, warm_start=guess).inputs).max())
                x = plant.f(x, U[0])
                states.append(x)
        states = np.array(states)
        out[name] = {
            "seconds_per_step_median": float(np.median(times)),
            "tracking_cost": float(np.sum((states - r) ** 2)),
            "input_error_median": float(np.median(errors)),
            "input_error_max": float(np.max(errors)),
        }
        if iters:
            out[name]["iterations_per_step_median"] = float(np.median(iters))
            out[name]["iterations_per_step_max"] = int(max(iters))
    t = {k: v["seconds_per_step_median"] for k, v in out.items()}
    out["fatrop_over_etmpc_sqp"] = t["fatrop"] / t["etmpc_sqp"]
    out["fatrop_over_etmpc_sqp_tol_1e-7"] = t["fatrop"] / t["etmpc_sqp_tol_1e-7"]
    out["ipopt_over_etmpc_sqp"] = t["ipopt"] / t["etmpc_sqp"]
    out["tracking_cost_rel_diff_etmpc_sqp_vs_fatrop"] = (
        out["etmpc_sqp"]["tracking_cost"] / out["fatrop"]["tracking_cost"] - 1
    )
    out["tracking_cost_rel_diff_etmpc_rti_vs_sqp"] = (
        out["etmpc_rti"]["tracking_cost"] / out["etmpc_sqp"]["tracking_cost"] - 1
    )
    return out


def bench_compensated_solve(repeats: int):
    """The compensated solve against the nominal one, same problem and starts (issue 23): the
    paper's unicycle with its pre-trained 400-sample window as g, cold from five starts and
    warm-started one step on (``Solution.shifted``), and a 4-zone thermal chain (linear: the
    nominal problem is one QP, with g an SQP). Reports time ratios and the model's share."""
    s = paper.Setting()
    mpc = paper.mpc(s)
    g = paper._learner(s)
    g.extend(*paper.pretraining_data(s))
    r = np.array(s.reference)

    def timed(x0, comp, warm=None):
        sol = mpc.solve(x0, r, compensator=comp, warm_start=warm)
        t = median_time(lambda: mpc.solve(x0, r, compensator=comp, warm_start=warm), repeats * 3)
        return t, sol

    rows = []
    for x0 in ([0, 0, 0], [4, 7, 3], [9, -9, 1.5], [1, 1, 1], [-5, 2, -1]):
        entry = {"x0": x0}
        for kind in ("cold", "warm"):
            times, sols = {}, {}
            for name, comp in (("nominal", None), ("compensated", g)):
                warm = None
                x = np.asarray(x0, float)
                if kind == "warm":
                    first = mpc.solve(x0, r, compensator=comp)
                    warm, x = first.shifted(None, 1), first.states[1]
                times[name], sols[name] = timed(x, comp, warm)
                time.sleep(PAUSE)
            entry[kind] = {
                "compensated_over_nominal": times["compensated"] / times["nominal"],
                "seconds": times,
                "iterations": {k: v.iterations for k, v in sols.items()},
                "model_share_compensated": sols["compensated"].model_time / sols["compensated"].solve_time,
            }
        rows.append(entry)

    # A 4-zone thermal chain, dt = 60 s: each zone exchanges heat with its neighbours and the
    # outside; heaters in zones 0 and 3. g learned from the plant's extra losses.
    n, a_out, a_nb, dt = 4, 2e-3, 5e-3, 60.0
    A = np.eye(n) * (1 - dt * (a_out + 2 * a_nb))
    for i in range(n - 1):
        A[i, i + 1] = A[i + 1, i] = dt * a_nb
    A[0, 0] += dt * a_nb
    A[-1, -1] += dt * a_nb
    B = np.zeros((n, 2))
    B[0, 0] = B[-1, 1] = dt * 1e-2
    thermal = etmpc.LinearSystem(A, B)
    tm = etmpc.MPC(
        thermal,
        horizon=20,
        Q=np.eye(n),
        R=0.1 * np.eye(2),
        P=np.eye(n),
        u_min=[0, 0],
        u_max=[10, 10],
        x_min=[-20] * n,
        x_max=[20] * n,
    )
    rng = np.random.default_rng(3)
    Zt = np.c_[rng.uniform(-10, 10, size=(300, n)), rng.uniform(0, 10, size=(300, 2))]
    Dt = -1e-3 * dt * np.tanh(Zt[:, :n] / 5.0)
    gt = etmpc.OnlineLSSVR(window=300, gamma=0.5, c=1e4, input_scale=[10] * n + [10, 10])
    gt.extend(Zt, Dt)
    x0t, rt = np.full(n, -5.0), np.zeros(n)
    t_nom = median_time(lambda: tm.solve(x0t, rt), repeats * 3)
    time.sleep(PAUSE)
    t_cmp = median_time(lambda: tm.solve(x0t, rt, compensator=gt), repeats * 3)
    sol = tm.solve(x0t, rt, compensator=gt)
    linear = {
        "compensated_over_nominal": t_cmp / t_nom,
        "seconds": {"nominal": t_nom, "compensated": t_cmp},
        "iterations": {"nominal": tm.solve(x0t, rt).iterations, "compensated": sol.iterations},
        "model_share_compensated": sol.model_time / sol.solve_time,
    }
    ratios = {k: float(np.median([row[k]["compensated_over_nominal"] for row in rows])) for k in ("cold", "warm")}
    return {"paper": rows, "paper_median_ratio": ratios, "thermal_4_zones": linear}


SECTIONS = (
    "lssvr",
    "mpc_cold_start",
    "paper_ocp",
    "paper_loop",
    "casadi_systems",
    "closed_loop_60_steps",
    "compensated_solve",
)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    ap.add_argument("--out", help="also write the JSON to this file")
    ap.add_argument("--only", nargs="+", choices=SECTIONS, help="run only these sections")
    args = ap.parse_args(argv)
    sections = set(args.only or SECTIONS)
    rep = 3 if args.quick else 9
    rng = np.random.default_rng(0)
    try:
        from threadpoolctl import threadpool_info

        blas = [{k: i.get(k) for k in ("internal_api", "num_threads", "architecture")} for i in threadpool_info()]
    except ImportError:
        blas = None
    result = {
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "sklearn": sklearn.__version__,
            "etmpc": etmpc.__version__,
            "blas": blas,
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        },
    }
    if "lssvr" in sections:
        result["fit"] = [bench_fit(rng, n, rep) for n in (500, 2000)]
        result["window_step"] = [bench_window(rng, w, 40 if args.quick else 200) for w in (500, 2000)]
        result["predict_one"] = [bench_predict_one(rng, n, rep) for n in (500, 2000)]
    runs = {
        "mpc_cold_start": lambda: bench_mpc(rep),
        "paper_ocp": lambda: bench_paper_ocp(rep, 12 if args.quick else 60),
        "paper_loop": bench_paper_loop,
        "casadi_systems": lambda: bench_casadi_systems(6 if args.quick else 30, rep),
        "closed_loop_60_steps": bench_loop,
        "compensated_solve": lambda: bench_compensated_solve(rep),
    }
    for key, run in runs.items():
        if key in sections:
            try:
                result[key] = run()
            except ImportError as exc:  # casadi and do-mpc are in the bench extras
                result[key] = f"skipped: {exc}"
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
