"""etmpc: learning-aided event-triggered model predictive control.

* The compensator g of x⁺ = f(x, u) + d(x, u): :class:`LSSVR` (batch), :class:`OnlineLSSVR`
  (sliding window) and :class:`FixedSizeLSSVR` (M prototypes, any number of samples, streaming).
* The bounds and trigger rules of Sections III–IV: :mod:`etmpc.bounds`, :class:`Constants`,
  :class:`PaperTrigger`, :class:`MeasuredErrorTrigger`, :class:`PeriodicTrigger`.
* The linearised MPC on Clarabel: :class:`MPC`, :class:`Solution`, :class:`Status`,
  :class:`WarmStart`.
* Systems: :class:`Unicycle`, :class:`LinearSystem`, :class:`CasadiSystem` (any CasADi model), or
  any Python object with ``f`` and ``jacobians`` (see :mod:`etmpc.systems`).
* The paper's experiment and the studies behind the command line: :mod:`etmpc.experiments`
  (``paper``, ``tradeoff``, ``sweep``, ``demo``; not imported by ``import etmpc``).

All numerics run in the Rust core (``etmpc._core``). ``etmpc.__version__`` is the package's
version (one source: ``Cargo.toml``).

Examples
--------
>>> import numpy as np, etmpc
>>> mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), horizon=20, Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3),
...                 u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf], x_max=[10, 10, np.inf])
>>> c = etmpc.Constants.compute(mpc.system, Q=mpc.Q, R=mpc.R, P=mpc.P, x_min=[-10, -10, -np.pi],
...                             x_max=[10, 10, 2 * np.pi], u_min=[-2, -2], u_max=[2, 2],
...                             reference=[5, 8, np.pi], horizon=20, kappa=1e-4)
>>> ctrl = etmpc.EventTriggeredMPC(mpc, c.paper_trigger(sigma=0.5, bound=0.16))
>>> res = etmpc.simulate(etmpc.Unicycle(dt=0.2, delta=0.4), ctrl, x0=[0, 0, 0], steps=20,
...                      reference=[5, 8, np.pi])
>>> str(res.trigger_rules[0]), bool(res.triggered.sum() < 20)
('initial', True)
"""

from . import bounds, errors, plot
from ._core import LinearSystem, Unicycle, __version__
from .bounds import Constants, Decision, MeasuredErrorTrigger, PaperTrigger, PeriodicTrigger, Trigger
from .calibrate import Tradeoff, calibrate_kappa, kappa_tradeoff
from .controller import EventTriggeredMPC, SafetyDecision
from .errors import (
    ConcurrentUseError,
    EtmpcError,
    InvalidArgumentError,
    InvalidTypeError,
    ModelFormatError,
    NotFittedError,
    NumericalError,
    ReentrantSolveError,
)
from .lssvr import LSSVR, FixedSizeLSSVR, OnlineLSSVR
from .mpc import MPC, Solution, SolveError, Status, WarmStart
from .simulation import SimulationError, SimulationResult, simulate
from .systems import CasadiSystem
from .terminal import equilibrium_input, lqr_terminal_controller, unicycle_terminal_controller

__all__ = [
    "__version__",
    "bounds",
    "plot",
    "Constants",
    "Decision",
    "PaperTrigger",
    "MeasuredErrorTrigger",
    "PeriodicTrigger",
    "Trigger",
    "Unicycle",
    "LinearSystem",
    "CasadiSystem",
    "LSSVR",
    "FixedSizeLSSVR",
    "EventTriggeredMPC",
    "SimulationResult",
    "SimulationError",
    "SafetyDecision",
    "simulate",
    "unicycle_terminal_controller",
    "equilibrium_input",
    "lqr_terminal_controller",
    "calibrate_kappa",
    "kappa_tradeoff",
    "Tradeoff",
    "MPC",
    "Solution",
    "SolveError",
    "Status",
    "WarmStart",
    "OnlineLSSVR",
    "errors",
    "ConcurrentUseError",
    "EtmpcError",
    "InvalidArgumentError",
    "InvalidTypeError",
    "ModelFormatError",
    "NotFittedError",
    "NumericalError",
    "ReentrantSolveError",
]
