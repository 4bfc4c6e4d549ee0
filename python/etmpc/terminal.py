"""Terminal controllers h(x) of control law (13), and the equilibrium input of a set point.

Control law (13) applies h(x) once a plan is spent. :func:`default_terminal_controller` picks the
h(x) an :class:`~etmpc.controller.EventTriggeredMPC` uses when it is given none: the system's own
``terminal_controller`` method, a built-in system's entry in this module's registry, else
:func:`lqr_terminal_controller`. :func:`equilibrium_input` is the input that holds the prediction
model f + g at a reference (the ``u_ref`` of a set point with a non-zero holding input).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ._arrays import real_vector
from ._core import Unicycle
from ._warn import user_stacklevel
from .compensator import check_protocol, predict_one
from .errors import InvalidArgumentError, NoEquilibriumError

__all__ = [
    "default_terminal_controller",
    "lqr_terminal_controller",
    "unicycle_terminal_controller",
    "equilibrium_input",
    "equilibrium_threshold",
    "compensator_accuracy",
    "EQUILIBRIUM_TOLERANCE",
    "EQUILIBRIUM_ACCURACY_REFRESH",
]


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
    against scipy's DARE). :class:`~etmpc.controller.EventTriggeredMPC` uses it with the MPC's Q
    and R for a system without a terminal controller of its own (see
    :func:`default_terminal_controller`).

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
    r = real_vector("reference", reference)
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

    @property
    def terminal_radius(self) -> float:
        """The radius of the ball around the reference where h does not saturate, min over the
        inputs i of (distance of u_ref_i to its nearer bound) / ‖K_i‖: there h is the LQR of
        the linearisation, which holds the state (0 where u_ref is on a bound, inf for K = 0).
        A horizon lapse of the triggers is quiet within it (``PaperTrigger.lapse_radius``)."""
        margin = np.minimum(self.u_ref - self.lo, self.hi - self.u_ref) * np.ones(len(self.u_ref))
        gain = np.linalg.norm(np.atleast_2d(self.K), axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            radii = np.where(gain > 0, np.maximum(margin, 0.0) / gain, np.inf)
        return float(np.min(radii, initial=np.inf))


def default_terminal_controller(system, Q, R, reference, u_ref, u_min, u_max):
    """The terminal controller h(x) an :class:`~etmpc.controller.EventTriggeredMPC` uses when it
    is given none (chosen at each :meth:`~etmpc.controller.EventTriggeredMPC.reset`).

    The system is asked first, as it owns what is system-specific:

    1. a system with a method ``terminal_controller(reference, u_ref, u_min, u_max)`` returning
       h(x) gives its own;
    2. a built-in system that cannot carry that method (a compiled class) has its entry in this
       module's registry ``_DEFAULT_TERMINAL``: for :class:`~etmpc.Unicycle`, whose linearisation
       at rest is not stabilisable, :func:`unicycle_terminal_controller` with v_max = u_max[0]
       and w_max = u_max[1];
    3. any other system gets :func:`lqr_terminal_controller` of Q and R at (reference, u_ref),
       clipped to the input box; where its linearisation there is not stabilisable, a
       ``RuntimeWarning`` says so and h(x) = u_ref.

    Parameters
    ----------
    system : object
        The nominal model f (the MPC's ``system``).
    Q : array_like, shape (n, n)
        The state weight.
    R : array_like, shape (m, m)
        The input weight.
    reference : array_like, shape (n,)
        r*.
    u_ref : array_like, shape (m,)
        The input reference, the LQR's centre.
    u_min, u_max : array_like, shape (m,)
        The input box.

    Returns
    -------
    callable
        h(x) for x of shape (n,), returning u of shape (m,).

    Raises
    ------
    InvalidArgumentError
        The system's ``terminal_controller`` returned something that is not callable.

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> from etmpc.terminal import default_terminal_controller
    >>> class Cart:                               # a double integrator with its own h(x)
    ...     nx, nu = 2, 1
    ...     def f(self, x, u):
    ...         return np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]])
    ...     def jacobians(self, x, u):
    ...         return np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [0.1]])
    ...     def terminal_controller(self, reference, u_ref, u_min, u_max):
    ...         return lambda x: np.clip(-(x - reference) @ [1.0, 1.5], u_min, u_max)
    >>> h = default_terminal_controller(Cart(), np.eye(2), [[0.1]], [0.0, 0.0], [0.0], [-1.0], [1.0])
    >>> h(np.array([0.2, 0.0]))
    array([-0.2])
    >>> h = default_terminal_controller(etmpc.Unicycle(dt=0.2), np.eye(3), np.eye(2), [5, 8, np.pi],
    ...                                 [0.0, 0.0], [-2.0, -2.0], [2.0, 2.0])
    >>> h(np.zeros(3))                            # the registry's unicycle_terminal_controller
    array([2., 2.])
    """
    if callable(getattr(system, "terminal_controller", None)):
        h = _call_system(
            system, "terminal_controller", "terminal.default_terminal_controller", reference, u_ref, u_min, u_max
        )
        if not callable(h):
            raise InvalidArgumentError(
                f"system: terminal_controller(reference, u_ref, u_min, u_max) returned {type(h).__name__}, "
                "not a callable h(x)"
            )
        return h
    factory = next((_DEFAULT_TERMINAL[k] for k in type(system).__mro__ if k in _DEFAULT_TERMINAL), None)
    if factory is not None:
        return factory(system, reference, u_ref, u_min, u_max)
    try:
        return lqr_terminal_controller(system, Q, R, reference, u_ref=u_ref, u_min=u_min, u_max=u_max)
    except InvalidArgumentError as exc:
        # e.g. a vehicle at rest: no linear feedback exists there; the plan rarely runs out
        warnings.warn(
            f"{exc}; the terminal controller falls back to u_ref", RuntimeWarning, stacklevel=user_stacklevel()
        )
        return lambda x: np.array(u_ref, dtype=float)


_DEFAULT_TERMINAL: dict[type, Callable[..., Callable[[np.ndarray], np.ndarray]]] = {
    Unicycle: lambda system, reference, u_ref, u_min, u_max: unicycle_terminal_controller(
        reference, v_max=u_max[0], w_max=u_max[1]
    ),
}
"""The default terminal controllers of the built-in systems that cannot carry a
``terminal_controller`` method (compiled classes), by system type: each entry is
``factory(system, reference, u_ref, u_min, u_max) -> h``, the method the class would have. This
is the one place for them; a system written in Python defines the method instead."""


def equilibrium_input(
    system, reference, compensator=None, u_min=None, u_max=None, u0=None, tol: float = 1e-10, accuracy=None
):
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
    compensator : LSSVR, OnlineLSSVR, FixedSizeLSSVR or Compensator, optional
        g over z = (x, u) with n outputs (an empty OnlineLSSVR counts as g = 0).
    u_min, u_max : array_like of shape (m,), optional
        The input box (default unbounded).
    u0 : array_like of shape (m,), optional
        Where the iteration starts (default zeros, clipped to the box).
    tol : float, default 1e-10
        Stops when ‖f̂(r*, u) − r*‖ ≤ tol · (1 + ‖r*‖), a number in (0, 1).
    accuracy : float, optional
        g's error on its data, for a compensator without leave-one-out residuals (see
        :func:`equilibrium_threshold`).

    Returns
    -------
    numpy.ndarray, shape (m,)

    Raises
    ------
    NoEquilibriumError
        No input in the box holds the model at r* (an :class:`~etmpc.InvalidArgumentError`; the
        message gives the closest input found, its residual and the threshold, and says to pass
        that input as a fixed ``u_ref``: it is the error's ``closest_input``).
    InvalidArgumentError
        A bad argument (named).

    Notes
    -----
    The best input found is accepted when its residual is within what the model can tell apart
    from zero (:func:`equilibrium_threshold`): max(tol, :data:`EQUILIBRIUM_TOLERANCE`) ·
    (1 + ‖r*‖), the accuracy of the search on an exact f, plus, with a compensator that has
    leave-one-out residuals (an :class:`~etmpc.LSSVR` or :class:`~etmpc.OnlineLSSVR`), the
    largest of their norms: a learned g is only that accurate on its own data, so f + g at a true
    steady state of the plant misses r* by about that much (on the quadruple tank, 2.8·10⁻⁵ cm
    at u within 7·10⁻⁵ V of the plant's holding input). The same threshold decides whether
    :class:`~etmpc.EventTriggeredMPC` warns that a learned model holds no input exactly.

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
    threshold = equilibrium_threshold(r, compensator, tol, accuracy)
    if not np.linalg.norm(res) <= threshold:
        raise NoEquilibriumError(
            f"reference: no input in the box holds the model at {r.tolist()}; the closest found, u = {u.tolist()}, "
            f"leaves ‖f̂(r*, u) − r*‖ = {np.linalg.norm(res):.3g} (accepted up to {threshold:.3g}, see "
            f"equilibrium_threshold); pass a fixed u_ref={np.round(u, 6).tolist()} (that input, also the error's "
            "closest_input) to track r* with it, or choose a reference the model can hold",
            closest_input=u.copy(),
            residual=float(np.linalg.norm(res)),
        )
    return u


def _least_squares_equilibrium(system, reference, learner, u_min, u_max, u0, accuracy) -> tuple[np.ndarray, str]:
    """The input that holds a learned model f + g at r* best, and what to warn where that is not
    within the model's accuracy (:func:`equilibrium_threshold`, with ``accuracy`` a number, None,
    or a function giving one, called only where the input found is no exact equilibrium; "" where
    it is): from ``u0``
    first (the last solve's input), then, only where that misses, restarted over the box (each
    search costs tens of model evaluations); from the box's points at once where u0 is None."""
    args = (system, reference, learner, u_min, u_max, u0, 1e-10)
    u, res, r = _equilibrium_search(*args, restarts=u0 is None)
    if np.linalg.norm(res) <= equilibrium_threshold(r):  # an exact equilibrium: g's accuracy not needed
        return u, ""
    threshold = equilibrium_threshold(r, learner, accuracy=accuracy() if callable(accuracy) else accuracy)
    if np.linalg.norm(res) > threshold and u0 is not None:
        u, res, r = _equilibrium_search(*args)
    if not np.linalg.norm(res) > threshold:
        return u, ""
    return u, (
        f"u_ref: the learned model f + g holds no input at r* (‖f̂(r*, u) − r*‖ = "
        f"{np.linalg.norm(res):.3g} at best, above {threshold:.3g}, its own accuracy: equilibrium_threshold); "
        "using that least-squares input"
    )


EQUILIBRIUM_TOLERANCE = 1e-6
"""The relative residual ‖f̂(r*, u) − r*‖/(1 + ‖r*‖) below which :func:`equilibrium_input` calls an
input an equilibrium of an exact model: the Gauss–Newton search reaches ~1e-12 where one exists,
and an integrator's own error (RK4 over a step) stays well below 1e-6 of the state's scale; a
compensator adds its own accuracy (:func:`equilibrium_threshold`)."""


def equilibrium_threshold(reference, compensator=None, tol: float = 1e-10, accuracy=None) -> float:
    """The residual ‖f̂(r*, u) − r*‖ up to which an input counts as holding f + g at r*.

    max(tol, :data:`EQUILIBRIUM_TOLERANCE`) · (1 + ‖r*‖), plus the largest norm of the
    compensator's leave-one-out residuals where it has them (``loo_residuals()``, as the LSSVRs
    do), else ``accuracy``: a residual below the learned model's own error on its data cannot be
    told from zero.

    Parameters
    ----------
    reference : array_like, shape (n,)
        r*.
    compensator : LSSVR or OnlineLSSVR, optional
        g (None, an empty OnlineLSSVR or one without ``loo_residuals`` adds nothing).
    tol : float, default 1e-10
        The search's tolerance (:func:`equilibrium_input`).
    accuracy : float, optional
        g's error on its data, in place of its leave-one-out residuals' largest norm
        (:func:`compensator_accuracy`): a :class:`~etmpc.FixedSizeLSSVR` keeps no samples, and
        :class:`~etmpc.EventTriggeredMPC` passes the largest residual norm on its pre-training
        there (as for its initial ε), and otherwise the leave-one-out value it last computed.

    Returns
    -------
    float

    Examples
    --------
    >>> from etmpc.terminal import equilibrium_threshold
    >>> equilibrium_threshold([3.0, 4.0])          # 1e-6 · (1 + 5)
    6e-06
    """
    r = np.asarray(reference, dtype=float).reshape(-1)
    base = max(float(tol), EQUILIBRIUM_TOLERANCE) * (1.0 + float(np.linalg.norm(r)))
    if compensator is None:
        return base
    if accuracy is not None:
        if isinstance(accuracy, bool) or not (
            isinstance(accuracy, (int, float, np.integer, np.floating)) and 0 <= accuracy < math.inf
        ):
            raise InvalidArgumentError(f"accuracy: must be a finite number >= 0, got {accuracy!r}")
        return base + float(accuracy)
    return base + (compensator_accuracy(compensator) or 0.0)


def compensator_accuracy(compensator) -> float | None:
    """The largest norm of the compensator's leave-one-out residuals (``loo_residuals()``, as the
    LSSVRs give them), or None where it has none (no such method, not fitted, fewer than two
    samples, or non-finite residuals). For a window of W samples it costs O(W³)."""
    loo = getattr(compensator, "loo_residuals", None)
    if compensator is None or not callable(loo) or getattr(compensator, "n_samples_", 2) < 2:
        return None
    try:
        res = np.asarray(loo(), dtype=float)
    except (AttributeError, RuntimeError, ValueError):  # not fitted: no accuracy to add
        return None
    if res.size == 0 or not np.all(np.isfinite(res)):
        return None
    return float(np.max(np.linalg.norm(res.reshape(res.shape[0], -1), axis=1)))


def _equilibrium_search(system, reference, compensator, u_min, u_max, u0, tol, nu=None, restarts=True):
    """(u, residual, r) of the projected Gauss–Newton search of :func:`equilibrium_input`, from u0
    and, where that stalls above tol (and ``restarts``), from the box's centre and half-corners:
    the best found."""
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
    # predict_one or the protocol's predict (see compensator.predict_one), and a Jacobian
    if g is not None and not callable(getattr(g, "predict_one", None)):
        check_protocol(g)
    if g is not None and not callable(getattr(g, "jacobian", None)):
        raise InvalidArgumentError(f"compensator: needs jacobian(z); {type(g).__name__} has none")

    def residual(v):
        out = np.asarray(_call_system(system, "f", "equilibrium_input", r, v), dtype=float).reshape(-1)
        if out.shape != (n,):
            raise InvalidArgumentError(f"system: f(x, u) returned {out.size} values for a reference of {n} states")
        if g is not None:
            gv = predict_one(g, np.concatenate([r, v]))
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
            # a least-squares point (no exact equilibrium) leaves no step, or one whose predicted
            # gain is below rounding: backtracking to t = 1e-8 would only evaluate the model ~27
            # more times (a trial's quadrotor: 69 evaluations per search, all but a few there)
            step = np.clip(u + du, lo, hi) - u
            gain = float(res @ res - np.sum((res + Bu @ step) ** 2))
            if np.linalg.norm(step) <= STATIONARY_STEP * (1.0 + np.linalg.norm(u)) or gain <= STATIONARY_GAIN * (
                res @ res
            ):
                break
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
    if restarts and not np.linalg.norm(best[1]) <= tol * scale:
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


STATIONARY_STEP = 1e-12
"""The equilibrium search stops where its Gauss–Newton step (clipped to the box) is below this
fraction of 1 + ‖u‖: a least-squares input, where the model holds none exactly."""

STATIONARY_GAIN = 1e-6
"""... or where the step's predicted decrease of ‖f̂(r*, u) − r*‖² (the linearised model's) is
below this fraction of it (‖f̂(r*, u) − r*‖ would fall by less than 5·10⁻⁷ of itself): the
Gauss–Newton search converges only linearly to a least-squares input, and a trial's quadrotor
(two thrusts, six states, a learned g) took 45 model evaluations per search creeping in the
seventh digit, in 3·10⁻⁹ steps of u. Towards an exact equilibrium the predicted decrease is
nearly all of it, so this never stops that search early."""


EQUILIBRIUM_ACCURACY_REFRESH = 25
"""Updates of a learner after which :class:`~etmpc.EventTriggeredMPC` recomputes its accuracy for
the equilibrium threshold (:func:`compensator_accuracy`), instead of at every re-centring: for a
window of 600 the leave-one-out residuals cost 7–15 ms, half of a trial quadrotor's step with
u_ref="equilibrium", and their largest norm moves little over a few dozen samples."""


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
