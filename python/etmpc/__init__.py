"""etmpc: learning-aided event-triggered model predictive control.

* The compensator g of x⁺ = f(x, u) + d(x, u): :class:`LSSVR` (batch) and :class:`OnlineLSSVR`
  (sliding window).
* The bounds and trigger rules of Sections III–IV: :mod:`etmpc.bounds`, :class:`Constants`,
  :class:`PaperTrigger`, :class:`MeasuredErrorTrigger`, :class:`PeriodicTrigger`.
* The linearised MPC on Clarabel: :class:`MPC`, :class:`Solution`, :class:`Status`,
  :class:`WarmStart`.
* Systems: :class:`Unicycle`, :class:`LinearSystem`, :class:`CasadiSystem` (any CasADi model), or
  any Python object with ``f`` and ``jacobians`` (see :mod:`etmpc.systems`).

All numerics run in the Rust core (``etmpc._core``).
"""

from . import bounds, errors, plot
from ._core import LinearSystem, Unicycle, __version__
from .bounds import Constants, Decision, MeasuredErrorTrigger, PaperTrigger, PeriodicTrigger, Trigger
from .closedloop import (
    EventTriggeredMPC,
    SafetyDecision,
    SimulationError,
    SimulationResult,
    calibrate_kappa,
    lqr_terminal_controller,
    simulate,
    unicycle_terminal_controller,
)
from .errors import (
    EtmpcError,
    InvalidArgumentError,
    InvalidTypeError,
    ModelFormatError,
    NotFittedError,
    NumericalError,
)
from .lssvr import LSSVR, OnlineLSSVR
from .mpc import MPC, Solution, SolveError, Status, WarmStart
from .systems import CasadiSystem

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
    "EventTriggeredMPC",
    "SimulationResult",
    "SimulationError",
    "SafetyDecision",
    "simulate",
    "unicycle_terminal_controller",
    "lqr_terminal_controller",
    "calibrate_kappa",
    "MPC",
    "Solution",
    "SolveError",
    "Status",
    "WarmStart",
    "OnlineLSSVR",
    "errors",
    "EtmpcError",
    "InvalidArgumentError",
    "InvalidTypeError",
    "ModelFormatError",
    "NotFittedError",
    "NumericalError",
]
