"""The event-triggered closed loop: control law (13), learning in the loop, and results.

A controller (:class:`EventTriggeredMPC`) decides once per step whether to solve the optimal
control problem (its trigger), applies the rest of the last plan otherwise, and feeds every
measured transition to its learner. :func:`simulate` runs it against a plant.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidArgumentError
from .lssvr import OnlineLSSVR


def unicycle_terminal_controller(reference, k_v: float = 1.0, k_w: float = 2.0, v_max: float = 2.0, w_max: float = 2.0):
    """A default h(x) for the unicycle: drive along the heading towards r*'s position and turn
    towards the bearing of the goal (towards r*'s heading once there), clipped to the input box."""
    r = np.asarray(reference, dtype=float)

    def h(x):
        dx, dy = r[0] - x[0], r[1] - x[1]
        dist = math.hypot(dx, dy)
        target = math.atan2(dy, dx) if dist > 0.05 else r[2]
        err = (target - x[2] + math.pi) % (2 * math.pi) - math.pi
        v = k_v * (dx * math.cos(x[2]) + dy * math.sin(x[2]))
        return np.array([np.clip(v, -v_max, v_max), np.clip(k_w * err, -w_max, w_max)])

    return h


def _plant_step(plant, x, u):
    if hasattr(plant, "f"):
        return np.asarray(plant.f(x, u), dtype=float)
    if hasattr(plant, "step"):
        return np.asarray(plant.step(x, u), dtype=float)
    if callable(plant):
        return np.asarray(plant(x, u), dtype=float)
    raise InvalidArgumentError("plant: must have f(x, u) or step(x, u), or be callable")


class EventTriggeredMPC:
    """An MPC that re-solves only when its trigger fires (or every step for a periodic one).

    Parameters
    ----------
    mpc : etmpc.MPC
        The optimal control problem; its ``system`` is the nominal model f.
    trigger : PaperTrigger | MeasuredErrorTrigger | PeriodicTrigger
        The event rule. Its ``bound`` is refreshed with the ε estimate at every step when a
        learner is used (a PeriodicTrigger has none).
    learner : OnlineLSSVR, optional
        The compensator g, learned online from (x_k, u_k) → x_{k+1} − f(x_k, u_k); None gives the
        standard event-triggered MPC on the nominal model.
    terminal_controller : callable h(x) -> u, optional
        Appended by the control law (13); default :func:`unicycle_terminal_controller` for the
        unicycle, zeros otherwise.
    eps_safety, eps_window : float, int
        ε is ``eps_safety`` × the largest measured one-step error ‖x_{k+1} − f̂(x_k, u_k)‖ over
        the last ``eps_window`` steps (before those, the learner's leave-one-out residuals).
    tighten : bool
        Shrink the state box by the radii of (12) with the current ε (skipped, and recorded,
        where a tightened box would be empty).
    pretrain : (Z, D), optional
        Samples of z = (x, u) and d = x⁺ − f(x, u) given to the learner before the run.
    name : str
        Used in results.
    """

    def __init__(self, mpc, trigger, learner: OnlineLSSVR | None = None, terminal_controller=None,
                 eps_safety: float = 1.5, eps_window: int = 20, tighten: bool = False, pretrain=None,
                 constants=None, name: str | None = None):
        if not (math.isfinite(eps_safety) and eps_safety >= 1.0):
            raise InvalidArgumentError(f"eps_safety: must be a finite factor >= 1, got {eps_safety}")
        if int(eps_window) < 1:
            raise InvalidArgumentError(f"eps_window: must be at least 1, got {eps_window}")
        if learner is not None and not isinstance(learner, OnlineLSSVR):
            raise InvalidArgumentError(f"learner: must be an etmpc.OnlineLSSVR or None, got {type(learner).__name__}")
        self.mpc, self.trigger, self.learner = mpc, trigger, learner
        self.terminal_controller = terminal_controller
        self.eps_safety, self.eps_window, self.tighten = float(eps_safety), int(eps_window), bool(tighten)
        self.constants = constants
        self.name = name or ("lssvr_etmpc" if learner is not None else "standard_etmpc")
        if pretrain is not None:
            if learner is None:
                raise InvalidArgumentError("pretrain: needs a learner")
            Z, D = pretrain
            learner.extend(Z, D)

    def _h(self, reference):
        if self.terminal_controller is not None:
            return self.terminal_controller
        from ._core import Unicycle

        if isinstance(self.mpc.system, Unicycle):
            return unicycle_terminal_controller(reference, v_max=self.mpc.u_max[0], w_max=self.mpc.u_max[1])
        return lambda x: np.zeros(self.mpc.nu)

    def initial_eps(self) -> float:
        """ε before any online data: from the learner's leave-one-out residuals, else the
        trigger's own bound (γ)."""
        if self.learner is not None and self.learner.n_samples_ >= 2:
            loo = np.atleast_2d(self.learner.loo_residuals())
            return float(self.eps_safety * np.max(np.linalg.norm(loo.reshape(loo.shape[0], -1), axis=1)))
        return float(getattr(self.trigger, "bound", 0.0))


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run. Arrays are indexed by step k = 0 … steps−1 unless noted."""

    name: str
    reference: np.ndarray
    time: np.ndarray                    # (steps+1,)
    states: np.ndarray                  # (steps+1, n)
    inputs: np.ndarray                  # (steps, m)
    triggered: np.ndarray               # (steps,) bool: an optimal control problem was solved at k
    trigger_rules: tuple                # (steps,) the rule that decided
    trigger_sides: np.ndarray           # (steps, 2) its left and right sides (NaN where none)
    predicted_states: np.ndarray        # (steps+1, n) x̂(k|s) from the plan in force
    prediction_errors: np.ndarray       # (steps,) ‖x_k − x̂(k|s)‖
    eps: np.ndarray                     # (steps,) the bound given to the trigger at k
    solve_times: np.ndarray             # (steps,) seconds, NaN where no solve
    solve_iterations: np.ndarray        # (steps,) SQP iterations (QPs) of the solve at k, 0 where none
    solve_status: tuple                 # (steps,) the solve's etmpc.Status at k, None where none
    disturbance: np.ndarray             # (steps, n) true d(x_k, u_k) = x_{k+1} − f(x_k, u_k)
    disturbance_predicted: np.ndarray   # (steps, n) g(x_k, u_k) before the update (0 without learner)
    qp_failures: int
    tightening_skipped: int
    constants: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """triggers, tracking_cost = Σ_{k=0}^{steps} ‖x_k − r*‖², final_error = ‖x_steps − r*‖,
        input_variation = Σ_k ‖u_{k+1} − u_k‖₁, solve_time_median_ms, qp_failures."""
        err = self.states - self.reference
        st = self.solve_times[np.isfinite(self.solve_times)]
        return {
            "triggers": int(self.triggered.sum()),
            "tracking_cost": float(np.sum(err**2)),
            "final_error": float(np.linalg.norm(err[-1])),
            "input_variation": float(np.sum(np.abs(np.diff(self.inputs, axis=0)))),
            "solve_time_median_ms": float(np.median(st) * 1e3) if st.size else 0.0,
            "solve_iterations_median": float(np.median(self.solve_iterations[self.triggered])) if self.triggered.any() else 0.0,
            "qp_failures": int(self.qp_failures),
        }


def simulate(plant, controller: EventTriggeredMPC, x0, steps: int, reference, progress: bool = False) -> SimulationResult:
    """Runs ``controller`` against ``plant`` (an etmpc system, or any object with ``f(x, u)`` or
    ``step(x, u)``) for ``steps`` steps from ``x0`` towards ``reference``."""
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidArgumentError(f"steps: must be an integer >= 1, got {steps!r}")
    mpc, trig, learner = controller.mpc, controller.trigger, controller.learner
    ref = np.asarray(reference, dtype=float).reshape(-1)
    x = np.asarray(x0, dtype=float).reshape(-1)
    if ref.shape != (mpc.nx,) or x.shape != (mpc.nx,):
        raise InvalidArgumentError(f"reference: x0 and reference need {mpc.nx} entries")
    for c in range(mpc.nx):
        if not (mpc.x_min[c] <= ref[c] <= mpc.x_max[c]):
            raise InvalidArgumentError(f"reference: entry {c} = {ref[c]} lies outside the state box")
    h = controller._h(ref)
    nominal = mpc.system
    dt = getattr(nominal, "dt", 1.0)
    n, N = mpc.nx, mpc.horizon

    states, inputs = [x.copy()], []
    triggered, rules, sides, preds, errs, eps_hist, times = [], [], [], [x.copy()], [], [], []
    iters, statuses = [], []
    dist, dist_pred = [], []
    qp_failures = tightening_skipped = 0
    recent = deque(maxlen=controller.eps_window)
    eps = controller.initial_eps()
    plan, plan_u, plan_x, since = None, None, None, 0
    warm = None
    iterator = range(steps)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=controller.name, leave=False)
    for k in iterator:
        x_err = x - ref
        if learner is not None and hasattr(trig, "bound"):
            trig.bound = eps
        if plan_u is None:
            e = 0.0
            decision = trig.check(x_err, 0.0)
        else:
            predicted = plan_x[since] if since < len(plan_x) else plan_x[-1]
            e = float(np.linalg.norm(x - predicted))
            decision = trig.check(x_err, e)
        solve_t, solve_it, solve_st = math.nan, 0, None
        if decision.solve:
            radii = None
            if controller.tighten and controller.constants is not None:
                radii = controller.constants.radii(eps)
                half = (np.array(mpc.x_max) - np.array(mpc.x_min)) / 2
                if np.any(radii[:, None] > half[None, :]):
                    radii, tightening_skipped = None, tightening_skipped + 1
            sol = mpc.solve(x, ref, warm_start=warm, tightening=radii, compensator=learner if learner is not None and learner.n_samples_ > 0 else None)
            solve_t, solve_it, solve_st = sol.solve_time, sol.iterations, sol.status
            if sol.success:
                plan, plan_u, plan_x, since = sol, sol.inputs, sol.states, 0
                trig.solved(x_err)
            else:
                qp_failures += 1
                if plan_u is None:
                    plan, plan_u, plan_x, since = sol, sol.inputs, sol.states, 0
                trig.solved(x_err)
        # control law (13): the rest of the plan, then the terminal controller
        u = plan_u[since] if since < len(plan_u) else np.asarray(h(x), dtype=float)
        u = np.clip(u, mpc.u_min, mpc.u_max)
        x_next = _plant_step(plant, x, u)
        if not np.all(np.isfinite(x_next)):
            raise InvalidArgumentError(f"plant: returned a non-finite state at step {k}: {x_next}")
        f_nom = np.asarray(nominal.f(x, u), dtype=float)
        z = np.concatenate([x, u])
        g_k = np.zeros(n) if learner is None or learner.n_samples_ == 0 else np.asarray(learner.predict_one(z), dtype=float).reshape(-1)
        d_k = x_next - f_nom
        recent.append(float(np.linalg.norm(d_k - g_k)))
        if learner is not None:
            learner.update(z, d_k)
            eps = controller.eps_safety * max(recent)
        # bookkeeping
        triggered.append(bool(decision.solve))
        rules.append(decision.rule)
        sides.append((decision.lhs, decision.rhs))
        errs.append(e)
        eps_hist.append(float(getattr(trig, "bound", math.nan)))
        times.append(solve_t)
        iters.append(solve_it)
        statuses.append(solve_st)
        dist.append(d_k)
        dist_pred.append(g_k)
        inputs.append(u)
        since += 1
        preds.append(plan_x[since] if since < len(plan_x) else plan_x[-1])
        # the plan's inputs, states and multipliers shifted by the samples since the solve, the
        # last input repeated (the terminal controller's input, often saturated, was a poorer
        # guess: 4 instead of 2-3 QPs per step on the paper's loop)
        warm = plan.shifted(None, since) if since <= N else None
        x = x_next
        states.append(x.copy())
    return SimulationResult(
        name=controller.name,
        reference=ref,
        time=np.arange(steps + 1) * dt,
        states=np.array(states),
        inputs=np.array(inputs),
        triggered=np.array(triggered),
        trigger_rules=tuple(rules),
        trigger_sides=np.array(sides, dtype=float),
        predicted_states=np.array(preds),
        prediction_errors=np.array(errs),
        eps=np.array(eps_hist),
        solve_times=np.array(times, dtype=float),
        solve_iterations=np.array(iters, dtype=int),
        solve_status=tuple(statuses),
        disturbance=np.array(dist),
        disturbance_predicted=np.array(dist_pred),
        qp_failures=qp_failures,
        tightening_skipped=tightening_skipped,
        constants=controller.constants.to_dict() if controller.constants is not None else {},
    )
