"""A suite of nonlinear optimal control problems for the SQP, each with 20 cold starts: etmpc
with default settings against fatrop and IPOPT (CasADi nlpsol) on the same stage-ordered NLP
from the same initial guess (states at x0, zero inputs).

    python benches/ocp_suite.py [--quick] [--only NAME ...] [--out FILE]

The problems (N from 20 to 40): a cart-pole swing-up from hanging (|F| ≤ 80, Q with entries
1e3), the paper's unicycle, a cart-pole balance and a kinematic bicycle (the benches' CasADi
systems), a torque-limited pendulum swing-up that must pump, a planar quadrotor with a tilt
bound, an exothermic CSTR with a temperature box, and a Van der Pol oscillator with a bounded
input. The line search's constants were tuned on the first four; the last four were run while
choosing between variants but did not decide the choice (every variant tried gave them the same
medians), so they are the nearest to held-out cases here.

Every time is the median of repeated solves of one start; a problem's ratio is the ratio of the
medians over its starts. "at best" counts the starts whose cost is within 1e-6 (relative) of the
lower of the two peers' costs. "full steps" is the same SQP without a line search: its median
iterations over the starts where it converges, against the default's on the same starts.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import time

import numpy as np

import etmpc
from etmpc.experiments import paper

FREE = 1e20  # a bound that is no bound (the peers' NLP needs finite numbers; etmpc drops it)


def _fixtures():
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures.py")
    spec = importlib.util.spec_from_file_location("etmpc_suite_fixtures", path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _ode(nx, nu, rhs, dt):
    import casadi as ca

    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    return etmpc.CasadiSystem.from_ode(x, u, rhs(x, u), dt=dt, method="rk4")


def swingup(fx, rng):
    system = _ode(4, 1, fx.cartpole_ode, 0.05)
    Q = np.diag([1e3, 1e3, 1.0, 1.0])
    setup = dict(
        horizon=20, Q=Q, R=np.array([[1e-2]]), P=Q, u_min=[-80], u_max=[80], x_min=[-FREE] * 4, x_max=[FREE] * 4
    )
    starts = [np.array([0.0, np.pi, 0.0, 0.0]) + rng.normal(scale=0.1, size=4) for _ in range(20)]
    return system, setup, starts, np.zeros(4)


def unicycle(fx, rng):
    s = paper.Setting()
    starts = [np.array([rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-np.pi, np.pi)]) for _ in range(20)]
    return etmpc.Unicycle(dt=s.dt), s.mpc_options(), starts, np.array(s.reference)


def cartpole(fx, rng):
    system, setup = fx.cartpole()
    starts = [
        np.array([rng.uniform(-1, 1), rng.uniform(-0.6, 0.6), rng.uniform(-0.5, 0.5), rng.uniform(-1, 1)])
        for _ in range(20)
    ]
    return system, setup, starts, np.zeros(4)


def bicycle(fx, rng):
    system, setup = fx.bicycle()
    starts = [
        np.array([rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(-np.pi, np.pi), rng.uniform(0, 6)])
        for _ in range(20)
    ]
    return system, setup, starts, np.zeros(4)


def pendulum(fx, rng):
    import casadi as ca

    system = _ode(2, 1, lambda x, u: ca.vertcat(x[1], -9.81 * ca.sin(x[0]) - 0.1 * x[1] + u[0]), 0.1)
    Q = np.diag([10.0, 0.1])
    setup = dict(
        horizon=40, Q=Q, R=np.array([[1e-2]]), P=10 * Q, u_min=[-4], u_max=[4], x_min=[-FREE] * 2, x_max=[FREE] * 2
    )
    starts = [rng.normal(scale=0.2, size=2) for _ in range(20)]
    return system, setup, starts, np.array([np.pi, 0.0])


def quadrotor(fx, rng):
    import casadi as ca

    m, inertia, arm, g = 1.0, 0.02, 0.2, 9.81

    def rhs(x, u):
        thrust = u[0] + u[1] + m * g
        return ca.vertcat(
            x[3], x[4], x[5], -thrust * ca.sin(x[2]) / m, thrust * ca.cos(x[2]) / m - g, arm * (u[0] - u[1]) / inertia
        )

    system = _ode(6, 2, rhs, 0.05)
    Q = np.diag([10, 10, 1, 1, 1, 0.1])
    tilt = [FREE, FREE, 1.2, FREE, FREE, FREE]
    setup = dict(
        horizon=30, Q=Q, R=0.1 * np.eye(2), P=Q, u_min=[-4.5, -4.5], u_max=[6, 6], x_min=[-v for v in tilt], x_max=tilt
    )
    starts = [np.array([rng.uniform(-3, 3), rng.uniform(-2, 2), rng.uniform(-0.5, 0.5), 0, 0, 0]) for _ in range(20)]
    return system, setup, starts, np.zeros(6)


def cstr(fx, rng):
    import casadi as ca

    def rhs(x, u):
        rate = 0.5 * ca.exp(2.0 * (x[1] - 1.0) / x[1])
        return ca.vertcat(1.0 - x[0] - rate * x[0], 1.0 - x[1] + 0.3 * rate * x[0] - u[0] * (x[1] - 0.8))

    system = _ode(2, 1, rhs, 0.2)
    Q = np.diag([10.0, 10.0])
    setup = dict(
        horizon=25, Q=Q, R=np.array([[0.1]]), P=Q, u_min=[0.0], u_max=[3.0], x_min=[0.0, 0.85], x_max=[1.0, 1.6]
    )
    starts = [np.array([rng.uniform(0.2, 0.9), rng.uniform(0.95, 1.4)]) for _ in range(20)]
    return system, setup, starts, np.array([0.5, 1.05])


def vanderpol(fx, rng):
    import casadi as ca

    system = _ode(2, 1, lambda x, u: ca.vertcat(x[1], (1 - x[0] ** 2) * x[1] - x[0] + u[0]), 0.1)
    setup = dict(
        horizon=30,
        Q=np.eye(2),
        R=np.array([[0.1]]),
        P=np.eye(2),
        u_min=[-1],
        u_max=[1],
        x_min=[-FREE] * 2,
        x_max=[FREE] * 2,
    )
    starts = [rng.uniform(-3, 3, size=2) for _ in range(20)]
    return system, setup, starts, np.zeros(2)


PROBLEMS = {
    "cartpole_swingup": swingup,
    "unicycle": unicycle,
    "cartpole_balance": cartpole,
    "bicycle": bicycle,
    "pendulum_swingup": pendulum,
    "quadrotor": quadrotor,
    "cstr": cstr,
    "vanderpol": vanderpol,
}
HELD_OUT = ("pendulum_swingup", "quadrotor", "cstr", "vanderpol")


def _casadi_f(system):
    """The discrete dynamics as a CasADi function for the peers' NLP."""
    import casadi as ca

    if isinstance(system, etmpc.CasadiSystem):
        return system._f
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    dt = system.dt
    return ca.Function("unicycle", [x, u], [x + dt * ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])])


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run_problem(name, repeats, fx):
    system, setup, starts, r = PROBLEMS[name](fx, np.random.default_rng(list(PROBLEMS).index(name)))
    n, m, N = system.nx, system.nu, setup["horizon"]
    keys = ("Q", "R", "P", "u_min", "u_max", "x_min", "x_max")
    peers = {s: fx.Peer(s, _casadi_f(system), n, m, N, *(setup[k] for k in keys)) for s in ("ipopt", "fatrop")}
    mpc = etmpc.MPC(system, **setup)
    full = etmpc.MPC(system, **setup, line_search=False)
    rows = []
    for x0 in starts:
        X0, U0 = np.tile(x0, (N + 1, 1)), np.zeros((N, m))
        sol, plain = mpc.solve(x0, r), full.solve(x0, r)
        row = {
            "etmpc": {"cost": sol.cost, "status": sol.status.value, "iterations": sol.iterations},
            "full_steps": {"status": plain.status.value, "iterations": plain.iterations},
        }
        row["etmpc"]["seconds"] = _median_time(lambda: mpc.solve(x0, r), repeats)
        for pname, p in peers.items():
            J, _, _, ok = p.solve(x0, X0, U0, r)
            time.sleep(0.05)  # let spinning BLAS threads park
            row[pname] = {"cost": J, "success": ok, "seconds": _median_time(lambda: p.solve(x0, X0, U0, r), repeats)}
        rows.append(row)
    best = [min([r_[p]["cost"] for p in peers if r_[p]["success"]] or [np.nan]) for r_ in rows]
    med = {k: float(np.median([r_[k]["seconds"] for r_ in rows])) for k in ("etmpc", "ipopt", "fatrop")}
    converged = [r_ for r_ in rows if r_["full_steps"]["status"] == "converged"]
    at = {k: sum(r_[k]["cost"] <= b * (1 + 1e-6) for r_, b in zip(rows, best)) for k in ("etmpc", "ipopt", "fatrop")}
    return {
        "starts": len(rows),
        "held_out": name in HELD_OUT,
        "median_seconds": med,
        "fatrop_over_etmpc": med["fatrop"] / med["etmpc"],
        "ipopt_over_etmpc": med["ipopt"] / med["etmpc"],
        "at_best_1e-6": at,
        "etmpc_not_converged": sum(r_["etmpc"]["status"] != "converged" for r_ in rows),
        "etmpc_median_iterations": float(np.median([r_["etmpc"]["iterations"] for r_ in rows])),
        "full_steps_converged": len(converged),
        "iterations_where_full_steps_converge": {
            "default": float(np.median([r_["etmpc"]["iterations"] for r_ in converged])) if converged else None,
            "full_steps": float(np.median([r_["full_steps"]["iterations"] for r_ in converged])) if converged else None,
        },
        "rows": rows,
    }


def run(repeats=5, only=None):
    fx = _fixtures()
    return {name: run_problem(name, repeats, fx) for name in (only or PROBLEMS)}


def summary(result):
    """One line per problem: the ratios, how often each solver reached the best minimum, and the
    iteration counts against full steps."""
    lines = []
    for name, p in result.items():
        it = p["iterations_where_full_steps_converge"]
        lines.append(
            f"{name:17s} fatrop/etmpc {p['fatrop_over_etmpc']:5.2f}  ipopt/etmpc {p['ipopt_over_etmpc']:5.2f}  "
            f"at best etmpc {p['at_best_1e-6']['etmpc']:2d} fatrop {p['at_best_1e-6']['fatrop']:2d} "
            f"ipopt {p['at_best_1e-6']['ipopt']:2d} /{p['starts']}  iterations {it['default']} vs full steps "
            f"{it['full_steps']} ({p['full_steps_converged']} converge){'  [held out]' if p['held_out'] else ''}"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one timing repeat (a smoke run)")
    ap.add_argument("--only", nargs="+", choices=list(PROBLEMS), help="run only these problems")
    ap.add_argument("--out", help="also write the JSON to this file")
    args = ap.parse_args(argv)
    result = run(1 if args.quick else 5, args.only)
    print(summary(result))
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
