"""The event-triggered closed loop: control law (13), learning in the loop, and results.

A controller (:class:`EventTriggeredMPC`) decides once per step whether to solve the optimal
control problem (its trigger), applies the rest of the last plan otherwise, and feeds every
measured transition to its learner. :func:`simulate` runs it against a plant and returns a
:class:`SimulationResult`.
"""

from __future__ import annotations

import math
import threading
import warnings
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .errors import ConcurrentUseError, EtmpcError, InvalidArgumentError
from .lssvr import OnlineLSSVR
from .mpc import Solution, Status


def unicycle_terminal_controller(reference, k_v: float = 1.0, k_w: float = 2.0, v_max: float = 2.0, w_max: float = 2.0):
    """A default terminal controller h(x) for the unicycle (whose linearisation at rest is not
    stabilisable, so no LQR exists there).

    It drives along the heading towards r*'s position and turns towards the bearing of the goal
    (towards r*'s heading once within 0.05 of it), clipped to the input box. Control law (13)
    applies it once a plan is spent; :meth:`Solution.shifted` can append it to a warm start.

    Parameters
    ----------
    reference : array_like, shape (3,)
        r* = (r^x, r^y, θ).
    k_v : float, default 1
        The speed gain (1/s) on the distance along the heading.
    k_w : float, default 2
        The turn-rate gain (1/s) on the heading error.
    v_max, w_max : float, default 2
        The input bounds |v| ≤ v_max, |ω| ≤ w_max.

    Returns
    -------
    callable
        h(x) for x of shape (3,), returning u = (v, ω) of shape (2,).

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> h = etmpc.unicycle_terminal_controller([5, 8, np.pi])
    >>> h(np.zeros(3))          # facing along x: drive 5 ahead (clipped to 2), turn left
    array([2., 2.])
    """
    r = np.asarray(reference, dtype=float)

    def h(x):
        dx, dy = r[0] - x[0], r[1] - x[1]
        dist = math.hypot(dx, dy)
        target = math.atan2(dy, dx) if dist > 0.05 else r[2]
        err = (target - x[2] + math.pi) % (2 * math.pi) - math.pi
        v = k_v * (dx * math.cos(x[2]) + dy * math.sin(x[2]))
        return np.array([np.clip(v, -v_max, v_max), np.clip(k_w * err, -w_max, w_max)])

    return h


def _real_vector(name, value) -> np.ndarray:
    """A flat float vector; booleans and non-numbers are refused with an error naming ``name``."""
    from ._arrays import to_float

    arr = np.asarray(value)
    if arr.dtype == bool:
        raise InvalidArgumentError(f"{name}: must be numbers, got booleans")
    return to_float(name, arr).reshape(-1)


def _call_system(system, method: str, caller: str, *args):
    """system.<method>(*args); an exception it raises gets a note naming the method and caller."""
    try:
        return getattr(system, method)(*args)
    except Exception as exc:
        if hasattr(exc, "add_note"):  # Python ≥ 3.11
            exc.add_note(f"(raised in system.{method}, called by etmpc.{caller})")
        raise


def lqr_terminal_controller(system, Q, R, reference, u_ref=None, u_min=None, u_max=None, max_iter: int = 100_000):
    """A default terminal controller h(x) for any system: the LQR of f linearised at the reference.

    h(x) = clip(u_ref − K (x − r*), u_min, u_max), with K from the discrete algebraic Riccati
    equation P = Q + AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA, iterated from P = Q to convergence (tested
    against scipy's DARE). :class:`EventTriggeredMPC` uses it with the MPC's Q and R for every
    system but the unicycle.

    Parameters
    ----------
    system : object
        Has ``jacobians(x, u) -> (A, B)``; linearised at (reference, u_ref).
    Q : array_like, shape (n, n)
        The state weight.
    R : array_like, shape (m, m)
        The input weight.
    reference : array_like, shape (n,)
        r*, the linearisation point (an equilibrium with u_ref, for the LQR to make sense).
    u_ref : array_like of shape (m,), optional
        The equilibrium input (zeros by default).
    u_min, u_max : array_like of shape (m,), optional
        The input box the output is clipped to.
    max_iter : int, default 100000
        The most Riccati iterations.

    Returns
    -------
    callable
        h(x) for x of shape (n,), returning u of shape (m,); its ``K`` (m, n) is the gain.

    Raises
    ------
    InvalidArgumentError
        (A, B) is not stabilisable (the iteration diverges).

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> cart = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])   # a double integrator
    >>> h = etmpc.lqr_terminal_controller(cart, np.eye(2), [[0.1]], reference=[0, 0], u_min=[-1], u_max=[1])
    >>> h.K.shape, h([0.0, 0.0]), h([100.0, 0.0])
    ((1, 2), array([0.]), array([-1.]))
    """
    r = _real_vector("reference", reference)
    Q, R = np.atleast_2d(np.asarray(Q, dtype=float)), np.atleast_2d(np.asarray(R, dtype=float))
    m = R.shape[0]
    if r.shape != (Q.shape[0],) or not np.all(np.isfinite(r)):
        raise InvalidArgumentError(
            f"reference: needs {Q.shape[0]} finite entries (Q is {Q.shape}), got {np.shape(reference)}"
        )
    ur = np.zeros(m) if u_ref is None else np.asarray(u_ref, dtype=float).reshape(-1)
    A, B = (
        np.atleast_2d(np.asarray(M, dtype=float))
        for M in _call_system(system, "jacobians", "lqr_terminal_controller", r, ur)
    )
    B = B.reshape(A.shape[0], m)
    P = Q.copy()
    for _ in range(max_iter):
        if np.max(np.abs(P)) > 1e100:  # diverging: not stabilisable
            break
        S = R + B.T @ P @ B
        K = np.linalg.solve(S, B.T @ P @ A)
        P_next = Q + A.T @ P @ (A - B @ K)
        P_next = 0.5 * (P_next + P_next.T)
        if not np.all(np.isfinite(P_next)):
            break
        if np.max(np.abs(P_next - P)) <= 1e-12 * (1 + np.max(np.abs(P))):
            K = np.linalg.solve(R + B.T @ P_next @ B, B.T @ P_next @ A)
            lo = -np.inf if u_min is None else np.asarray(u_min, dtype=float)
            hi = np.inf if u_max is None else np.asarray(u_max, dtype=float)
            return _Lqr(K, r, ur, lo, hi)
        P = P_next
    raise InvalidArgumentError(
        "system: its linearisation at the reference is not stabilisable (the Riccati iteration "
        "does not converge); give a terminal_controller"
    )


@dataclass(frozen=True)
class _Lqr:
    """h(x) = clip(u_ref − K (x − r), lo, hi)."""

    K: np.ndarray
    reference: np.ndarray
    u_ref: np.ndarray
    lo: np.ndarray | float
    hi: np.ndarray | float

    def __call__(self, x):
        return np.clip(self.u_ref - self.K @ (np.asarray(x, dtype=float) - self.reference), self.lo, self.hi)


def equilibrium_input(system, reference, compensator=None, u_min=None, u_max=None, u0=None, tol: float = 1e-10):
    """The input that holds the prediction model f + g at the reference: f̂(r*, u) = r*.

    The input reference a set point needs (a pendulum held off the vertical, a tank level with an
    outflow): the MPC's ‖u − u_ref‖²_R and the LQR terminal controller are then centred at it.
    With a learned compensator g it is the equilibrium of the model the controller predicts with,
    so a plant that differs from f is held at r* without an offset once g has learned the
    difference. Solved by Gauss–Newton on ‖f(r*, u) + g(r*, u) − r*‖² with a backtracking line
    search, projected onto the input box; where that stalls (e.g. B = 0 at u0) it starts again
    from the box's centre and the points halfway to its corners.

    Parameters
    ----------
    system : object
        The nominal model f: anything with ``f(x, u)`` and ``jacobians(x, u) -> (A, B)`` (the
        built-ins, :class:`~etmpc.CasadiSystem`, your own).
    reference : array_like, shape (n,)
        r*.
    compensator : LSSVR or OnlineLSSVR, optional
        g over z = (x, u) with n outputs (an empty OnlineLSSVR counts as g = 0).
    u_min, u_max : array_like of shape (m,), optional
        The input box (default unbounded).
    u0 : array_like of shape (m,), optional
        Where the iteration starts (default zeros, clipped to the box).
    tol : float, default 1e-10
        Stops when ‖f̂(r*, u) − r*‖ ≤ tol · (1 + ‖r*‖), a number in (0, 1).

    Returns
    -------
    numpy.ndarray, shape (m,)

    Raises
    ------
    InvalidArgumentError
        No input in the box holds the model at r* (the residual stays above max(tol, 1e-6) ·
        (1 + ‖r*‖) from u0, the box's centre and its half-corners; the message gives the best
        input found and its residual), or a bad argument (named).

    Examples
    --------
    A damped pendulum (θ, ω) held at θ = 0.5 rad needs the torque m·g·l·sin 0.5:

    >>> import numpy as np, etmpc
    >>> class Pendulum:
    ...     nx, nu, dt = 2, 1, 0.05
    ...     def f(self, x, u):
    ...         return np.array([x[0] + self.dt * x[1], x[1] + self.dt * (-9.81 * np.sin(x[0]) - 0.1 * x[1] + u[0])])
    ...     def jacobians(self, x, u):
    ...         A = np.array([[1.0, self.dt], [-self.dt * 9.81 * np.cos(x[0]), 1.0 - 0.1 * self.dt]])
    ...         return A, np.array([[0.0], [self.dt]])
    >>> u = etmpc.equilibrium_input(Pendulum(), [0.5, 0.0], u_min=[-10], u_max=[10])
    >>> bool(np.isclose(u[0], 9.81 * np.sin(0.5)))
    True
    """
    u, res, r = _equilibrium_search(system, reference, compensator, u_min, u_max, u0, tol)
    scale = 1.0 + np.linalg.norm(r)
    if not np.linalg.norm(res) <= max(tol, 1e-6) * scale:
        raise InvalidArgumentError(
            f"reference: no input in the box holds the model at {r.tolist()}; the closest found, u = {u.tolist()}, "
            f"leaves ‖f̂(r*, u) − r*‖ = {np.linalg.norm(res):.3g}"
        )
    return u


def _equilibrium_search(system, reference, compensator, u_min, u_max, u0, tol, nu=None):
    """(u, residual, r) of the projected Gauss–Newton search of :func:`equilibrium_input`, from u0
    and, where that stalls above tol, from the box's centre and half-corners: the best found."""
    from ._arrays import to_float

    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)) or not 0 < tol < 1:
        raise InvalidArgumentError(f"tol: must be a number in (0, 1), got {tol!r}")
    r = to_float("reference", reference).reshape(-1)
    if not np.all(np.isfinite(r)):
        raise InvalidArgumentError("reference: contains NaN or infinite values")
    n = r.size
    nx = getattr(system, "nx", None)
    if isinstance(nx, (int, np.integer)) and not isinstance(nx, bool) and nx != n:
        raise InvalidArgumentError(f"reference: needs {nx} entries for this system, got {n}")
    m = _input_count(system, u_min, u_max, u0, nu)
    lo = np.full(m, -np.inf) if u_min is None else to_float("u_min", u_min).reshape(-1)
    hi = np.full(m, np.inf) if u_max is None else to_float("u_max", u_max).reshape(-1)
    if lo.shape != (m,) or hi.shape != (m,):
        raise InvalidArgumentError(f"u_min, u_max: need {m} entries each")
    if np.any(np.isnan(lo) | np.isnan(hi)) or np.any(lo > hi) or np.any(lo == np.inf) or np.any(hi == -np.inf):
        raise InvalidArgumentError("u_min, u_max: must not be NaN, and u_min <= u_max with a finite or open side each")
    start = np.zeros(m) if u0 is None else to_float("u0", u0).reshape(-1)
    if start.shape != (m,) or not np.all(np.isfinite(start)):
        raise InvalidArgumentError(f"u0: needs {m} finite entries")
    g = compensator if compensator is not None and getattr(compensator, "n_samples_", 1) > 0 else None
    if g is not None and not (callable(getattr(g, "predict_one", None)) and callable(getattr(g, "jacobian", None))):
        raise InvalidArgumentError("compensator: must be an etmpc.LSSVR or etmpc.OnlineLSSVR (predict_one, jacobian)")

    def residual(v):
        out = np.asarray(_call_system(system, "f", "equilibrium_input", r, v), dtype=float).reshape(-1)
        if out.shape != (n,):
            raise InvalidArgumentError(f"system: f(x, u) returned {out.size} values for a reference of {n} states")
        if g is not None:
            gv = np.asarray(g.predict_one(np.concatenate([r, v])), dtype=float).reshape(-1)
            if gv.shape != (n,):
                raise InvalidArgumentError(f"compensator: predicts {gv.size} outputs, the system has {n} states")
            out = out + gv
        return out - r

    def jacobian_u(v):
        Bv = np.asarray(_call_system(system, "jacobians", "equilibrium_input", r, v)[1], dtype=float)
        if Bv.size != n * m:
            raise InvalidArgumentError(f"system: jacobians(x, u) returned B with {Bv.size} entries, expected {n}×{m}")
        Bv = Bv.reshape(n, m)
        if g is not None:
            J = np.asarray(g.jacobian(np.concatenate([r, v])), dtype=float)
            if J.size != n * (n + m):
                raise InvalidArgumentError(f"compensator: its Jacobian is {J.shape}, expected ({n}, {n + m})")
            Bv = Bv + J.reshape(n, n + m)[:, n:]
        return Bv

    def search(u):
        u = np.clip(u, lo, hi)
        res = residual(u)
        for _ in range(100):
            if np.linalg.norm(res) <= tol * scale:
                break
            Bu = jacobian_u(u)
            if not (np.all(np.isfinite(Bu)) and np.all(np.isfinite(res))):
                break
            du = np.linalg.lstsq(Bu, -res, rcond=None)[0]
            t, improved = 1.0, False
            while t > 1e-8:
                trial = np.clip(u + t * du, lo, hi)
                res_t = residual(trial)
                if np.linalg.norm(res_t) < np.linalg.norm(res):
                    u, res, improved = trial, res_t, True
                    break
                t *= 0.5
            if not improved:
                break
        return u, res

    scale = 1.0 + np.linalg.norm(r)
    best = search(start)
    if not np.linalg.norm(best[1]) <= tol * scale:
        bounded = np.isfinite(lo) & np.isfinite(hi)
        centre = np.where(bounded, (np.where(bounded, lo, 0) + np.where(bounded, hi, 0)) / 2, np.clip(0.0, lo, hi))
        half = np.where(bounded, (np.where(bounded, hi, 1) - np.where(bounded, lo, 0)) / 2, 1.0)
        corners = np.array(np.meshgrid(*[[-0.5, 0.5]] * m, indexing="ij")).reshape(m, -1).T
        for c in [np.zeros(m), *corners[: 2**6]]:  # at most 64 corners
            found = search(centre + c * half)
            if np.linalg.norm(found[1]) < np.linalg.norm(best[1]):
                best = found
            if np.linalg.norm(best[1]) <= tol * scale:
                break
    return best[0], best[1], r


def _input_count(system, u_min, u_max, u0, nu) -> int:
    """m: an explicit count, else the system's ``nu``, else the size of the box or of u0."""
    count = nu if nu is not None else getattr(system, "nu", None)
    if count is None:
        for given in (u_min, u_max, u0):
            if given is not None and np.size(given) >= 1:
                return int(np.size(given))
        raise InvalidArgumentError("system: needs an nu attribute (the number of inputs), or give u_min/u_max or u0")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise InvalidArgumentError(f"system: nu must be an integer >= 1, got {count!r}")
    return int(count)


def _plant_step(plant, x, u):
    """The plant's next state; as for the MPC's systems, (n,), a column (n, 1) or a list."""
    if hasattr(plant, "f"):
        out = plant.f(x, u)
    elif hasattr(plant, "step"):
        out = plant.step(x, u)
    elif callable(plant):
        out = plant(x, u)
    else:
        raise InvalidArgumentError("plant: must have f(x, u) or step(x, u), or be callable")
    out = np.asarray(out, dtype=float)
    return out.reshape(-1) if out.ndim == 2 and out.shape[1] == 1 else out


@dataclass(frozen=True)
class SafetyDecision:
    """A solve forced by the safety rule of :class:`EventTriggeredMPC` (the fields of a
    :class:`~etmpc.Decision`)."""

    rule: str
    """"bound_exceeded" (a measured error passed the bound the analysis assumes) or "left_box"
    (the state left the box the constants hold for)."""
    lhs: float
    """The measured error (bound_exceeded) or how far the state is outside the box (left_box)."""
    rhs: float
    """The bound it passed (bound_exceeded), 0 for left_box."""
    j: int
    """Steps since the last solve."""
    solve: bool = True
    """Always True."""


class EventTriggeredMPC:
    """An MPC that re-solves only when its trigger fires (or every step for a periodic one).

    Use it step by step on a real plant, or through :func:`simulate`:

    ```python
    ctrl.reset(reference)
    while running:
        u = ctrl.step(measure())   # decide, solve if needed, learn from consecutive states
        apply(u)
    ctrl.observe(measure())        # optional: the final state and its transition
    res = ctrl.result()            # the SimulationResult so far
    ```

    At each :meth:`step` the controller (1) learns from the transition into the measured x, (2)
    asks the trigger, with x − r* and the measured error e = ‖x − x̂(k|s)‖ of the plan in force,
    and the safety rule, whether to solve, (3) solves if so, warm-started from the plan in force
    (inputs, states and multipliers), and (4) returns the input of control law (13): the next
    input of the plan, or h(x) once the plan is spent.

    Parameters
    ----------
    mpc : etmpc.MPC
        The optimal control problem; its ``system`` is the nominal model f.
    trigger : PaperTrigger | MeasuredErrorTrigger | PeriodicTrigger
        The event rule (anything with ``reset()``, ``solved(x_err)`` and ``check(x_err, e)``).
        Its ``bound`` is refreshed with the ε estimate at every step when a learner is used.
    learner : OnlineLSSVR, optional
        The compensator g, learned online from (x_k, u_k) → x_(k+1) − f(x_k, u_k); None gives the
        standard event-triggered MPC on the MPC's own model (f, or f + the fixed ``compensator``
        the MPC was made with). :meth:`reset` empties it and gives it
        ``pretrain`` again, so that a reused controller repeats its run.
    terminal_controller : callable h(x) -> u, optional
        Used by the control law (13) once the plan is spent; default
        :func:`unicycle_terminal_controller` for the unicycle (whose linearisation at rest is not
        stabilisable), else :func:`lqr_terminal_controller` of the MPC's Q and R at (r*, u_ref)
        (u_ref, with a warning, where the linearisation at the reference is not stabilisable).
    eps_safety : float, default 1.5
        ε is ``eps_safety`` (≥ 1) × the largest measured one-step error ‖x_(k+1) − f̂(x_k, u_k)‖
        over the last ``eps_window`` steps (before those, from the learner's leave-one-out
        residuals).
    eps_window : int, default 20
        The number of recent steps of the ε estimate.
    tighten : bool
        Shrink the state box by the radii of (12) with the current ε (needs ``constants``;
        skipped, and recorded, where a tightened box would be empty).
    pretrain : (Z, D), optional
        Samples of z = (x, u) (l, n + m) and d = x⁺ − f(x, u) (l, n) given to the learner before
        each run.
    constants : Constants, optional
        The constants of the analysis: used for the tightening, by the safety rule (the radii
        of (12)), and recorded in the results.
    safety : bool
        Force a solve when the analysis' assumptions fail (rule "bound_exceeded"): the measured
        one-step error of the prediction model passed the bound in force (ε or γ), or the
        prediction error e(k|s) passed what that bound allows after j steps (radius j of (12)
        when ``constants`` are given, else j × the bound); or when the state leaves
        ``safety_box`` (rule "left_box"). The paper's rules relax as ‖x − r*‖ grows, so without
        it a falling plant can run on a stale plan.
    safety_box : (x_min, x_max), optional
        The box the constants were computed over; default the MPC's state box.
    safety_threshold : {"auto", "radii", "linear"}, default "auto"
        What the safety rule allows the prediction error j steps after a solve: radius j of (12)
        (``"radii"``, needs ``constants``), or j × the bound in force (``"linear"``); ``"auto"``
        takes the radii where ``constants`` are given. With a large L_f̂ (states in very
        different units) the radii grow like L_f̂ʲ and the check cannot fire after the first
        steps (a warning says so); ``"linear"`` keeps it useful there.
    first_solve : {"cold", "multistart"}, default "cold"
        How a run's first plan is found: one cold solve, or :meth:`MPC.solve_multistart` (the
        best of several starting points, ~1 + 2^m solves once per run; later solves are
        warm-started from the plan in force and stay in its basin).
    name : str, optional
        Used in results; default "lssvr_etmpc" with a learner, else "standard_etmpc".

    Attributes
    ----------
    mpc, trigger, learner
        As given.
    eps_safety : float
    eps_window : int
    tighten : bool
        As given.

    Raises
    ------
    InvalidArgumentError
        A trigger without ``reset``/``solved``/``check``, a learner that is not an
        :class:`~etmpc.OnlineLSSVR`, pre-training data of the wrong shape, or a bad option.

    Examples
    --------
    A double integrator whose plant has 20 % more input gain than the model, solved every
    third step:

    >>> import numpy as np, etmpc
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([0.005, 0.1])
    >>> mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2),
    ...                 u_min=[-1], u_max=[1], x_min=[-5, -5], x_max=[5, 5])
    >>> plant = etmpc.LinearSystem(A, 1.2 * B)
    >>> ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=3))
    >>> ctrl.reset(np.zeros(2))
    >>> x = np.array([1.0, 0.0])
    >>> for k in range(6):
    ...     u = ctrl.step(x)
    ...     x = plant.f(x, u)
    >>> ctrl.observe(x)
    >>> res = ctrl.result()
    >>> res.triggered.tolist(), res.trigger_rules[:2], res.states.shape
    ([True, False, False, True, False, False], ('initial', 'periodic'), (7, 2))
    """

    def __init__(
        self,
        mpc,
        trigger,
        learner: OnlineLSSVR | None = None,
        terminal_controller=None,
        eps_safety: float = 1.5,
        eps_window: int = 20,
        tighten: bool = False,
        pretrain=None,
        constants=None,
        name: str | None = None,
        safety: bool = True,
        safety_box=None,
        safety_threshold: str = "auto",
        first_solve: str = "cold",
    ):
        if not (math.isfinite(eps_safety) and eps_safety >= 1.0):
            raise InvalidArgumentError(f"eps_safety: must be a finite factor >= 1, got {eps_safety}")
        if isinstance(eps_window, bool) or not isinstance(eps_window, (int, np.integer)) or eps_window < 1:
            raise InvalidArgumentError(f"eps_window: must be an integer >= 1, got {eps_window!r}")
        if learner is not None and not isinstance(learner, OnlineLSSVR):
            raise InvalidArgumentError(f"learner: must be an etmpc.OnlineLSSVR or None, got {type(learner).__name__}")
        from .bounds import Trigger

        if not isinstance(trigger, Trigger):
            missing = [m for m in ("reset", "solved", "check") if not callable(getattr(trigger, m, None))]
            raise InvalidArgumentError(
                f"trigger: must implement etmpc.Trigger (reset, solved, check); missing {', '.join(missing)}"
            )
        self.mpc, self.trigger, self.learner = mpc, trigger, learner
        self.terminal_controller = terminal_controller
        """h(x) as given (None: the default, chosen at each :meth:`reset`)."""
        self.eps_safety, self.eps_window, self.tighten = float(eps_safety), int(eps_window), bool(tighten)
        self.constants = constants
        """The constants, as given (or None)."""
        self.name = name or ("lssvr_etmpc" if learner is not None else "standard_etmpc")
        """The name used in results."""
        self.safety = bool(safety)
        """Whether the safety rule is on."""
        if safety_box is None:
            safety_box = (mpc.x_min, mpc.x_max)
        lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in safety_box)
        if lo.shape != (mpc.nx,) or hi.shape != (mpc.nx,) or np.any(np.isnan(lo) | np.isnan(hi)) or np.any(lo > hi):
            raise InvalidArgumentError(
                f"safety_box: must be (x_min, x_max) with {mpc.nx} entries each and x_min <= x_max"
            )
        self.safety_box = (lo, hi)
        """(x_min, x_max) of the safety rule's ``left_box``, two arrays of shape (n,)."""
        if not isinstance(first_solve, str) or first_solve not in ("cold", "multistart"):
            raise InvalidArgumentError(f"first_solve: must be 'cold' or 'multistart', got {first_solve!r}")
        self.first_solve = first_solve
        """How a run's first plan is found: "cold" or "multistart"."""
        if constants is not None and int(getattr(constants, "horizon", mpc.horizon)) != mpc.horizon:
            raise InvalidArgumentError(
                f"constants: computed for horizon {constants.horizon}, the MPC's is {mpc.horizon}"
            )
        if not isinstance(safety_threshold, str) or safety_threshold not in ("auto", "radii", "linear"):
            raise InvalidArgumentError(
                f"safety_threshold: must be 'auto', 'radii' or 'linear', got {safety_threshold!r}"
            )
        if safety_threshold == "radii" and constants is None:
            raise InvalidArgumentError("safety_threshold: 'radii' needs constants")
        radii = safety_threshold == "radii" or (safety_threshold == "auto" and constants is not None)
        self.safety_threshold = "radii" if radii else "linear"
        """What the safety rule checks the prediction error against: "radii" or "linear"."""
        if self.safety and radii:
            growth = constants.radii(1.0)
            if growth[-1] > 1e3 * mpc.horizon:
                j = int(np.argmax(growth > 1e3))
                warnings.warn(
                    f"safety_threshold: radius j of (12) is {growth[-1]:.3g}·ε at j = N (L_f̂ = {constants.lfhat:.4g}); "
                    f"from j = {j} on it allows a prediction error over 1000·ε and the safety rule's error check "
                    "cannot fire there; safety_threshold='linear' checks it against j·ε",
                    RuntimeWarning,
                    stacklevel=2,
                )
        if pretrain is not None:
            if learner is None:
                raise InvalidArgumentError("pretrain: needs a learner")
            Z, D = (np.asarray(a, dtype=float) for a in pretrain)
            if Z.ndim != 2 or Z.shape[1] != mpc.nx + mpc.nu or D.shape != (Z.shape[0], mpc.nx):
                raise InvalidArgumentError(
                    f"pretrain: needs Z of shape (l, {mpc.nx + mpc.nu}) = (x, u) rows and D of shape "
                    f"(l, {mpc.nx}), got {Z.shape} and {D.shape}"
                )
            learner.extend(Z, D)
            pretrain = (Z, D)
        self._pretrain = pretrain
        self._run: _Run | None = None
        self._in_use = threading.RLock()

    @contextmanager
    def _exclusive(self, caller: str):
        """One thread at a time: a second thread's call raises instead of interleaving with the
        run in progress (the holding thread may re-enter, as :func:`simulate` does)."""
        if not self._in_use.acquire(blocking=False):
            raise ConcurrentUseError(
                f"{caller}: this controller is in use by another thread (a run is one sequence of reset/step "
                "calls); give each thread its own EventTriggeredMPC"
            )
        try:
            yield
        finally:
            self._in_use.release()

    def _h(self, reference, u_ref):
        if self.terminal_controller is not None:
            return self.terminal_controller
        from ._core import Unicycle

        mpc = self.mpc
        if isinstance(mpc.system, Unicycle):
            return unicycle_terminal_controller(reference, v_max=mpc.u_max[0], w_max=mpc.u_max[1])
        try:
            return lqr_terminal_controller(
                mpc.system, mpc.Q, mpc.R, reference, u_ref=u_ref, u_min=mpc.u_min, u_max=mpc.u_max
            )
        except InvalidArgumentError as exc:
            # e.g. a vehicle at rest: no linear feedback exists there; the plan rarely runs out
            warnings.warn(f"{exc}; the terminal controller falls back to u_ref", RuntimeWarning, stacklevel=3)
            return lambda x: np.array(u_ref, dtype=float)

    def initial_eps(self) -> float:
        """ε before any online data.

        Returns
        -------
        float
            ``eps_safety`` × the largest norm of the learner's leave-one-out residuals (rows of
            its pre-training), or, without a learner (or data), the trigger's own ``bound`` (γ).
        """
        if self.learner is not None and self.learner.n_samples_ >= 2:
            loo = np.atleast_2d(self.learner.loo_residuals())
            return float(self.eps_safety * np.max(np.linalg.norm(loo.reshape(loo.shape[0], -1), axis=1)))
        return float(getattr(self.trigger, "bound", 0.0))

    def reset(self, reference, u_ref=None) -> None:
        """Starts a run towards ``reference``.

        The trigger forgets its solves, the learner starts again from its pre-training, no plan
        is in force (the first :meth:`step` solves).

        Parameters
        ----------
        reference : array_like, shape (n,)
            r*, inside the MPC's state box.
        u_ref : array_like of shape (m,) or "equilibrium", optional
            The input reference of every solve's ‖u − u_ref‖²_R and the default terminal
            controller's centre: zeros by default (the paper's ‖u‖²_R), a fixed input, or
            ``"equilibrium"``: the input that holds the prediction model f + g at r*
            (:func:`equilibrium_input`), recomputed with the learner at every solve, so that a
            set point with a non-zero holding input is tracked without an offset once g has
            learned the plant.

        Raises
        ------
        InvalidArgumentError
            A reference of the wrong shape, not finite, or outside the state box; a u_ref of the
            wrong shape, outside the input box, or (``"equilibrium"``) no input in the box that
            holds f at r*.
        """
        with self._exclusive("reset"):
            return self._reset(reference, u_ref)

    def _reset(self, reference, u_ref=None) -> None:
        mpc = self.mpc
        ref = _real_vector("reference", reference)
        if ref.shape != (mpc.nx,) or not np.all(np.isfinite(ref)):
            raise InvalidArgumentError(f"reference: needs {mpc.nx} finite entries, got {np.asarray(reference).shape}")
        for c in range(mpc.nx):
            if not (mpc.x_min[c] <= ref[c] <= mpc.x_max[c]):
                raise InvalidArgumentError(f"reference: entry {c} = {ref[c]} lies outside the state box")
        equilibrium = isinstance(u_ref, str)
        if equilibrium and u_ref != "equilibrium":
            raise InvalidArgumentError(f"u_ref: must be an array of {mpc.nu} inputs or 'equilibrium', got {u_ref!r}")
        if u_ref is None or equilibrium:
            ur = np.zeros(mpc.nu)
        else:
            ur = np.asarray(u_ref, dtype=float).reshape(-1)
            if ur.shape != (mpc.nu,) or not np.all(np.isfinite(ur)):
                raise InvalidArgumentError(f"u_ref: needs {mpc.nu} finite entries, got {np.asarray(u_ref).shape}")
            if np.any(ur < mpc.u_min) or np.any(ur > mpc.u_max):
                raise InvalidArgumentError(f"u_ref: {ur.tolist()} lies outside the input box")
        self._run = None  # no run in force until this one has started
        self.trigger.reset()
        if self.learner is not None:
            self.learner.clear()
            if self._pretrain is not None:
                self.learner.extend(*self._pretrain)
        if equilibrium:  # of the model the first solve predicts with
            ur = self._equilibrium(ref, self._compensator())
        self._run = _Run(
            ref,
            self._h(ref, ur),
            self.initial_eps(),
            deque(maxlen=self.eps_window),
            u_ref=ur,
            u_ref_equilibrium=equilibrium,
        )

    def _equilibrium(self, reference, learner):
        mpc = self.mpc
        return equilibrium_input(mpc.system, reference, learner, u_min=mpc.u_min, u_max=mpc.u_max)

    def _learned_equilibrium(self, run, learner):
        """The input that holds f + g at r* for this solve: the least-squares one (with a warning,
        once per run) where the learned model holds none exactly, e.g. g has picked up noise in
        a state the input cannot reach."""
        mpc = self.mpc
        u, res, r = _equilibrium_search(mpc.system, run.reference, learner, mpc.u_min, mpc.u_max, run.u_ref, 1e-10)
        if np.linalg.norm(res) > 1e-6 * (1.0 + np.linalg.norm(r)) and not run.warned_equilibrium:
            run.warned_equilibrium = True
            warnings.warn(
                f"u_ref: the learned model f + g holds no input at r* exactly (‖f̂(r*, u) − r*‖ = "
                f"{np.linalg.norm(res):.3g} at best); using that least-squares input",
                RuntimeWarning,
                stacklevel=3,
            )
        return u

    @property
    def last_decision(self):
        """The decision of the latest :meth:`step`: a trigger's :class:`~etmpc.Decision` or a
        :class:`SafetyDecision` (None before the first step)."""
        return None if self._run is None or not self._run.rules else self._run.last_decision

    def _require_run(self) -> _Run:
        if self._run is None:
            raise InvalidArgumentError("reset: call ctrl.reset(reference) first, to start a run")
        return self._run

    def observe(self, x) -> None:
        """Records a measured state and learns from the transition of the last step into it.

        :meth:`step` calls it; call it yourself for the first state before a step (optional) and
        for the final state of a run (so that :meth:`result` has it).

        Parameters
        ----------
        x : array_like, shape (n,)
            The measured state.

        Raises
        ------
        InvalidArgumentError
            Before :meth:`reset`, a wrong shape, a non-finite value, or a state observed twice
            without a step in between.
        """
        with self._exclusive("observe"):
            return self._observe(x)

    def _observe(self, x) -> None:
        run = self._require_run()
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.mpc.nx,) or not np.all(np.isfinite(x)):
            raise InvalidArgumentError(f"x: a measured state needs {self.mpc.nx} finite entries, got {x}")
        if not run.pending:
            if run.states:
                raise InvalidArgumentError("x: this state was already observed; call step(x) to act on it")
            run.states.append(x.copy())
            return
        x_prev, u_prev = run.states[-1], run.inputs[-1]
        f_nom = np.asarray(self.mpc.system.f(x_prev, u_prev), dtype=float)
        z = np.concatenate([x_prev, u_prev])
        learner = self.learner
        g = self._compensator()
        g_k = np.zeros(self.mpc.nx) if g is None else np.asarray(g.predict_one(z), dtype=float).reshape(-1)
        d_k = x - f_nom
        # the one-step error of the prediction model, and the bound the last step assumed it under
        run.model_error = float(np.linalg.norm(d_k - g_k))
        run.assumed_bound = float(getattr(self.trigger, "bound", 0.0) or 0.0)
        run.recent.append(run.model_error)
        if learner is not None:
            learner.update(z, d_k)
            run.eps = self.eps_safety * max(run.recent)
        run.dist.append(d_k)
        run.dist_pred.append(g_k)
        run.states.append(x.copy())
        run.pending = False

    def _compensator(self):
        """g of the prediction model: the learner once it has data, without a learner the MPC's
        own (fixed) compensator, else None."""
        if self.learner is None:
            return self.mpc.compensator
        return self.learner if self.learner.n_samples_ > 0 else None

    def _safety_check(self, run, x, e):
        if not self.safety:
            return None
        lo, hi = self.safety_box
        outside = float(np.max(np.concatenate([lo - x, x - hi, [0.0]])))
        if outside > 0:
            return SafetyDecision("left_box", outside, 0.0, run.since)
        if run.plan is None:
            return None
        if run.model_error > run.assumed_bound > 0:
            return SafetyDecision("bound_exceeded", run.model_error, run.assumed_bound, run.since)
        allowed, j = self._allowed_error(run), run.since
        if j > 0 and e > allowed:
            return SafetyDecision("bound_exceeded", e, allowed, j)
        return None

    def _allowed_error(self, run) -> float:
        """The prediction error the safety rule allows j = run.since steps after a solve: radius j
        of (12) with the bound in force, or j × the bound (``safety_threshold``); NaN where the
        rule is off or no bound is in force."""
        bound = getattr(self.trigger, "bound", None)
        if not self.safety or bound is None or not bound > 0:  # nothing to check e against
            return math.nan
        j = run.since
        if self.safety_threshold == "radii":
            return float(self.constants.radii(float(bound))[min(j, self.mpc.horizon)])
        return j * float(bound)

    def step(self, x) -> np.ndarray:
        """Acts on the measured state: learns, decides, solves if needed, returns the input.

        Parameters
        ----------
        x : array_like, shape (n,)
            The newest measured state (observed here unless :meth:`observe` just recorded it).

        Returns
        -------
        numpy.ndarray, shape (m,)
            The input of control law (13), clipped to the input box.

        Raises
        ------
        InvalidArgumentError
            Before :meth:`reset`, or an x other than the state just observed.
        """
        with self._exclusive("step"):
            return self._step(x)

    def _step(self, x) -> np.ndarray:
        run = self._require_run()
        if run.pending or not run.states:
            self.observe(x)
        else:
            given = np.asarray(x, dtype=float).reshape(-1)
            if given.shape != run.states[-1].shape or not np.array_equal(given, run.states[-1]):
                if run.retry is None:
                    raise InvalidArgumentError(
                        "x: differs from the state observed last; step(x) acts on the newest measurement, "
                        "observe(x) records the final one of a run"
                    )
                if given.shape != (self.mpc.nx,) or not np.all(np.isfinite(given)):
                    raise InvalidArgumentError(f"x: a measured state needs {self.mpc.nx} finite entries, got {given}")
                # The last step raised before acting: this measurement replaces the one it could not
                # act on (nothing is learned from it, as the input applied in between is unknown).
                run.states[-1] = given.copy()
        x = run.states[-1]
        mpc, trig, learner = self.mpc, self.trigger, self.learner
        x_err = x - run.reference
        if learner is not None and hasattr(trig, "bound"):
            trig.bound = run.eps
        e = 0.0 if run.plan is None else float(np.linalg.norm(x - run.predicted()))
        allowed = self._allowed_error(run) if run.plan is not None else math.nan
        if run.retry is not None:  # the decision of the step that raised, so the trigger counts it once
            decision = run.retry
        else:
            decision = trig.check(x_err, e)
            if not decision.solve:
                decision = self._safety_check(run, x, e) or decision
            run.retry = decision  # until this step has acted
        solve_t, solve_it, solve_st = math.nan, 0, None
        if decision.solve:
            radii = None
            if self.tighten and self.constants is not None:
                radii = self.constants.radii(run.eps)
                half = (np.array(mpc.x_max) - np.array(mpc.x_min)) / 2
                if np.any(radii[:, None] > half[None, :]):
                    radii, run.tightening_skipped = None, run.tightening_skipped + 1
            N = mpc.horizon
            warm = run.plan.shifted(None, run.since) if run.plan is not None and run.since <= N else None
            comp = self._compensator()
            if run.u_ref_equilibrium and comp is not None:
                run.set_u_ref(self._learned_equilibrium(run, comp))
            options = dict(tightening=radii, compensator=comp, u_ref=run.u_ref)
            if run.plan is None and self.first_solve == "multistart":
                sol = mpc.solve_multistart(x, run.reference, **options)
            else:
                sol = mpc.solve(x, run.reference, warm_start=warm, **options)
            solve_t, solve_it, solve_st = sol.solve_time, sol.iterations, sol.status
            if not sol.success:
                run.qp_failures += 1
            # A plan that misses its constraints (state box, terminal set) still starts from the
            # measured state and beats the stale one; a failed QP's plan is only the old guess.
            if sol.status != Status.QP_FAILED or run.plan is None:
                run.plan, run.since = sol, 0
            trig.solved(x_err)
        # control law (13): the rest of the plan, then the terminal controller
        assert run.plan is not None  # the first step always solves
        plan_u = run.plan.inputs
        u = plan_u[run.since] if run.since < len(plan_u) else self._terminal_input(run, x)
        u = np.clip(u, mpc.u_min, mpc.u_max)
        run.retry = None
        run.allowed.append(allowed)
        run.record(decision, e, float(getattr(trig, "bound", math.nan)), solve_t, solve_it, solve_st, u)
        run.u_refs.append(run.u_ref.copy())
        run.since += 1
        run.pending = True
        return u.copy()

    def _terminal_input(self, run, x) -> np.ndarray:
        """h(x) once the plan has run out, checked (a wrong size or NaN would surface far from
        its cause, as an error of the plant's input)."""
        m = self.mpc.nu
        u = np.asarray(run.h(x), dtype=float)
        if u.size != m or not np.all(np.isfinite(u)):
            raise InvalidArgumentError(
                f"terminal_controller: h(x) returned {u.tolist()} (shape {u.shape}) {run.since} steps after the last "
                f"solve, where the plan had run out; it must return {m} finite inputs"
            )
        return u.reshape(m)

    def result(self) -> SimulationResult:
        """The run so far, with the states up to the last observed one.

        Returns
        -------
        SimulationResult
        """
        with self._exclusive("result"):
            return self._result()

    def _result(self) -> SimulationResult:
        run = self._require_run()
        n, m = self.mpc.nx, self.mpc.nu
        steps = len(run.inputs)
        if steps == 0:
            raise InvalidArgumentError("result: no step taken yet; call step(x) first")
        dt = getattr(self.mpc.system, "dt", None)
        states = np.array(run.states).reshape(-1, n)
        return SimulationResult(
            name=self.name,
            reference=run.reference,
            time=np.arange(len(states)) * (1.0 if dt is None else float(dt)),
            states=states,
            inputs=np.array(run.inputs).reshape(steps, m),
            triggered=np.array(run.triggered, dtype=bool),
            trigger_rules=tuple(run.rules),
            trigger_sides=np.array(run.sides, dtype=float).reshape(steps, 2),
            predicted_states=np.array(run.preds).reshape(-1, n),
            prediction_errors=np.array(run.errs, dtype=float),
            eps=np.array(run.eps_hist, dtype=float),
            solve_times=np.array(run.times, dtype=float),
            solve_iterations=np.array(run.iters, dtype=int),
            solve_status=tuple(run.statuses),
            disturbance=np.array(run.dist).reshape(-1, n),
            disturbance_predicted=np.array(run.dist_pred).reshape(-1, n),
            qp_failures=run.qp_failures,
            tightening_skipped=run.tightening_skipped,
            constants=self.constants.to_dict() if self.constants is not None else {},
            Q=self.mpc.Q,
            R=self.mpc.R,
            P=self.mpc.P,
            u_min=np.asarray(self.mpc.u_min, dtype=float),
            u_max=np.asarray(self.mpc.u_max, dtype=float),
            u_ref=np.array(run.u_refs).reshape(steps, m),
            dt=None if dt is None else float(dt),
            safety_threshold=np.array(run.allowed, dtype=float),
        )


@dataclass
class _Run:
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
    retry: Any = None
    """The decision of a step that raised before acting: the next step acts on it."""
    model_error: float = 0.0
    assumed_bound: float = math.inf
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
    u_refs: list = field(default_factory=list)
    allowed: list = field(default_factory=list)

    def set_u_ref(self, u_ref) -> None:
        """A new input reference; the default LQR terminal controller is re-centred on it."""
        self.u_ref = u_ref
        if isinstance(self.h, _Lqr):
            self.h = replace(self.h, u_ref=u_ref)

    def predicted(self) -> np.ndarray:
        """x̂(k|s) from the plan in force (its last state once the plan is spent)."""
        assert self.plan is not None  # predictions start with the first plan
        xs = self.plan.states
        return xs[self.since] if self.since < len(xs) else xs[-1]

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
        xs = self.plan.states
        self.preds.append(xs[self.since + 1] if self.since + 1 < len(xs) else xs[-1])


class SimulationError(EtmpcError, RuntimeError):
    """A plant or solver exception during :func:`simulate` (an :class:`~etmpc.errors.EtmpcError`
    and a ``RuntimeError``); ``result`` holds the run up to the failing step (None if it was the
    first), and the original exception is the ``__cause__``."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result
        """The :class:`SimulationResult` of the run up to the failing step (None when the first
        step failed)."""


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run. Arrays are indexed by step k = 0 … steps−1 unless noted.

    A frozen dataclass, like python-control's results; ``summary()`` gives the numbers of the
    paper's table and ``plot()`` the figure.
    """

    name: str
    """The controller's name."""
    reference: np.ndarray
    """r*, shape (n,)."""
    time: np.ndarray
    """Times of the states, shape (steps+1,): k · dt (the system's ``dt``, in its time unit),
    or the step k for a system without ``dt``."""
    states: np.ndarray
    """The measured states x_0 … x_steps, shape (steps+1, n) (steps rows for a run without its
    final observation)."""
    inputs: np.ndarray
    """The applied inputs, shape (steps, m)."""
    triggered: np.ndarray
    """Bool, shape (steps,): an optimal control problem was solved at k."""
    trigger_rules: tuple
    """The rule that decided at each step (steps strings): "initial", "eq19", "eq20", "eq21",
    "measured_error", "horizon_lapse", "periodic", "bound_exceeded", "left_box" or your rule's."""
    trigger_sides: np.ndarray
    """The deciding inequality's left and right sides, shape (steps, 2) (NaN where none)."""
    predicted_states: np.ndarray
    """x̂(k|s) from the plan in force, shape (steps+1, n)."""
    prediction_errors: np.ndarray
    """‖x_k − x̂(k|s)‖, shape (steps,), the e given to the trigger."""
    eps: np.ndarray
    """The disturbance bound given to the trigger at k (ε or γ), shape (steps,); NaN for a
    trigger without one."""
    solve_times: np.ndarray
    """Seconds per solve, shape (steps,), NaN where no solve."""
    solve_iterations: np.ndarray
    """SQP iterations (QPs) of the solve at k, shape (steps,), 0 where none."""
    solve_status: tuple
    """The solve's :class:`~etmpc.Status` at k (steps entries), None where none."""
    disturbance: np.ndarray
    """The true d(x_k, u_k) = x_(k+1) − f(x_k, u_k), shape (steps, n)."""
    disturbance_predicted: np.ndarray
    """g(x_k, u_k) before the update, shape (steps, n) (0 without a learner)."""
    qp_failures: int
    """Solves with ``success=False``."""
    tightening_skipped: int
    """Solves at which the tightening was skipped because a tightened box would be empty."""
    constants: dict = field(default_factory=dict)
    """``Constants.to_dict()`` of the controller's constants (empty without)."""
    Q: np.ndarray | None = None
    """The MPC's state weight (n, n), for :meth:`closed_loop_cost`."""
    R: np.ndarray | None = None
    """The MPC's input weight (m, m)."""
    P: np.ndarray | None = None
    """The MPC's terminal weight (n, n)."""
    u_min: np.ndarray | None = None
    """The input box's lower bounds (m,), for plots."""
    u_max: np.ndarray | None = None
    """The input box's upper bounds (m,), for plots."""
    u_ref: np.ndarray | None = None
    """The input reference of each step's cost (steps, m); None counts as zeros."""
    dt: float | None = None
    """The sample time (the system's ``dt``); None where the system has none and ``time``
    counts steps."""
    safety_threshold: np.ndarray | None = None
    """The prediction error the safety rule allowed at each step (steps,): radius j of (12), or
    j × the bound in force without constants; NaN where the rule was off or had no bound."""

    def plot(self, path=None, state_names=None, input_names=None):
        """The run on one figure (see :func:`etmpc.plot.plot_result`).

        Parameters
        ----------
        path : str or os.PathLike, optional
            Write the figure there (PNG, PDF, … by the suffix) and close it.
        state_names : sequence of str, optional
            n labels (default x0, x1, …).
        input_names : sequence of str, optional
            m labels (default u0, u1, …).

        Returns
        -------
        matplotlib.figure.Figure or None
            The figure when no ``path`` is given.
        """
        from .plot import plot_result

        return plot_result(self, path, state_names, input_names)

    def closed_loop_cost(self) -> float:
        """The MPC's own cost along the run.

        Returns
        -------
        float
            Σ_k ‖x_k − r*‖²_Q + ‖u_k − u_ref,k‖²_R over the steps, plus ‖x_final − r*‖²_P on
            the final state (when the run has one after its last input).

        Raises
        ------
        InvalidArgumentError
            A result made without the weights.
        """
        if self.Q is None:
            raise InvalidArgumentError("closed_loop_cost: this result has no weights (Q, R, P)")
        err = self.states - self.reference
        steps = len(self.inputs)
        du = self.inputs - (0.0 if self.u_ref is None else self.u_ref)
        stage = sum(err[k] @ self.Q @ err[k] + du[k] @ self.R @ du[k] for k in range(steps))
        # the terminal weight only on a final state after the last input (a partial run has none)
        terminal = err[steps] @ self.P @ err[steps] if len(self.states) > steps else 0.0
        return float(stage + terminal)

    def summary(self) -> dict:
        """The run's numbers, as in the paper's table.

        Returns
        -------
        dict
            ``triggers`` (solves), ``closed_loop_cost`` (:meth:`closed_loop_cost`),
            ``safety_solves`` (solves forced by the safety rule), ``tracking_cost``
            = Σ_(k=0…steps) ‖x_k − r*‖², ``final_error`` = ‖x_steps − r*‖, ``input_variation``
            = Σ_k ‖u_(k+1) − u_k‖₁, ``solve_time_median_ms``, ``solve_iterations_median`` and
            ``qp_failures``.
        """
        err = self.states - self.reference
        st = self.solve_times[np.isfinite(self.solve_times)]
        rules = [r for r, t in zip(self.trigger_rules, self.triggered) if t]
        return {
            "triggers": int(self.triggered.sum()),
            "closed_loop_cost": self.closed_loop_cost() if self.Q is not None else math.nan,
            "safety_solves": int(sum(r in ("bound_exceeded", "left_box") for r in rules)),
            "tracking_cost": float(np.sum(err**2)),
            "final_error": float(np.linalg.norm(err[-1])),
            "input_variation": float(np.sum(np.abs(np.diff(self.inputs, axis=0)))),
            "solve_time_median_ms": float(np.median(st) * 1e3) if st.size else 0.0,
            "solve_iterations_median": float(np.median(self.solve_iterations[self.triggered]))
            if self.triggered.any()
            else 0.0,
            "qp_failures": int(self.qp_failures),
        }


def simulate(
    plant, controller: EventTriggeredMPC, x0, steps: int, reference, progress: bool = False, u_ref=None
) -> SimulationResult:
    """Runs a controller against a plant: a thin loop over :meth:`EventTriggeredMPC.step`.

    It resets the controller first, so a reused controller gives an identical run.

    Parameters
    ----------
    plant : object or callable
        An etmpc system, any object with ``f(x, u)`` or ``step(x, u)``, or a callable
        ``plant(x, u)``, returning the next state (n,).
    controller : EventTriggeredMPC
        The controller.
    x0 : array_like, shape (n,)
        The initial state.
    steps : int
        The number of steps (≥ 1).
    reference : array_like, shape (n,)
        r*.
    progress : bool, default False
        A tqdm bar.
    u_ref : array_like of shape (m,) or "equilibrium", optional
        The input reference (see :meth:`EventTriggeredMPC.reset`).

    Returns
    -------
    SimulationResult
        With ``steps + 1`` states.

    Raises
    ------
    SimulationError
        The plant or the solver raised, or the plant returned a non-finite state; the partial
        run is in ``.result``.
    InvalidArgumentError
        A bad argument (raised as is).

    Examples
    --------
    The paper's plant under a periodic MPC every third step:

    >>> import numpy as np, etmpc
    >>> mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), horizon=20, Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3),
    ...                 u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf], x_max=[10, 10, np.inf])
    >>> ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=3))
    >>> res = etmpc.simulate(etmpc.Unicycle(dt=0.2, delta=0.4), ctrl, x0=[0, 0, 0], steps=10,
    ...                      reference=[5, 8, np.pi])
    >>> int(res.triggered.sum()), res.states.shape, sorted(res.summary())[:3]
    (4, (11, 3), ['closed_loop_cost', 'final_error', 'input_variation'])
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidArgumentError(f"steps: must be an integer >= 1, got {steps!r}")
    x = _real_vector("x0", x0)
    if x.shape != (controller.mpc.nx,) or not np.all(np.isfinite(x)):
        raise InvalidArgumentError(f"x0: needs {controller.mpc.nx} finite entries, got {np.shape(x0)}")
    with controller._exclusive("simulate"):
        controller.reset(reference, u_ref)
        iterator = range(steps)
        if progress:
            from tqdm import tqdm

            iterator = tqdm(iterator, desc=controller.name, leave=False)
        controller.observe(x)
        for k in iterator:
            try:
                u = controller.step(x)
                x = _plant_step(plant, x, u)
            except (KeyboardInterrupt, ConcurrentUseError):
                raise
            except Exception as exc:
                # The arguments were checked above: an error here comes from the plant, the solver or
                # a user callback (the terminal controller, the trigger), at this step.
                partial = controller.result() if k > 0 else None  # nothing to show before the first step
                raise SimulationError(f"step {k}: {type(exc).__name__}: {exc}", partial) from exc
            if x.shape != (controller.mpc.nx,) or not np.all(np.isfinite(x)):
                raise SimulationError(
                    f"plant: returned {x} at step {k}, not a finite state of {controller.mpc.nx} entries",
                    controller.result(),
                )
            controller.observe(x)
        return controller.result()


def calibrate_kappa(
    make_controller,
    plant,
    x0,
    steps: int,
    reference,
    target,
    iters: int = 14,
    log10_range: tuple[float, float] = (-30.0, 5.0),
    full_output: bool = False,
    u_ref=None,
):
    """The scale κ of the constants L_Z_j whose closed loop triggers closest to a target.

    Bisection on log₁₀ κ over ``log10_range``: a larger κ makes the rules (19)–(21) stricter, so
    the count grows with κ. Unscaled (κ = 1) the analysis' constants make every step trigger on
    most systems; the κ that gives a useful number of solves differs by orders of magnitude
    between systems (seen from 1e-66 to 1e-4; the default range covers 1e-30 … 1e5).

    The count is a step function of κ and can jump: where the state settles at an offset from
    r* (a model mismatch that moves the equilibrium), the rules fire either at every step or only
    at the horizon lapses, with nothing in between. A warning (``UserWarning``) then says so, with
    the counts on both sides of the jump, when the closest count misses the target by more than
    max(1, 25 %) of it; check the count you get (``full_output=True``).

    Parameters
    ----------
    make_controller : callable
        ``make_controller(kappa)`` returns a fresh :class:`EventTriggeredMPC` whose trigger
        uses the constants scaled by κ (e.g. ``Constants(..., kappa=kappa).paper_trigger(...)``).
    plant : object or callable
        As in :func:`simulate`.
    x0 : array_like, shape (n,)
        The initial state.
    steps : int
        The steps of each trial run.
    reference : array_like, shape (n,)
        r*.
    target : int or float
        A trigger count (1 … steps), or a fraction of ``steps`` in (0, 1).
    iters : int, default 14
        Bisection steps (one :func:`simulate` each).
    log10_range : (float, float), default (-30, 5)
        The bracket of log₁₀ κ.
    full_output : bool, default False
        Also return the trigger count of the returned κ.
    u_ref : array_like of shape (m,) or "equilibrium", optional
        The runs' input reference (see :meth:`EventTriggeredMPC.reset`).

    Returns
    -------
    float, or (float, int) with ``full_output``
        The κ of the trial whose count was closest to the target (of equally close ones, the
        last, nearest the bracket's end), and with ``full_output`` its trigger count.

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> sys = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
    >>> plant = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.006, 0.12])
    >>> box = dict(x_min=[-2, -2], x_max=[2, 2], u_min=[-1], u_max=[1])
    >>> mpc = etmpc.MPC(sys, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)
    >>> base = etmpc.Constants.compute(sys, Q=np.eye(2), R=[[0.1]], P=np.eye(2), reference=[0, 0],
    ...                                horizon=10, **box)
    >>> def make(kappa):
    ...     c = base.with_kappa(kappa)
    ...     return etmpc.EventTriggeredMPC(mpc, c.paper_trigger(sigma=0.5, bound=0.01), safety=False)
    >>> kappa = etmpc.calibrate_kappa(make, plant, [1.0, 0.0], steps=20, reference=[0, 0], target=5, iters=12)
    >>> res = etmpc.simulate(plant, make(kappa), [1.0, 0.0], 20, [0, 0])
    >>> abs(int(res.triggered.sum()) - 5) <= 1     # the count is a step function of κ
    True
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidArgumentError(f"steps: must be an integer >= 1, got {steps!r}")
    if isinstance(target, bool) or not isinstance(target, (int, float, np.integer, np.floating)):
        raise InvalidArgumentError(f"target: must be a trigger count or a fraction of the steps, got {target!r}")
    if isinstance(target, (float, np.floating)) and not float(target).is_integer():
        if not 0 < target < 1:
            raise InvalidArgumentError(f"target: a fraction must lie in (0, 1), got {target}")
        target = target * steps
    if not 1 <= target <= steps:
        raise InvalidArgumentError(f"target: must lie in 1 … {steps} triggers, got {target}")
    if isinstance(iters, bool) or not isinstance(iters, (int, np.integer)) or iters < 1:
        raise InvalidArgumentError(f"iters: must be an integer >= 1, got {iters!r}")
    try:
        lo, hi = (float(v) for v in log10_range)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"log10_range: must be two numbers (low, high), got {log10_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and -300 < lo < hi < 300):
        raise InvalidArgumentError(
            f"log10_range: must be finite (low, high) with -300 < low < high < 300, got {log10_range}"
        )
    trials: list[tuple[float, int]] = []
    for _ in range(int(iters)):
        mid = (lo + hi) / 2
        triggers = int(simulate(plant, make_controller(10**mid), x0, steps, reference, u_ref=u_ref).triggered.sum())
        trials.append((10**mid, triggers))
        if triggers > target:
            hi = mid
        else:
            lo = mid
    # The last of the closest trials: later ones lie nearer the jump the bisection converges to.
    kappa, count = min(reversed(trials), key=lambda t: abs(t[1] - target))
    if abs(count - target) > max(1.0, 0.25 * target):
        below = max((t for t in trials if t[1] <= target), default=None, key=lambda t: t[0])
        above = min((t for t in trials if t[1] > target), default=None, key=lambda t: t[0])
        jump = ""
        if below is None:
            jump = (
                f"; even κ = {min(t[0] for t in trials):.3g} triggers {min(t[1] for t in trials)} times: widen "
                "log10_range downwards (large Lipschitz constants, e.g. of states in very different units, need "
                "κ far below 1e-30; scaling the states helps)"
            )
        elif above is None:
            jump = f"; even κ = {max(t[0] for t in trials):.3g} triggers fewer: widen log10_range upwards"
        elif below and above:
            jump = (
                f"; the count jumps from {below[1]} (κ = {below[0]:.3g}) to {above[1]} (κ = {above[0]:.3g}) and no κ"
                " between gives another (a state that settles away from r* makes the rules fire at every step or"
                " only at horizon lapses)"
            )
        warnings.warn(
            f"calibrate_kappa: the closest trigger count to the target {target:g} is {count} (κ = {kappa:.3g}){jump}",
            stacklevel=2,
        )
    return (kappa, count) if full_output else kappa
