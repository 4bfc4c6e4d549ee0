"""Deprecated: the closed loop now lives in four modules, by job.

* :mod:`etmpc.controller`: :class:`~etmpc.controller.EventTriggeredMPC` and
  :class:`~etmpc.controller.SafetyDecision` (the controller and its run state);
* :mod:`etmpc.simulation`: :func:`~etmpc.simulation.simulate`,
  :class:`~etmpc.simulation.SimulationResult` and :class:`~etmpc.simulation.SimulationError` (the
  loop and its result);
* :mod:`etmpc.calibrate`: :func:`~etmpc.calibrate.calibrate_kappa`;
* :mod:`etmpc.terminal`: :func:`~etmpc.terminal.unicycle_terminal_controller`,
  :func:`~etmpc.terminal.lqr_terminal_controller`,
  :func:`~etmpc.terminal.default_terminal_controller` and
  :func:`~etmpc.terminal.equilibrium_input`.

Every name is also importable from ``etmpc`` itself (``etmpc.EventTriggeredMPC``, …), as
before. ``etmpc.closedloop`` re-exports the names it had and stays importable for one release;
import from ``etmpc`` or from the modules above instead.
"""

from .calibrate import calibrate_kappa
from .controller import EventTriggeredMPC, SafetyDecision
from .simulation import SimulationError, SimulationResult, simulate
from .terminal import equilibrium_input, lqr_terminal_controller, unicycle_terminal_controller

__all__ = [
    "EventTriggeredMPC",
    "SafetyDecision",
    "SimulationError",
    "SimulationResult",
    "simulate",
    "calibrate_kappa",
    "equilibrium_input",
    "lqr_terminal_controller",
    "unicycle_terminal_controller",
]
