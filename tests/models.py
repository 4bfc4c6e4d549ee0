"""CasADi models beyond the paper's unicycle, shared by the tests and benches/compare.py."""

from __future__ import annotations

import numpy as np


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
