"""A cart-pole (4 states, open-loop unstable) whose plant's pole is 50 % heavier and 20 % longer
than the model's, under the event-triggered MPC with and without a learned compensator.

    python examples/cartpole.py [--steps 60] [--out results/cartpole]

Writes cartpole.png (the runs overlaid) and summary.json, and prints a table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np

import etmpc

DT, N = 0.05, 25
X_BOX = ([-1.5, -0.4, -3.0, -3.0], [1.5, 0.4, 3.0, 3.0])  # p, θ (0 upright), ṗ, θ̇
U_MAX = 15.0


def cartpole(pole_mass: float, length: float, cart_mass: float = 1.0):
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    s, c = ca.sin(x[1]), ca.cos(x[1])
    den = cart_mass + pole_mass * s**2
    acc = (u[0] + pole_mass * s * (length * x[3] ** 2 - 9.81 * c)) / den
    alpha = (-u[0] * c - pole_mass * length * x[3] ** 2 * c * s + (cart_mass + pole_mass) * 9.81 * s) / (length * den)
    return etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(x[2], x[3], acc, alpha), dt=DT, method="rk4")


def setup() -> SimpleNamespace:
    """The model, plant, MPC, constants, learner and controllers of this example (main runs them;
    benches/triggers.py reuses them with the default κ)."""
    model, plant = cartpole(0.2, 0.5), cartpole(0.3, 0.6)
    Q, R, P = np.diag([1.0, 20.0, 0.1, 0.5]), np.array([[0.01]]), np.diag([10.0, 200.0, 1.0, 5.0])
    mpc = etmpc.MPC(
        model,
        horizon=N,
        Q=Q,
        R=R,
        P=P,
        u_min=[-U_MAX],
        u_max=[U_MAX],
        x_min=[-2.0, -1.0, -6.0, -8.0],
        x_max=[2.0, 1.0, 6.0, 8.0],
        max_iter=30,
    )
    ref, x0 = np.zeros(4), np.array([0.5, 0.15, 0.0, 0.0])

    # The compensator learns d = plant − model, pre-trained on samples over the box.
    rng = np.random.default_rng(0)
    Z = rng.uniform([*X_BOX[0], -U_MAX], [*X_BOX[1], U_MAX], size=(500, 5))
    D = np.array([plant.f(z[:4], z[4:]) - model.f(z[:4], z[4:]) for z in Z])
    scale = [1.5, 0.4, 3.0, 3.0, U_MAX]

    def learner():
        return etmpc.OnlineLSSVR(window=500, gamma=0.3, c=1e4, input_scale=scale)

    g = learner()
    g.extend(Z, D)
    consts = etmpc.Constants.compute(
        model,
        Q=Q,
        R=R,
        P=P,
        x_min=X_BOX[0],
        x_max=X_BOX[1],
        u_min=[-U_MAX],
        u_max=[U_MAX],
        reference=ref,
        horizon=N,
        compensator=g,
        lg="sampled",
        lg_samples=Z,
    )
    gamma = float(np.max(np.linalg.norm(D, axis=1)))

    def controller(kind, kappa=None, safety=True):
        # kappa None: the constants' own κ, the default relative one (DEFAULT_KAPPA_REL)
        c = consts if kappa is None else consts.with_kappa(kappa)
        if kind == "periodic_mpc":
            return etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), name=kind, safety_box=X_BOX)
        trig = c.paper_trigger(sigma=0.5, bound=gamma)
        if kind == "standard_etmpc":
            return etmpc.EventTriggeredMPC(mpc, trig, constants=c, name=kind, safety_box=X_BOX, safety=safety)
        return etmpc.EventTriggeredMPC(
            mpc,
            trig,
            learner=learner(),
            pretrain=(Z, D),
            constants=c,
            name=kind,
            safety_box=X_BOX,
        )

    return SimpleNamespace(
        model=model, plant=plant, mpc=mpc, constants=consts, gamma=gamma, x0=x0, reference=ref,
        Z=Z, D=D, learner=learner, box=X_BOX, controller=controller,
    )  # fmt: skip


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--out", default="results/cartpole")
    args = ap.parse_args(argv)
    s = setup()
    plant, x0, ref, consts, gamma, controller = s.plant, s.x0, s.reference, s.constants, s.gamma, s.controller

    kappa = etmpc.calibrate_kappa(
        lambda k: controller("standard_etmpc", k, safety=False), plant, x0, args.steps, ref, target=0.25, iters=10
    )
    runs = {
        kind: etmpc.simulate(plant, controller(kind, kappa), x0, args.steps, ref)
        for kind in ("standard_etmpc", "lssvr_etmpc", "periodic_mpc")
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    etmpc.plot.compare(
        runs, out / "cartpole.png", state_names=["p [m]", "θ [rad]", "ṗ [m/s]", "θ̇ [rad/s]"], input_names=["F [N]"]
    )
    summary = {
        "kappa": kappa,
        "gamma": gamma,
        "constants": consts.to_dict(),
        "runs": {k: r.summary() for k, r in runs.items()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"cart-pole, plant's pole 50 % heavier and 20 % longer, κ = {kappa:.3g} (calibrated), γ = {gamma:.3g}")
    for k, r in runs.items():
        s = r.summary()
        print(
            f"  {k:<16} solves {s['triggers']:>3} (safety {s['safety_solves']:>2})"
            f"  closed-loop cost {s['closed_loop_cost']:9.3f}"
            f"  max |θ| {np.abs(r.states[:, 1]).max():.3f}"
        )
    print(f"wrote {out}/cartpole.png and summary.json")
    return summary


if __name__ == "__main__":
    main()
