"""Section VI of the paper end to end: the unicycle with δ = 0.4, four controllers, Fig. 1.

| name | model | trigger |
|---|---|---|
| ``standard_etmpc`` | nominal f | (19)–(21) with γ = max ‖d‖ over the boxes |
| ``lssvr_etmpc`` | f + g, learned online | (19)–(21) with the estimated ε |
| ``periodic_mpc`` | nominal f | every step |
| ``periodic_lssvr_mpc`` | f + g | every step |

All four share the constants (L_f exact, L_g sampled from the pre-trained compensator, L_V and
L_c over the boxes), σ and one scale κ on the L_Z_j, calibrated so that ``standard_etmpc``
triggers about as often as the paper's baseline (26 of 60 steps). ``etmpc paper`` runs
:func:`run_paper` and draws :func:`figure`; the pieces are public so that a variation (another δ,
start or goal, another σ) is a few lines:

Examples
--------
>>> from etmpc.experiments import paper
>>> s = paper.Setting(steps=10, delta=0.2)
>>> consts = paper.constants_for(s, kappa=1e-4)
>>> res = paper.run_one("lssvr_etmpc", s, consts)
>>> res.states.shape, res.name
((11, 3), 'lssvr_etmpc')
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .. import bounds
from .._arrays import check_count
from .._core import PaperTrigger, PeriodicTrigger, Unicycle
from ..calibrate import calibrate_kappa as _calibrate
from ..controller import EventTriggeredMPC
from ..errors import InvalidArgumentError
from ..lssvr import OnlineLSSVR
from ..mpc import MPC
from ..simulation import simulate

CONTROLLERS = ("standard_etmpc", "lssvr_etmpc", "periodic_mpc", "periodic_lssvr_mpc")
"""The four controllers' names, in the order of the results."""
PAPER_BASELINE_TRIGGERS = 26
"""The paper's trigger count for the standard event-triggered MPC over 60 steps (Section VI-A)."""


@dataclass(frozen=True)
class Setting:
    """The paper's experiment (Section VI); every default is the paper's or etmpc's choice for it."""

    dt: float = 0.2
    """The sample time T (seconds)."""
    horizon: int = 20
    """N."""
    delta: float = 0.4
    """The plant's δ (the x-velocity is (1 + δ) v)."""
    v_max: float = 2.0
    """|v| ≤ v_max (m/s)."""
    w_max: float = 2.0
    """|ω| ≤ w_max (rad/s)."""
    pos_max: float = 10.0
    """|r^x|, |r^y| ≤ pos_max (m)."""
    x0: tuple = (0.0, 0.0, 0.0)
    """The initial state (r^x, r^y, θ)."""
    reference: tuple = (5.0, 8.0, math.pi)
    """r*."""
    steps: int = 60
    """Closed-loop steps."""
    sigma: float = 0.5
    """σ of the trigger rules."""
    pretrain_samples: int = 400
    """Uniform (x, u) samples the compensator is pre-trained on."""
    window: int = 400
    """The OnlineLSSVR window W."""
    gamma_kernel: float = 0.5
    """The compensator's kernel width β (its ``gamma``, in units scaled by :attr:`input_scale`)."""
    c: float = 1e4
    """The compensator's weight c."""
    seed: int = 0
    """The seed of the pre-training samples."""
    safety: bool = True
    """etmpc's safety rule on (False: the paper's rules alone)."""
    quiet: bool = True
    """The triggers' quiet region near r* on (False: the rules exactly as written)."""

    @property
    def Q(self):
        """Q₁ = 2 I₃, the running cost's state weight."""
        return 2 * np.eye(3)

    @property
    def R(self):
        """Q₂ = 0.5 I₂, the input weight."""
        return 0.5 * np.eye(2)

    @property
    def P(self):
        """Q₃ = I₃, the terminal weight."""
        return np.eye(3)

    @property
    def input_scale(self):
        """The online learner's fixed scaling of z = (x, u): the box half-widths (θ by π)."""
        # fixed scaling of z = (x, u) for the online learner: box half-widths (θ by π)
        return [self.pos_max, self.pos_max, math.pi, self.v_max, self.w_max]

    def mpc_options(self) -> dict:
        """The MPC's arguments besides the system: ``horizon``, ``Q``, ``R``, ``P``, the input box
        (|v| ≤ v_max, |ω| ≤ w_max) and the state box (|r^x|, |r^y| ≤ pos_max, θ free).

        Returns
        -------
        dict
            Keyword arguments of :class:`~etmpc.MPC` (fresh arrays on every call), as
            :func:`mpc` passes them.
        """
        return {
            "horizon": self.horizon,
            "Q": self.Q,
            "R": self.R,
            "P": self.P,
            "u_min": [-self.v_max, -self.w_max],
            "u_max": [self.v_max, self.w_max],
            "x_min": [-self.pos_max, -self.pos_max, -np.inf],
            "x_max": [self.pos_max, self.pos_max, np.inf],
        }

    def as_dict(self) -> dict:
        """The setting as a JSON-ready dict (with Q, R, P as lists), as in ``summary.json``."""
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


def mpc(s: Setting | None = None, **overrides) -> MPC:
    """The experiment's MPC: ``MPC(Unicycle(dt=s.dt), **s.mpc_options())``.

    Parameters
    ----------
    s : Setting, optional
        The experiment (default ``Setting()``, the paper's).
    **overrides
        Replace or add :class:`~etmpc.MPC` arguments (e.g. ``x_min=None`` for no state box,
        ``mode="rti"``).

    Returns
    -------
    MPC

    Examples
    --------
    >>> from etmpc.experiments import paper
    >>> m = paper.mpc(paper.Setting(horizon=10))
    >>> m.horizon, m.solve([0, 0, 0], [5, 8, 3.14]).status.value
    (10, 'converged')
    """
    s = Setting() if s is None else s
    return MPC(Unicycle(dt=s.dt), **{**s.mpc_options(), **overrides})


def pretraining_data(s: Setting):
    """The compensator's pre-training data: uniform (x, u) over the boxes and their disturbance.

    Parameters
    ----------
    s : Setting
        The experiment.

    Returns
    -------
    Z : numpy.ndarray, shape (pretrain_samples, 5)
        z = (r^x, r^y, θ, v, ω) rows, θ ∈ [−π, 2π] (seeded by ``s.seed``).
    D : numpy.ndarray, shape (pretrain_samples, 3)
        d = x⁺ − f(x, u) of the plant with ``s.delta``.
    """
    rng = np.random.default_rng(s.seed)
    Z = rng.uniform(*_z_box(s), size=(s.pretrain_samples, 5))
    plant, nominal = Unicycle(dt=s.dt, delta=s.delta), Unicycle(dt=s.dt)
    D = np.array([plant.f(z[:3], z[3:]) - nominal.f(z[:3], z[3:]) for z in Z])
    return Z, D


def _z_box(s: Setting) -> tuple[np.ndarray, np.ndarray]:
    """The box of z = (x, u) that the compensator is trained on and the constants hold over:
    the state and input boxes, with θ ∈ [−π, 2π]."""
    lo = np.array([-s.pos_max, -s.pos_max, -math.pi, -s.v_max, -s.w_max])
    hi = np.array([s.pos_max, s.pos_max, 2 * math.pi, s.v_max, s.w_max])
    return lo, hi


def _learner(s: Setting) -> OnlineLSSVR:
    return OnlineLSSVR(window=s.window, gamma=s.gamma_kernel, c=s.c, input_scale=s.input_scale)


def constants_for(s: Setting, kappa: float = 1.0):
    """The constants the four controllers share.

    L_f is exact for the unicycle, L_g the largest ‖∂g/∂x‖ of the pre-trained compensator over
    its training points (a sampled estimate: the global LSSVR bound is orders of magnitude
    looser), L_V and L_c over the boxes (θ ∈ [−π, 2π]), α and w from Q and R.

    Parameters
    ----------
    s : Setting
        The experiment.
    kappa : float, default 1
        The scale κ on the L_Z_j.

    Returns
    -------
    Constants
    """
    Z, D = pretraining_data(s)
    g = _learner(s)
    g.extend(Z, D)
    lg = max(np.linalg.norm(g.jacobian(z)[:, :3], 2) for z in Z)
    lo, hi = _z_box(s)
    c = bounds.Constants.compute(
        Unicycle(dt=s.dt),
        Q=s.Q,
        R=s.R,
        P=s.P,
        x_min=lo[:3].tolist(),
        x_max=hi[:3].tolist(),
        u_min=lo[3:].tolist(),
        u_max=hi[3:].tolist(),
        reference=list(s.reference),
        horizon=s.horizon,
        lg=float(lg),
        kappa=kappa,
    )
    return c


def gamma_bound(s: Setting) -> float:
    """The nominal controllers' disturbance bound γ = max ‖d‖ over the boxes = |δ| · v_max · T.

    Parameters
    ----------
    s : Setting
        The experiment.

    Returns
    -------
    float
        γ (m); 0.16 in the paper's setting.
    """
    return abs(s.delta) * s.v_max * s.dt


def controller(name: str, s: Setting, constants) -> EventTriggeredMPC:
    """One of the four controllers of the experiment.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    s : Setting
        The experiment.
    constants : Constants
        The shared constants (e.g. :func:`constants_for`).

    Returns
    -------
    EventTriggeredMPC
        Periodic controllers use ``PeriodicTrigger(every=1)``, the others the paper's rule with
        γ (:func:`gamma_bound`) or, learning, the running ε estimate; the learned ones have an
        OnlineLSSVR pre-trained on :func:`pretraining_data`.
    """
    if name not in CONTROLLERS:
        raise InvalidArgumentError(f"controller: unknown name {name!r}; expected one of {', '.join(CONTROLLERS)}")
    learned = "lssvr" in name
    trig: PeriodicTrigger | PaperTrigger
    if name.startswith("periodic"):
        trig = PeriodicTrigger(every=1)
    else:
        trig = PaperTrigger(
            list(constants.lz), constants.lfhat, constants.alpha, constants.w, s.sigma, gamma_bound(s), s.quiet
        )
    return EventTriggeredMPC(
        mpc(s),
        trig,
        learner=_learner(s) if learned else None,
        pretrain=pretraining_data(s) if learned else None,
        constants=constants,
        name=name,
        safety=s.safety,
    )


def run_one(name: str, s: Setting, constants, progress: bool = False):
    """Simulates one controller of the experiment on the plant ``Unicycle(dt, delta)``.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    s : Setting
        The experiment.
    constants : Constants
        The shared constants.
    progress : bool, default False
        A tqdm bar.

    Returns
    -------
    SimulationResult
    """
    ctrl = controller(name, s, constants)
    return simulate(Unicycle(dt=s.dt, delta=s.delta), ctrl, s.x0, s.steps, s.reference, progress=progress)


def calibrate_kappa(s: Setting, target: int = PAPER_BASELINE_TRIGGERS, iters: int = 14) -> float:
    """:func:`etmpc.calibrate_kappa` for the experiment: the κ whose ``standard_etmpc`` triggers
    closest to ``target`` (scaled to ``s.steps``).

    Parameters
    ----------
    s : Setting
        The experiment.
    target : int, default 26
        Triggers in 60 steps (the paper's baseline).
    iters : int, default 14
        Bisection steps.

    Returns
    -------
    float
        κ (5.7e-5 in the paper's setting).
    """
    base = constants_for(s, 1.0)

    def make(kappa):
        return controller("standard_etmpc", s, base.with_kappa(kappa))

    return _calibrate(
        make,
        Unicycle(dt=s.dt, delta=s.delta),
        s.x0,
        s.steps,
        s.reference,
        target=round(target * s.steps / 60),
        iters=iters,
    )


def run_paper(
    steps: int = 60,
    kappa: float | None = None,
    sigma: float = 0.5,
    progress: bool = False,
    safety: bool = True,
    quiet: bool = True,
):
    """The experiment of Section VI: the four controllers with shared constants (``etmpc paper``).

    Parameters
    ----------
    steps : int, default 60
        Closed-loop steps.
    kappa : float, optional
        The scale κ on the L_Z_j; None calibrates it (:func:`calibrate_kappa`).
    sigma : float, default 0.5
        σ ∈ (0, 1).
    progress : bool, default False
        A tqdm bar per controller.
    safety : bool, default True
        etmpc's safety rule; False runs the paper's trigger rules alone.
    quiet : bool, default True
        The triggers' quiet region near r*; False gives the rules exactly as written.

    Returns
    -------
    summary : dict
        ``steps``, ``setting`` (:meth:`Setting.as_dict`), ``constants`` (with ``gamma_d``,
        ``kappa_calibrated``, ``kappa_target_triggers``), ``controllers`` (name →
        :meth:`SimulationResult.summary`) and ``wall_seconds``: what ``summary.json`` holds.
    results : dict
        Name → :class:`~etmpc.SimulationResult`.
    """
    check_count("steps", steps)
    if not (0 < sigma < 1):
        raise InvalidArgumentError(f"sigma: must lie in (0, 1), got {sigma}")
    if kappa is not None and not (math.isfinite(kappa) and kappa > 0):
        raise InvalidArgumentError(f"kappa: must be finite and > 0, got {kappa}")
    s = Setting(steps=int(steps), sigma=float(sigma), safety=bool(safety), quiet=bool(quiet))
    t0 = time.perf_counter()
    calibrated = kappa is None
    if calibrated:
        kappa = calibrate_kappa(s)
    consts = constants_for(s).with_kappa(kappa)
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


def figure(results: dict, path=None, s: Setting | None = None):
    """The six panels of Fig. 1, drawn with :mod:`etmpc.plot` and written to ``path``.

    (a) the paths, (b)–(c) the solve instants of the two event-triggered controllers, (d)–(e)
    their inputs, (f) the disturbance's first component against the learner's prediction.

    Parameters
    ----------
    results : dict
        Name → SimulationResult; whichever of the paper's runs it holds (as from
        :func:`run_paper`).
    path : str or os.PathLike, optional
        The file (PNG by default); None returns the figure instead.
    s : Setting, optional
        Unused; kept for callers that pass it.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when no ``path`` is given.
    """
    from .. import plot

    plot._check_path(path)
    plt = plot._pyplot(path)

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
    return plot._finish(fig, plt, path)
