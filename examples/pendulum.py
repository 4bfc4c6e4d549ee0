"""An inverted pendulum (open-loop unstable) whose plant is 30 % heavier and has friction the
model lacks, under the event-triggered MPC with and without a learned compensator.

    python examples/pendulum.py [--steps 80] [--out results/pendulum]

Writes pendulum.png (the runs overlaid) and summary.json, and prints a table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np

import etmpc

DT, N = 0.05, 20
X_BOX = ([-0.4, -3.0], [0.4, 3.0])  # the box the constants are computed over (recoverable: 1.3 g l sin 0.4 < 3)
U_MAX = 3.0


def pendulum(mass: float, friction: float):
    """θ = 0 upright: θ̈ = (g/l) sin θ − friction·θ̇/(m l²) + u/(m l²), l = 0.5."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    length = 0.5
    xdot = ca.vertcat(
        x[1], 9.81 / length * ca.sin(x[0]) - friction * x[1] / (mass * length**2) + u[0] / (mass * length**2)
    )
    return etmpc.CasadiSystem.from_ode(x, u, xdot, dt=DT, method="rk4")


def setup() -> SimpleNamespace:
    """The model, plant, MPC, constants, learner and controllers of this example (main runs them;
    benches/triggers.py reuses them with the default κ)."""
    model, plant = pendulum(1.0, 0.0), pendulum(1.3, 0.2)
    Q, R, P = np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([50.0, 5.0])
    mpc = etmpc.MPC(
        model,
        horizon=N,
        Q=Q,
        R=R,
        P=P,
        u_min=[-U_MAX],
        u_max=[U_MAX],
        x_min=[-1.0, -6.0],
        x_max=[1.0, 6.0],
        max_iter=30,
    )
    ref, x0 = np.zeros(2), np.array([0.25, 0.0])

    # The compensator learns d = plant − model, pre-trained on samples over the box.
    rng = np.random.default_rng(0)
    Z = rng.uniform([*X_BOX[0], -U_MAX], [*X_BOX[1], U_MAX], size=(300, 3))
    D = np.array([plant.f(z[:2], z[2:]) - model.f(z[:2], z[2:]) for z in Z])
    scale = [0.4, 3.0, U_MAX]

    def learner():
        return etmpc.OnlineLSSVR(window=300, gamma=0.5, c=1e4, input_scale=scale)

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
    gamma = float(np.max(np.linalg.norm(D, axis=1)))  # the nominal controller's disturbance bound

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
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--out", default="results/pendulum")
    args = ap.parse_args(argv)
    s = setup()
    plant, x0, ref, consts, gamma, controller = s.plant, s.x0, s.reference, s.constants, s.gamma, s.controller

    # κ such that the paper's rule alone (no safety rule) solves at about a quarter of the steps
    kappa = etmpc.calibrate_kappa(
        lambda k: controller("standard_etmpc", k, safety=False), plant, x0, args.steps, ref, target=0.25, iters=10
    )
    runs = {
        kind: etmpc.simulate(plant, controller(kind, kappa), x0, args.steps, ref)
        for kind in ("standard_etmpc", "lssvr_etmpc", "periodic_mpc")
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    etmpc.plot.compare(runs, out / "pendulum.png", state_names=["θ [rad]", "θ̇ [rad/s]"], input_names=["u [N m]"])
    summary = {
        "kappa": kappa,
        "gamma": gamma,
        "constants": consts.to_dict(),
        "runs": {k: r.summary() for k, r in runs.items()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"inverted pendulum, plant 30 % heavier with friction, κ = {kappa:.3g} (calibrated), γ = {gamma:.3g}")
    for k, r in runs.items():
        s = r.summary()
        print(
            f"  {k:<16} solves {s['triggers']:>3} (safety {s['safety_solves']:>2})"
            f"  closed-loop cost {s['closed_loop_cost']:9.3f}"
            f"  max |θ| {np.abs(r.states[:, 0]).max():.3f}"
        )
    print(f"wrote {out}/pendulum.png and summary.json")
    return summary


if __name__ == "__main__":
    main()
