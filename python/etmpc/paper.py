"""Section VI of the paper end to end: the unicycle with δ = 0.4, four controllers, Fig. 1.

| name | model | trigger |
|---|---|---|
| ``standard_etmpc`` | nominal f | (19)–(21) with γ = max ‖d‖ over the boxes |
| ``lssvr_etmpc`` | f + g, learned online | (19)–(21) with the estimated ε |
| ``periodic_mpc`` | nominal f | every step |
| ``periodic_lssvr_mpc`` | f + g | every step |

All four share the constants (L_f exact, L_g sampled from the pre-trained compensator, L_V and
L_c over the boxes), σ and one scale κ on the L_Z_j, calibrated so that ``standard_etmpc``
triggers about as often as the paper's baseline (26 of 60 steps).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from . import bounds
from ._core import PaperTrigger, PeriodicTrigger, Unicycle
from .closedloop import EventTriggeredMPC, simulate
from .closedloop import calibrate_kappa as _calibrate
from .errors import InvalidArgumentError
from .lssvr import OnlineLSSVR
from .mpc import MPC

CONTROLLERS = ("standard_etmpc", "lssvr_etmpc", "periodic_mpc", "periodic_lssvr_mpc")
PAPER_BASELINE_TRIGGERS = 26


@dataclass(frozen=True)
class Setting:
    dt: float = 0.2
    horizon: int = 20
    delta: float = 0.4
    v_max: float = 2.0
    w_max: float = 2.0
    pos_max: float = 10.0
    x0: tuple = (0.0, 0.0, 0.0)
    reference: tuple = (5.0, 8.0, math.pi)
    steps: int = 60
    sigma: float = 0.5
    pretrain_samples: int = 400
    window: int = 400
    gamma_kernel: float = 0.5
    c: float = 1e4
    seed: int = 0
    safety: bool = True

    @property
    def Q(self):
        return 2 * np.eye(3)

    @property
    def R(self):
        return 0.5 * np.eye(2)

    @property
    def P(self):
        return np.eye(3)

    @property
    def input_scale(self):
        # fixed scaling of z = (x, u) for the online learner: box half-widths (θ by π)
        return [self.pos_max, self.pos_max, math.pi, self.v_max, self.w_max]

    def as_dict(self) -> dict:
        return {
            "dt": self.dt,
            "horizon": self.horizon,
            "delta": self.delta,
            "v_max": self.v_max,
            "w_max": self.w_max,
            "pos_max": self.pos_max,
            "x0": list(self.x0),
            "reference": list(self.reference),
            "steps": self.steps,
            "sigma": self.sigma,
            "Q": self.Q.tolist(),
            "R": self.R.tolist(),
            "P": self.P.tolist(),
            "pretrain_samples": self.pretrain_samples,
            "window": self.window,
            "kernel_gamma": self.gamma_kernel,
            "c": self.c,
            "seed": self.seed,
        }


def _mpc(s: Setting) -> MPC:
    return MPC(
        Unicycle(dt=s.dt),
        horizon=s.horizon,
        Q=s.Q,
        R=s.R,
        P=s.P,
        u_min=[-s.v_max, -s.w_max],
        u_max=[s.v_max, s.w_max],
        x_min=[-s.pos_max, -s.pos_max, -np.inf],
        x_max=[s.pos_max, s.pos_max, np.inf],
    )


def pretraining_data(s: Setting):
    """``pretrain_samples`` uniform (x, u) over the boxes (θ ∈ [−π, 2π]) and d = x⁺ − f(x, u)."""
    rng = np.random.default_rng(s.seed)
    lo = np.array([-s.pos_max, -s.pos_max, -math.pi, -s.v_max, -s.w_max])
    hi = np.array([s.pos_max, s.pos_max, 2 * math.pi, s.v_max, s.w_max])
    Z = rng.uniform(lo, hi, size=(s.pretrain_samples, 5))
    plant, nominal = Unicycle(dt=s.dt, delta=s.delta), Unicycle(dt=s.dt)
    D = np.array([plant.f(z[:3], z[3:]) - nominal.f(z[:3], z[3:]) for z in Z])
    return Z, D


def _learner(s: Setting) -> OnlineLSSVR:
    return OnlineLSSVR(window=s.window, gamma=s.gamma_kernel, c=s.c, input_scale=s.input_scale)


def constants_for(s: Setting, kappa: float = 1.0):
    """The shared constants; L_g is the largest ‖∂g/∂x‖ of the pre-trained compensator over its
    training points (a sampled estimate: the global LSSVR bound is orders of magnitude looser)."""
    Z, D = pretraining_data(s)
    g = _learner(s)
    g.extend(Z, D)
    lg = max(np.linalg.norm(g.jacobian(z)[:, :3], 2) for z in Z)
    c = bounds.Constants.compute(
        Unicycle(dt=s.dt),
        Q=s.Q,
        R=s.R,
        P=s.P,
        x_min=[-s.pos_max, -s.pos_max, -math.pi],
        x_max=[s.pos_max, s.pos_max, 2 * math.pi],
        u_min=[-s.v_max, -s.w_max],
        u_max=[s.v_max, s.w_max],
        reference=list(s.reference),
        horizon=s.horizon,
        lg=float(lg),
        kappa=kappa,
    )
    return c


def gamma_bound(s: Setting) -> float:
    """γ = max ‖d‖ over the boxes = δ · v_max · T (at cos θ = ±1)."""
    return abs(s.delta) * s.v_max * s.dt


def controller(name: str, s: Setting, constants) -> EventTriggeredMPC:
    if name not in CONTROLLERS:
        raise InvalidArgumentError(f"controller: unknown name {name!r}; expected one of {', '.join(CONTROLLERS)}")
    learned = "lssvr" in name
    trig: PeriodicTrigger | PaperTrigger
    if name.startswith("periodic"):
        trig = PeriodicTrigger(every=1)
    else:
        trig = PaperTrigger(list(constants.lz), constants.lfhat, constants.alpha, constants.w, s.sigma, gamma_bound(s))
    return EventTriggeredMPC(
        _mpc(s),
        trig,
        learner=_learner(s) if learned else None,
        pretrain=pretraining_data(s) if learned else None,
        constants=constants,
        name=name,
        safety=s.safety,
    )


def run_one(name: str, s: Setting, constants, progress: bool = False):
    ctrl = controller(name, s, constants)
    return simulate(Unicycle(dt=s.dt, delta=s.delta), ctrl, s.x0, s.steps, s.reference, progress=progress)


def calibrate_kappa(s: Setting, target: int = PAPER_BASELINE_TRIGGERS, iters: int = 14) -> float:
    """:func:`etmpc.calibrate_kappa` for the ``standard_etmpc`` trigger count closest to
    ``target`` (scaled to ``s.steps``)."""
    base = constants_for(s, 1.0)

    def make(kappa):
        return controller("standard_etmpc", s, bounds.Constants(**{**_fields(base), "kappa": kappa}))

    return _calibrate(
        make,
        Unicycle(dt=s.dt, delta=s.delta),
        s.x0,
        s.steps,
        s.reference,
        target=round(target * s.steps / 60),
        iters=iters,
    )


def _fields(c) -> dict:
    return {k: getattr(c, k) for k in ("lf", "lg", "lv", "lc", "alpha", "w", "horizon", "kappa", "sources")}


def run_paper(
    steps: int = 60, kappa: float | None = None, sigma: float = 0.5, progress: bool = False, safety: bool = True
):
    """Runs the four controllers; returns (summary dict, {name: SimulationResult}). ``safety=False``
    runs the paper's trigger rules alone (without etmpc's safety rule)."""
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidArgumentError(f"steps: must be an integer >= 1, got {steps!r}")
    if not (0 < sigma < 1):
        raise InvalidArgumentError(f"sigma: must lie in (0, 1), got {sigma}")
    if kappa is not None and not (math.isfinite(kappa) and kappa > 0):
        raise InvalidArgumentError(f"kappa: must be finite and > 0, got {kappa}")
    s = Setting(steps=int(steps), sigma=float(sigma), safety=bool(safety))
    t0 = time.perf_counter()
    calibrated = kappa is None
    if calibrated:
        kappa = calibrate_kappa(s)
    consts = bounds.Constants(**{**_fields(constants_for(s)), "kappa": kappa})
    results = {name: run_one(name, s, consts, progress) for name in CONTROLLERS}
    summary = {
        "steps": s.steps,
        "setting": s.as_dict(),
        "constants": {
            **consts.to_dict(),
            "gamma_d": gamma_bound(s),
            "kappa_calibrated": calibrated,
            "kappa_target_triggers": round(PAPER_BASELINE_TRIGGERS * s.steps / 60),
        },
        "controllers": {name: r.summary() for name, r in results.items()},
        "wall_seconds": time.perf_counter() - t0,
    }
    return summary, results


def figure(results: dict, path, s: Setting | None = None) -> None:
    """The six panels of Fig. 1, drawn with :mod:`etmpc.plot`: paths, solve instants of the two
    event-triggered controllers, their inputs, and the disturbance's first component against the
    learner's prediction. Takes whichever of the paper's runs ``results`` holds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plot

    runs = [results[k] for k in CONTROLLERS if k in results] or list(results.values())
    if not runs:
        raise InvalidArgumentError("results: give at least one run")
    event = [r for r in runs if not r.name.startswith("periodic")][:2] or runs[:2]
    learned = next((r for r in runs if np.any(r.disturbance_predicted != 0)), None)
    fig, ax = plt.subplots(2, 3, figsize=(15, 8), constrained_layout=True)
    a = ax[0, 0]
    for r in runs:
        a.plot(r.states[:, 0], r.states[:, 1], ":" if r.name.startswith("periodic") else "-", label=r.name)
    a.plot(*runs[0].reference[:2], "k*", ms=14, label="goal r*")
    a.plot(*runs[0].states[0, :2], "ko", label="start")
    a.set(xlabel="r^x [m]", ylabel="r^y [m]", title="(a) tracked paths", aspect="equal")
    a.legend(fontsize=8)
    for a, r, tag in zip((ax[0, 1], ax[0, 2]), event, ("(b)", "(c)")):
        plot.triggers(a, r)
        a.set_title(f"{tag} {a.get_title()}")
    for a, r, tag in zip((ax[1, 0], ax[1, 1]), event, ("(d)", "(e)")):
        plot.inputs(a, r, ["v", "ω"])
        a.set_title(f"{tag} {a.get_title()}")
    a = ax[1, 2]
    if learned is not None:
        t = learned.time[: len(learned.disturbance)]
        a.plot(t, learned.disturbance[:, 0], "k-", lw=2, label="true d_x")
        a.plot(t, learned.disturbance_predicted[:, 0], "C0--", label="LSSVR g_x (before update)")
        a.legend(fontsize=8)
    a.set(xlabel="time [s]", ylabel="[m]", title="(f) uncertainty and its prediction")
    for a in ax.flat[len(event) + 1 : 3]:
        a.axis("off")
    fig.savefig(path, dpi=110)
    plt.close(fig)
