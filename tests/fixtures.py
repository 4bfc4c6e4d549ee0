"""The MPC's problem as a CasADi NLP, for IPOPT and fatrop as independent solvers (tests and
benches/compare.py). Stage-ordered multiple shooting, as DESIGN.md sets the peers up:
w = [x0, u0, x1, u1, …, xN], dynamics x_{k+1} − f(x_k, u_k) = 0, x0 fixed by its bounds."""

from __future__ import annotations

import numpy as np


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
