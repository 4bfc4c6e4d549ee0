"""Fixtures the tests and the benches share: one module, so that no set-up is written twice.

* The paper's unicycle MPC: :func:`etmpc.experiments.paper.mpc` and
  ``paper.Setting().mpc_options()`` own it (N = 20, Q = 2I, R = 0.5I, P = I, |v|, |ω| ≤ 2,
  |r^x|, |r^y| ≤ 10); ``UNICYCLE`` below is those options, for systems other than the built-in.
* ``PythonUnicycle``: the same unicycle written in Python, with its exact second derivatives.
* CasADi models beyond the paper's unicycle (``cartpole``, ``bicycle``), with their MPC set-ups.
* The MPC's problem as a CasADi NLP (``ocp_nlp``) and ``Peer``, IPOPT or fatrop on it as
  independent solvers. Stage-ordered multiple shooting, as DESIGN.md sets the peers up:
  w = [x0, u0, x1, u1, …, xN], dynamics x_{k+1} − f(x_k, u_k) = 0, x0 fixed by its bounds.
* What a figure draws: ``png_size`` (a written PNG's pixels), ``has_line`` and ``by_gid`` (the
  data of an axis' lines), so that plot tests check the data drawn, not a file's size.

CasADi is imported only by the functions that need it. The tests import this module by name
(pytest puts tests/ on the path); ``benches/compare.py`` loads this one file by its path.
"""

from __future__ import annotations

import numpy as np

from etmpc.experiments import paper

UNICYCLE = paper.Setting().mpc_options()
"""The paper's MPC arguments besides the system (``MPC(system, **UNICYCLE)``)."""


def paper_lssvr():
    """An LSSVR (γ = 0.2, c = 1e4) of the paper's pre-training data: a native compensator of the
    paper's problem."""
    import etmpc

    Z, D = paper.pretraining_data(paper.Setting())
    return etmpc.LSSVR(gamma=0.2, c=1e4).fit(Z, D)


class PythonUnicycle:
    """The paper's unicycle written in Python, with its exact second derivatives."""

    nx, nu, dt = 3, 2, 0.2

    def f(self, x, u):
        return x + self.dt * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])

    def jacobians(self, x, u):
        t, (s, c) = self.dt, (np.sin(x[2]), np.cos(x[2]))
        return np.array([[1, 0, -t * u[0] * s], [0, 1, t * u[0] * c], [0, 0, 1]]), np.array(
            [[t * c, 0], [t * s, 0], [0, t]]
        )

    def hessian(self, x, u, lam):
        t, (s, c) = self.dt, (np.sin(x[2]), np.cos(x[2]))
        H = np.zeros((5, 5))
        H[2, 2] = -t * u[0] * (lam[0] * c + lam[1] * s)
        H[2, 3] = H[3, 2] = t * (-lam[0] * s + lam[1] * c)
        return H


# --- CasADi models ---------------------------------------------------------------------------


def cartpole_ode(x, u, mc=1.0, mp=0.1, length=0.5, g=9.81):
    """ẋ of a cart-pole, x = (p, θ, ṗ, θ̇) with θ = 0 upright (open-loop unstable), u the force."""
    import casadi as ca

    th, v, w = x[1], x[2], x[3]
    s, c = ca.sin(th), ca.cos(th)
    den = mc + mp * s**2
    acc = (u[0] + mp * s * (length * w**2 - g * c)) / den
    alpha = (-u[0] * c - mp * length * w**2 * c * s + (mc + mp) * g * s) / (length * den)
    return ca.vertcat(v, w, acc, alpha)


def cartpole(dt=0.05, substeps=2, jit=False, **params):
    """The cart-pole from its ODE (RK4), with its MPC set-up: N = 40, |u| ≤ 20, |p| ≤ 2."""
    import casadi as ca

    import etmpc

    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    system = etmpc.CasadiSystem.from_ode(
        x, u, cartpole_ode(x, u, **params), dt=dt, method="rk4", substeps=substeps, jit=jit
    )
    Q = np.diag([1.0, 10.0, 0.1, 0.1])
    setup = dict(
        horizon=40,
        Q=Q,
        R=np.array([[0.01]]),
        P=10 * Q,
        u_min=[-20],
        u_max=[20],
        x_min=[-2, -np.inf, -np.inf, -np.inf],
        x_max=[2, np.inf, np.inf, np.inf],
    )
    return system, setup


def bicycle(dt=0.1, wheelbase=2.5, jit=False):
    """A kinematic bicycle in discrete time (forward Euler), x = (p_x, p_y, ψ, v), u = (a, δ),
    with its MPC set-up: N = 30, |a| ≤ 3, |δ| ≤ 0.5, |v| ≤ 10, a 40 m square."""
    import casadi as ca

    import etmpc

    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    psi, v = x[2], x[3]
    x_next = x + dt * ca.vertcat(v * ca.cos(psi), v * ca.sin(psi), v * ca.tan(u[1]) / wheelbase, u[0])
    system = etmpc.CasadiSystem(x, u, x_next, jit=jit)
    setup = dict(
        horizon=30,
        Q=np.diag([1.0, 1.0, 0.5, 0.1]),
        R=np.diag([0.1, 1.0]),
        P=np.diag([10.0, 10.0, 5.0, 1.0]),
        u_min=[-3, -0.5],
        u_max=[3, 0.5],
        x_min=[-20, -20, -np.inf, -10],
        x_max=[20, 20, np.inf, 10],
    )
    return system, setup


# --- peers: the MPC's problem as a CasADi NLP --------------------------------------------------


def ocp_nlp(f, n, m, N, Q, R, P, u_min, u_max, x_min, x_max, terminal_alpha=None):
    """An NLP over w with parameters p = (x0, x_ref (N+1)·n, u_ref N·m); returns the dict for
    ``nlpsol`` and functions to build bounds and initial guesses. ``f`` maps (x, u) → x⁺ (a
    CasADi Function or a function of SX)."""
    import casadi as ca

    xs = [ca.SX.sym(f"x{k}", n) for k in range(N + 1)]
    us = [ca.SX.sym(f"u{k}", m) for k in range(N)]
    x0 = ca.SX.sym("x0p", n)
    xr = ca.SX.sym("xr", n, N + 1)
    ur = ca.SX.sym("ur", m, max(N, 1))
    w, g, J = [], [], 0
    for k in range(N):
        w += [xs[k], us[k]]
        ex, eu = xs[k] - xr[:, k], us[k] - ur[:, k]
        J += ca.mtimes([ex.T, Q, ex]) + ca.mtimes([eu.T, R, eu])
        g.append(xs[k + 1] - f(xs[k], us[k]))
    w.append(xs[N])
    eN = xs[N] - xr[:, N]
    J += ca.mtimes([eN.T, P, eN])
    n_eq = n * N
    if terminal_alpha is not None:
        g.append(ca.mtimes([eN.T, P, eN]))
    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": ca.vertcat(x0, ca.vec(xr), ca.vec(ur))}

    def bounds(x0_val):
        lbx, ubx = [], []
        for k in range(N):
            lo, hi = (x0_val, x0_val) if k == 0 else (x_min, x_max)
            lbx += list(lo) + list(u_min)
            ubx += list(hi) + list(u_max)
        lbx += list(x_min)
        ubx += list(x_max)
        lbg = [0.0] * n_eq + ([-np.inf] if terminal_alpha is not None else [])
        ubg = [0.0] * n_eq + ([terminal_alpha] if terminal_alpha is not None else [])
        return dict(lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)

    def guess(X, U):
        """w from states (N+1, n) and inputs (N, m)."""
        parts = []
        for k in range(N):
            parts += [X[k], U[k]]
        parts.append(X[N])
        return np.concatenate(parts)

    def params(x0_val, x_ref, u_ref):
        x_ref = np.broadcast_to(np.asarray(x_ref, float), (N + 1, n))
        u_ref = np.broadcast_to(np.asarray(u_ref, float), (N, m))
        return np.concatenate([np.asarray(x0_val, float), x_ref.reshape(-1), u_ref.reshape(-1)])

    def split(wv):
        """(X (N+1, n), U (N, m)) from w."""
        wv = np.asarray(wv).reshape(-1)
        X = np.array([wv[k * (n + m) : k * (n + m) + n] for k in range(N + 1)])
        U = np.array([wv[k * (n + m) + n : (k + 1) * (n + m)] for k in range(N)])
        return X, U

    return nlp, bounds, guess, params, split, n_eq


class Peer:
    """One nlpsol built once ("ipopt" or "fatrop"), solved from a given guess."""

    def __init__(self, solver, f, n, m, N, Q, R, P, u_min, u_max, x_min, x_max, terminal_alpha=None, tol=1e-8):
        import casadi as ca

        nlp, self._bounds, self._guess, self._params, self.split, n_eq = ocp_nlp(
            f, n, m, N, Q, R, P, u_min, u_max, x_min, x_max, terminal_alpha
        )
        if solver == "ipopt":
            opts = {"print_time": False, "ipopt": {"print_level": 0, "tol": tol, "sb": "yes"}}
        else:
            opts = {
                "print_time": False,
                "structure_detection": "auto",
                "equality": [True] * n_eq + [False] * (terminal_alpha is not None),
                "fatrop": {"print_level": 0, "tol": tol},
            }
        self.solver = ca.nlpsol("peer", solver, nlp, opts)

    def solve(self, x0, X, U, x_ref, u_ref=0.0):
        """(cost, X, U, success) from the guess (X, U)."""
        out = self.solver(x0=self._guess(X, U), p=self._params(x0, x_ref, u_ref), **self._bounds(x0))
        X, U = self.split(out["x"].full())
        return float(out["f"]), X, U, bool(self.solver.stats()["success"])


def png_size(path):
    """(width, height) in pixels of a PNG file, from its header; raises on anything else."""
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", f"{path} is not a PNG"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def lines_of(ax):
    """The (x, y) data of every Line2D of an axis, as float arrays."""
    return [(np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)) for ln in ax.get_lines()]


def has_line(ax, x, y):
    """Whether the axis draws a line with exactly this data (NaN matching NaN)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return any(
        a.shape == x.shape and b.shape == y.shape and np.array_equal(a, x, equal_nan=True)
        and np.array_equal(b, y, equal_nan=True)
        for a, b in lines_of(ax)
    )  # fmt: skip


def by_gid(ax, gid):
    """The line of an axis with this gid."""
    found = [ln for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(found) == 1, f"{len(found)} lines with gid {gid!r}"
    return np.asarray(found[0].get_xdata(), float), np.asarray(found[0].get_ydata(), float)
