"""The state of one closed-loop run of an :class:`~etmpc.EventTriggeredMPC` and its record:
the plan in force, the learner's running ε, the assumption checks' sums, and the per-step lists
a :class:`~etmpc.simulation.SimulationResult` is made of."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from ._arrays import object_array
from .mpc import Solution
from .simulation import SimulationResult
from .terminal import _Lqr


@dataclass
class Run:
    """The state of one run of a controller."""

    reference: np.ndarray
    h: Callable[[np.ndarray], np.ndarray]
    eps: float
    recent: deque
    plan: Solution | None = None
    since: int = 0
    pending: bool = False
    qp_failures: int = 0
    tightening_skipped: int = 0
    last_decision: object = None
    error_sum: float = 0.0
    """Σ of the one-step errors of f̂ measured since the plan in force was solved."""
    retry: Any = None
    """The decision of a step that raised before acting: the next step acts on it."""
    model_error: float = 0.0
    assumed_bound: float = math.inf
    beyond: list = field(default_factory=list)
    """x̂ after the plan in force is spent (f̂ run on with h), as far as the run has needed them."""
    states: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    triggered: list = field(default_factory=list)
    rules: list = field(default_factory=list)
    sides: list = field(default_factory=list)
    preds: list = field(default_factory=list)
    errs: list = field(default_factory=list)
    eps_hist: list = field(default_factory=list)
    times: list = field(default_factory=list)
    iters: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    dist: list = field(default_factory=list)
    dist_pred: list = field(default_factory=list)
    u_ref: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u_ref_equilibrium: bool = False
    warned_equilibrium: bool = False
    warned_window: bool = False
    """Whether the run has warned that a window learner extrapolates (once per run)."""
    safety_streak: int = 0
    """Safety solves at consecutive steps (SafetyRule warns once at SAFETY_STREAK)."""
    void_margin_solves: int = 0
    """Safety solves whose "margin" allowed no error (the plan's next state within the bound of
    the box's face); SafetyRule warns once when they reach VOID_MARGIN_SOLVES."""
    u_refs: list = field(default_factory=list)
    allowed: list = field(default_factory=list)
    violations: dict = field(default_factory=dict)
    """Assumption → the first step it failed at (EventTriggeredMPC.assumption_violations)."""
    eps_source: str = ""
    """Where the initial ε came from (the learner's residuals, or the trigger's bound)."""
    decrease_sum: float = 0.0
    """Σ α‖x − r*‖^w over the non-quiet steps since the solve (the solve's state included)."""
    since_solve_states: int = 0
    """The states in ``decrease_sum``."""

    def set_u_ref(self, u_ref) -> None:
        """A new input reference; the default LQR terminal controller is re-centred on it."""
        self.u_ref = u_ref
        if isinstance(self.h, _Lqr):
            self.h = replace(self.h, u_ref=u_ref)

    def prediction(self, k: int) -> np.ndarray:
        """x̂(s + k|s) of the plan in force, k steps after its solve at s (beyond its horizon as
        far as the controller has extended it with h)."""
        assert self.plan is not None  # predictions start with the first plan
        xs = self.plan.states
        return xs[k] if k < len(xs) else self.beyond[k - len(xs)]

    def record(self, decision, e, bound, solve_t, solve_it, solve_st, u):
        if not self.preds:
            self.preds.append(self.states[0].copy())
        self.last_decision = decision
        self.triggered.append(bool(decision.solve))
        self.rules.append(decision.rule)
        self.sides.append((decision.lhs, decision.rhs))
        self.errs.append(e)
        self.eps_hist.append(bound)
        self.times.append(solve_t)
        self.iters.append(solve_it)
        self.statuses.append(solve_st)
        self.inputs.append(u)

    def result(self, name: str, mpc, constants: dict) -> SimulationResult:
        """The run so far as a :class:`~etmpc.simulation.SimulationResult` of the controller
        ``name`` with ``mpc`` and the ``constants`` it records (at least one step taken)."""
        run = self
        n, m = mpc.nx, mpc.nu
        steps = len(run.inputs)
        dt = getattr(mpc.system, "dt", None)
        states = np.array(run.states).reshape(-1, n)
        return SimulationResult(
            name=name,
            reference=run.reference,
            time=np.arange(len(states)) * (1.0 if dt is None else float(dt)),
            states=states,
            inputs=np.array(run.inputs).reshape(steps, m),
            triggered=np.array(run.triggered, dtype=bool),
            trigger_rules=np.array(run.rules, dtype=str).reshape(steps),
            trigger_sides=np.array(run.sides, dtype=float).reshape(steps, 2),
            predicted_states=np.array(run.preds).reshape(-1, n),
            prediction_errors=np.array(run.errs, dtype=float),
            eps=np.array(run.eps_hist, dtype=float),
            solve_times=np.array(run.times, dtype=float),
            solve_iterations=np.array(run.iters, dtype=int),
            solve_status=object_array(run.statuses),
            disturbance=np.array(run.dist).reshape(-1, n),
            disturbance_predicted=np.array(run.dist_pred).reshape(-1, n),
            qp_failures=run.qp_failures,
            tightening_skipped=run.tightening_skipped,
            constants=constants,
            Q=mpc.Q,
            R=mpc.R,
            P=mpc.P,
            u_min=np.asarray(mpc.u_min, dtype=float),
            u_max=np.asarray(mpc.u_max, dtype=float),
            u_ref=np.array(run.u_refs).reshape(steps, m),
            dt=None if dt is None else float(dt),
            safety_threshold=np.array(run.allowed, dtype=float),
        )
