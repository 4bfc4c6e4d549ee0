"""Small systems for the tests of the relative κ, calibrate_kappa and the run-time assumption
checks (tests/test_kappa_rel.py, tests/test_calibrate_search.py, tests/test_assumptions.py).

Each builder returns a :class:`Setup`: a model, a plant that differs from it, the MPC, the
constants over a box around r* (raw κ = 1 and, for the default path, the relative κ), the
nominal disturbance bound γ (the largest ‖d‖ of the pre-training data) and a controller factory
like the examples'. The pendulum is the example's; the double integrator with drag and the
thermal model were used to choose DEFAULT_KAPPA_REL; the Van der Pol oscillator was held out
of that choice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

import etmpc

SIGMA = 0.5


@dataclass
class Setup:
    model: Any
    plant: Any
    mpc: Any
    consts: Any
    """Raw κ = 1 (``with_kappa`` / ``with_kappa_rel`` give the others)."""
    gamma: float
    x0: np.ndarray
    ref: np.ndarray
    steps: int
    Z: np.ndarray
    D: np.ndarray
    learner: Callable
    box: tuple

    def constants(self, kappa=None, kappa_rel=None):
        """Raw κ, relative ν, or (neither) the default: the relative DEFAULT_KAPPA_REL."""
        if kappa is not None:
            return self.consts.with_kappa(kappa)
        return self.consts.with_kappa_rel(etmpc.bounds.DEFAULT_KAPPA_REL if kappa_rel is None else kappa_rel)

    def controller(self, kind, kappa=None, kappa_rel=None, **options):
        c = self.constants(kappa, kappa_rel)
        if kind == "periodic_mpc":
            return etmpc.EventTriggeredMPC(self.mpc, etmpc.PeriodicTrigger(), name=kind)
        trig = c.paper_trigger(sigma=SIGMA, bound=self.gamma)
        learned = {} if kind == "standard_etmpc" else {"learner": self.learner(), "pretrain": (self.Z, self.D)}
        return etmpc.EventTriggeredMPC(self.mpc, trig, constants=c, name=kind, **learned, **options)

    def run(self, kind, kappa=None, kappa_rel=None, **options):
        ctrl = self.controller(kind, kappa, kappa_rel, **options)
        return etmpc.simulate(self.plant, ctrl, self.x0, self.steps, self.ref)


def setup(model, plant, box, u_max, Q, R, P, horizon, mpc_box, x0, ref, steps, scale, samples=300) -> Setup:
    n = len(box[0])
    u_lo = [-u for u in u_max]
    mpc = etmpc.MPC(model, horizon=horizon, Q=Q, R=R, P=P, u_min=u_lo, u_max=u_max, x_min=mpc_box[0],
                    x_max=mpc_box[1], max_iter=30)  # fmt: skip
    rng = np.random.default_rng(0)
    Z = rng.uniform([*box[0], *u_lo], [*box[1], *u_max], size=(samples, n + len(u_max)))
    D = np.array([np.asarray(plant.f(z[:n], z[n:])) - np.asarray(model.f(z[:n], z[n:])) for z in Z])

    def learner():
        return etmpc.OnlineLSSVR(window=samples, gamma=0.5, c=1e4, input_scale=scale)

    g = learner()
    g.extend(Z, D)
    consts = etmpc.Constants.compute(model, Q=Q, R=R, P=P, x_min=box[0], x_max=box[1], u_min=u_lo, u_max=u_max,
                                     reference=ref, horizon=horizon, compensator=g, lg="sampled", lg_samples=Z,
                                     kappa=1.0)  # fmt: skip
    gamma = float(np.max(np.linalg.norm(D, axis=1)))
    return Setup(model, plant, mpc, consts, gamma, np.asarray(x0, float), np.asarray(ref, float), steps, Z, D,
                 learner, box)  # fmt: skip


def _ode(x, u, xdot, dt):
    return etmpc.CasadiSystem.from_ode(x, u, xdot, dt=dt, method="rk4")


def pendulum_model(mass, friction):
    """θ = 0 upright (examples/pendulum.py): θ̈ = (g/l) sin θ − friction θ̇/(m l²) + u/(m l²), l = 0.5."""
    import casadi as ca

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    length = 0.5
    xdot = ca.vertcat(
        x[1], 9.81 / length * ca.sin(x[0]) - friction * x[1] / (mass * length**2) + u[0] / (mass * length**2)
    )
    return _ode(x, u, xdot, 0.05)


def pendulum(steps=80) -> Setup:
    """The example's inverted pendulum: plant 30 % heavier with friction, constants over |θ| ≤ 0.4."""
    return setup(pendulum_model(1.0, 0.0), pendulum_model(1.3, 0.2), ([-0.4, -3.0], [0.4, 3.0]), [3.0],
                 np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([50.0, 5.0]), 20, ([-1.0, -6.0], [1.0, 6.0]),
                 [0.25, 0.0], [0.0, 0.0], steps, [0.4, 3.0, 3.0])  # fmt: skip


def drag(steps=80) -> Setup:
    """A double integrator with quadratic drag, v̇ = b u − c v√(v² + 0.01); the plant has 50 % more
    drag and 15 % less gain."""
    import casadi as ca

    def model(c, gain):
        x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
        return _ode(x, u, ca.vertcat(x[1], gain * u[0] - c * x[1] * ca.sqrt(x[1] ** 2 + 0.01)), 0.1)

    return setup(model(0.3, 1.0), model(0.45, 0.85), ([-3.0, -3.0], [3.0, 3.0]), [2.0], np.diag([1.0, 0.5]),
                 np.array([[0.1]]), np.diag([10.0, 5.0]), 20, ([-5.0, -5.0], [5.0, 5.0]), [2.0, 0.0], [0.0, 0.0],
                 steps, [3.0, 3.0, 2.0])  # fmt: skip


def thermal(steps=80) -> Setup:
    """Two thermal nodes (room, wall) around a set point with a heater, dt = 60 s; the plant loses
    30 % more heat and its heater is 20 % weaker (a stable, linear plant)."""
    dt = 60.0

    def model(loss, gain):
        A = [[1 - dt * (0.002 + 0.001 * loss), dt * 0.002], [dt * 0.001, 1 - dt * (0.001 + 0.0005 * loss)]]
        return etmpc.LinearSystem(A, [[dt * 0.01 * gain], [0.0]])

    return setup(model(1.0, 1.0), model(1.3, 0.8), ([-5.0, -5.0], [5.0, 5.0]), [1.0], np.diag([1.0, 0.1]),
                 np.array([[1.0]]), np.diag([5.0, 0.5]), 20, ([-10.0, -10.0], [10.0, 10.0]), [-4.0, -2.0],
                 [0.0, 0.0], steps, [5.0, 5.0, 1.0])  # fmt: skip


def vanderpol(steps=80) -> Setup:
    """The Van der Pol oscillator, ẍ = μ(1 − x²)ẋ − x + u, μ = 1 in the model and 1.4 in the plant,
    regulated to 0 (held out of the choice of DEFAULT_KAPPA_REL)."""
    import casadi as ca

    def model(mu):
        x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
        return _ode(x, u, ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0] + u[0]), 0.1)

    return setup(model(1.0), model(1.4), ([-2.5, -3.0], [2.5, 3.0]), [2.0], np.eye(2), np.array([[0.1]]),
                 np.diag([10.0, 10.0]), 20, ([-4.0, -5.0], [4.0, 5.0]), [1.5, 0.5], [0.0, 0.0], steps,
                 [2.5, 3.0, 2.0])  # fmt: skip


def pendulum_swing_up(steps=120) -> Setup:
    """The pendulum from hanging (θ = π − 0.1) to upright with |u| ≤ 8: the constants hold over
    |θ| ≤ 0.5 only, the MPC's box is |θ| ≤ 2π."""
    return setup(pendulum_model(1.0, 0.0), pendulum_model(1.3, 0.2), ([-0.5, -3.0], [0.5, 3.0]), [8.0],
                 np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([50.0, 5.0]), 20,
                 ([-2 * np.pi, -15.0], [2 * np.pi, 15.0]), [np.pi - 0.1, 0.0], [0.0, 0.0], steps,
                 [0.5, 3.0, 8.0])  # fmt: skip


def cartpole_model(pole_mass, length, cart_mass=1.0):
    """examples/cartpole.py's cart-pole, θ = 0 upright."""
    import casadi as ca

    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    s, c = ca.sin(x[1]), ca.cos(x[1])
    den = cart_mass + pole_mass * s**2
    acc = (u[0] + pole_mass * s * (length * x[3] ** 2 - 9.81 * c)) / den
    alpha = (-u[0] * c - pole_mass * length * x[3] ** 2 * c * s + (cart_mass + pole_mass) * 9.81 * s) / (length * den)
    return _ode(x, u, ca.vertcat(x[2], x[3], acc, alpha), 0.05)


def cartpole_swing_up(steps=100) -> Setup:
    """The cart-pole from hanging (θ = π) with the plant's pole 30 % heavier, |F| ≤ 30, N = 30; the
    constants hold over |θ| ≤ 0.5 around upright."""
    return setup(cartpole_model(0.2, 0.5), cartpole_model(0.26, 0.5), ([-1.5, -0.5, -3.0, -3.0], [1.5, 0.5, 3.0, 3.0]),
                 [30.0], np.diag([1.0, 20.0, 0.1, 0.5]), np.array([[0.01]]), np.diag([10.0, 200.0, 1.0, 5.0]), 30,
                 ([-3.0, -2 * np.pi, -10.0, -20.0], [3.0, 2 * np.pi, 10.0, 20.0]), [0.0, np.pi, 0.0, 0.0],
                 np.zeros(4), steps, [1.5, 0.5, 3.0, 3.0, 30.0], samples=500)  # fmt: skip
