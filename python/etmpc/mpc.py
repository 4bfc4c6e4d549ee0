"""The linearised MPC of (11) on the prediction model f̂ = f + g, solved by Clarabel.

:class:`MPC` builds the sparse multiple-shooting QP once per problem shape and keeps the solver
alive between calls; :meth:`MPC.solve` iterates it (SQP with a line search, or one real-time
iteration) and returns a :class:`Solution`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from . import _core
from ._arrays import finite_vector, to_float
from .compensator import check_jacobian_once, check_protocol, predict_one
from .errors import InvalidArgumentError, InvalidTypeError, NumericalError
from .lssvr import LSSVR, FixedSizeLSSVR, OnlineLSSVR

# The solver's defaults are the core's (one owner); MPC's signature reads them.
_SETTINGS = _core.defaults()["mpc"]


class SolveError(NumericalError):
    """Raised by ``MPC.solve(..., raise_on_failure=True)`` when a QP fails or the plan ends
    outside the terminal set."""


class Status(str, Enum):
    """How a solve ended. A ``str`` Enum: ``Status.CONVERGED == "converged"`` holds."""

    CONVERGED = "converged"
    """The SQP reached ``tol`` (for affine dynamics: the optimum of the one QP)."""
    MAX_ITERATIONS = "max_iterations"
    """Stopped at ``max_iter``; the plan is the last iterate (usable, not converged)."""
    RTI = "rti"
    """One real-time iteration was taken."""
    QP_FAILED = "qp_failed"
    """A QP failed (details in ``Solution.message``); the plan is the initial guess."""
    TERMINAL_SET_NOT_REACHED = "terminal_set_not_reached"
    """The plan ends outside the terminal set (by ``Solution.constraint_violation``)."""
    STATE_BOX_VIOLATED = "state_box_violated"
    """A linearisation's state boxes were infeasible, the QPs softened them (an exact ℓ₁
    penalty), and the plan still leaves them (by ``Solution.constraint_violation``)."""

    def __str__(self) -> str:
        return self.value

    @property
    def success(self) -> bool:
        """Whether a plan with this status is usable as it is (the core's verdict)."""
        return _SUCCESS[self.value]


# The codes and their success are the core's; this enum names them for Python (and for type
# checkers), and must name the same ones.
_SUCCESS = dict(_core.status_codes())
if {s.value for s in Status} != set(_SUCCESS):  # pragma: no cover - a build of mismatched layers
    raise ImportError(f"etmpc.Status {sorted(s.value for s in Status)} differs from the core's {sorted(_SUCCESS)}")


@dataclass(frozen=True)
class WarmStart:
    """A primal–dual starting point for :meth:`MPC.solve`.

    Usually made by :meth:`Solution.shifted`. Inputs alone start the states at their rollout;
    with states the SQP starts from the given trajectory; with multipliers the first QP already
    carries the dynamics' curvature (its Hessian is that of the Lagrangian).

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> mpc = etmpc.MPC(etmpc.LinearSystem([[1.0]], [1.0]), horizon=5, Q=[[1.0]], R=[[1.0]], P=[[1.0]])
    >>> sol = mpc.solve([1.0], reference=[0.0], warm_start=etmpc.WarmStart(inputs=np.zeros((5, 1))))
    >>> sol.status
    <Status.CONVERGED: 'converged'>
    """

    inputs: np.ndarray
    """Inputs u_0 … u_(N−1), shape (N, m) (or (N,) for one input)."""
    states: np.ndarray | None = None
    """States x_0 … x_N, shape (N+1, n); the first row is replaced by x0."""
    multipliers: np.ndarray | None = None
    """Multipliers of the dynamics constraints x_(i+1) = f̂(x_i, u_i), shape (N, n)."""


@dataclass(frozen=True)
class Solution:
    """A plan returned by :meth:`MPC.solve`, and how the solve went.

    The plan is always a rollout of the prediction model f̂ = f + g from x0 with the returned
    inputs, whatever the status; ``cost`` is J of (11) along it.
    """

    inputs: np.ndarray
    """The planned inputs u_0 … u_(N−1), shape (N, m)."""
    states: np.ndarray
    """The predicted states x̂_0 = x0 … x̂_N, shape (N+1, n)."""
    multipliers: np.ndarray
    """The last QP's dynamics multipliers, shape (N, n) (shape (0, n) if no QP succeeded)."""
    cost: float
    """J = Σᵢ ‖x̂ᵢ − rᵢ‖²_Q + ‖uᵢ − u_refᵢ‖²_R + ‖x̂_N − r_N‖²_P along the plan."""
    constraint_violation: float
    """The total amount by which ``states`` leave the state boxes (tightened where asked), plus
    the terminal-set violation; 0 for a feasible plan (state units)."""
    iterations: int
    """SQP iterations (QPs solved); 1 for RTI and for affine problems."""
    qp_iterations: int
    """Clarabel's interior-point iterations, summed over the QPs it solved."""
    riccati_steps: int
    """The QPs of ``iterations`` solved by a Riccati recursion instead of Clarabel: where the
    recursion's step keeps every bound the last QP held and no other one (an exact solution of
    the same QP; see the design notes)."""
    status: Status
    """How the solve ended (see :class:`Status`)."""
    message: str
    """How the solve ended, in words, with details (Clarabel's status for ``qp_failed``)."""
    success: bool
    """False for ``qp_failed``, ``state_box_violated`` and ``terminal_set_not_reached``."""
    solve_time: float
    """The whole solve (seconds)."""
    qp_time: float
    """The part of ``solve_time`` inside Clarabel (seconds)."""
    model_time: float
    """The part of ``solve_time`` evaluating the prediction model and its derivatives, e.g. a
    Python or CasADi system's callbacks (seconds)."""

    def shifted(self, h=None, steps: int = 1) -> WarmStart:
        """A warm start for the solve ``steps`` samples later.

        The inputs without their first ``steps`` rows, then h(x̂_N) — the terminal controller of
        control law (13) — or, without ``h``, the plan's last input repeated; the states and
        multipliers shifted the same way (their last row repeated).

        Parameters
        ----------
        h : callable, optional
            The terminal controller h(x) -> u of shape (m,), e.g.
            :func:`~etmpc.unicycle_terminal_controller`.
        steps : int, default 1
            Samples between this solve and the next, 1 … N.

        Returns
        -------
        WarmStart
            With inputs (N, m), states (N+1, n) and, if this solve had them, multipliers (N, n).

        Examples
        --------
        >>> import numpy as np, etmpc
        >>> mpc = etmpc.MPC(etmpc.LinearSystem([[1.0]], [1.0]), horizon=4, Q=[[1.0]], R=[[1.0]], P=[[1.0]])
        >>> sol = mpc.solve([1.0], reference=[0.0])
        >>> warm = sol.shifted()
        >>> bool(np.array_equal(warm.inputs[:3], sol.inputs[1:])), warm.states.shape
        (True, (5, 1))
        """
        N = len(self.inputs)
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not (1 <= steps <= N):
            raise InvalidArgumentError(f"steps: must be an integer in 1 … {N}, got {steps!r}")
        x_end = self.states[-1]
        u_end = self.inputs[-1] if h is None else np.asarray(h(x_end), dtype=float).reshape(-1)
        if u_end.shape != (self.inputs.shape[1],):
            raise InvalidArgumentError(f"h: must return {self.inputs.shape[1]} inputs, got shape {u_end.shape}")
        inputs = np.vstack([self.inputs[steps:], np.tile(u_end, (steps, 1))])
        states = np.vstack([self.states[steps:], np.tile(x_end, (steps, 1))])
        multipliers = None
        if self.multipliers.shape[0] == N:
            multipliers = np.vstack([self.multipliers[steps:], np.tile(self.multipliers[-1], (steps, 1))])
        return WarmStart(inputs=inputs, states=states, multipliers=multipliers)


def _matrix(name, M, n, what):
    M = to_float(name, M)
    if M.ndim == 0 and n == 1:
        M = M.reshape(1, 1)
    if M.shape != (n, n):
        raise InvalidArgumentError(f"{name}: must be {n}×{n} ({what}), got shape {M.shape}")
    return np.ascontiguousarray(M)


def _bounds(name, v, n, default):
    if v is None:
        return [default] * n
    arr = to_float(name, v).reshape(-1)
    if arr.shape != (n,):
        raise InvalidArgumentError(f"{name}: expected {n} entries, got {arr.size}")
    return arr.tolist()


def _per_stage(name, v, width, stages, label):
    """``v`` of shape (width,) or (stages, width) — or (stages,) for width 1 — flattened; an
    error names ``name``."""
    arr = to_float(name, v)
    if arr.ndim <= 1 and arr.size == width:
        return arr.reshape(-1).tolist()
    if arr.shape == (stages, width) or (width == 1 and arr.shape == (stages,)):
        return arr.reshape(-1).tolist()
    raise InvalidArgumentError(f"{name}: expected shape ({width},) or ({stages}, {width}) ({label}), got {arr.shape}")


def _dimensions(system, Q, R):
    """(n, m) from the system when it says, else from Q and R (a Python system without nx/nu)."""
    for method in ("f", "jacobians"):
        if hasattr(system, method) and not callable(getattr(system, method)):
            raise InvalidTypeError(f"system: {method} must be a method {method}(x, u), got {getattr(system, method)!r}")
    n, m = getattr(system, "nx", None), getattr(system, "nu", None)
    for name, value in (("nx", n), ("nu", m)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))):
            raise InvalidTypeError(f"system: {name} must be an integer, got {value!r}")
    if n is None:
        n = np.shape(Q)[0] if np.ndim(Q) == 2 else 1
    if m is None:
        m = np.shape(R)[0] if np.ndim(R) == 2 else 1
    return int(n), int(m)


def _compensator_core(comp):
    """What the core takes as the compensator: the LSSVR family's core model (evaluated natively),
    or an object following :class:`~etmpc.compensator.Compensator` as it is."""
    if comp is None:
        return None
    if isinstance(comp, LSSVR):
        return comp._fitted()
    if isinstance(comp, OnlineLSSVR):
        return comp._core
    if isinstance(comp, FixedSizeLSSVR):
        return comp._fitted()
    check_protocol(comp)
    return comp


def _is_default(compensator) -> bool:
    """Whether a ``compensator=`` argument is the "default" marker (any other object, whatever its
    ``__eq__``, is a compensator)."""
    return isinstance(compensator, str) and compensator == "default"


def _check_compensator(comp, n, m):
    """A fitted compensator must map z = (x, u) ∈ R^{n+m} to R^n (checked again at each solve)."""
    core = _compensator_core(comp)
    if core is None or not hasattr(core, "n_features") or getattr(comp, "n_samples_", 1) == 0:
        return
    try:
        d, outputs = core.n_features, core.n_outputs
    except Exception:  # an OnlineLSSVR without data yet
        return
    if d != n + m or outputs != n:
        raise InvalidArgumentError(
            f"compensator: maps {d} features to {outputs} outputs, but the system needs z = (x, u) with {n + m} "
            f"features and {n} outputs (fit it with y of shape (n_samples, {n}))"
        )


class MPC:
    """The finite-horizon optimal control problem (11) on the prediction model f̂ = f + g.

    min Σᵢ ‖x̂ᵢ − rᵢ‖²_Q + ‖uᵢ − u_refᵢ‖²_R + ‖x̂_N − r_N‖²_P over u_0 … u_(N−1), subject to
    x̂_(i+1) = f(x̂ᵢ, uᵢ) + g(x̂ᵢ, uᵢ), x̂_0 = x0, the input box, the state box (optionally
    tightened per step) and optionally the terminal set X_f = {(x − r_N)ᵀP(x − r_N) ≤
    ``terminal_alpha``}.

    ``mode="sqp"`` iterates to ``tol`` (at most ``max_iter`` QPs, a line search on an ℓ₁ merit
    and a filter unless ``line_search=False``); ``mode="rti"`` takes one QP per call from the
    warm start (real-time iteration). Where the system has second derivatives (the built-ins,
    CasadiSystem, Python systems with ``hessian``) the QPs carry them, so the SQP takes exact
    Newton steps near a solution; otherwise it is Gauss–Newton. With affine dynamics and no
    compensator (e.g. :class:`~etmpc.LinearSystem`) the problem is one QP, solved exactly. The
    QP is built once per problem shape and Clarabel's solver is kept between calls.

    Parameters
    ----------
    system : Unicycle, LinearSystem, CasadiSystem or object
        The nominal model f: a built-in, a :class:`~etmpc.CasadiSystem` (exact first and second
        derivatives, the whole horizon in one call), or any object with ``f(x, u)`` and
        ``jacobians(x, u) -> (A, B)`` (numpy in and out; optionally ``nx``/``nu``,
        ``hessian(x, u, lam)`` and the batched forms, see :mod:`etmpc.systems`).
    horizon : int
        N ≥ 1, in samples of the system's ``dt``.
    Q : array_like, shape (n, n)
        The state weight of the running cost.
    R : array_like, shape (m, m)
        The input weight (positive definite).
    P : array_like, shape (n, n)
        The terminal weight.
    u_min, u_max : array_like of shape (m,), optional
        The input box (default unbounded).
    x_min, x_max : array_like of shape (n,), optional
        The state box, ±inf where unbounded (default unbounded). Bounds beyond ±1e6 are left out
        of the QPs. The state box is soft in the QPs when a linearisation makes it infeasible
        (an exact ℓ₁ penalty); see :class:`Status`.
    compensator : LSSVR, OnlineLSSVR, FixedSizeLSSVR or Compensator, optional
        g over z = (x, u) with n outputs, or None for the nominal model. An OnlineLSSVR is read
        at each solve, so updates made between solves are used. Any other regressor follows
        :class:`~etmpc.compensator.Compensator` (``predict`` and ``jacobian``, optionally
        ``hessian`` and batch forms); the LSSVR family is evaluated natively.
    terminal_alpha : float, optional
        The level of the terminal set X_f; None for no terminal constraint.
    mode : {"sqp", "rti"}, default "sqp"
        Iterate to ``tol``, or one QP per solve.
    max_iter : int, default 100
        The most SQP iterations.
    tol : float, default 1e-8
        The SQP stops when a step, a full Newton step's predicted successor, or the step the
        next QP would take (computed by a Riccati sweep where the active inputs and the
        reduced Hessian allow it, without solving that QP) is below ``tol · (1 + max |x|, |u|)``.
    line_search : bool, default True
        The ℓ₁-merit and filter line search; False takes full steps.

    Attributes
    ----------
    Q, R, P : numpy.ndarray
        The weights, (n, n), (m, m), (n, n).
    u_min, u_max : list of float
        The input box, m entries (±inf where unbounded).
    x_min, x_max : list of float
        The state box, n entries.

    Raises
    ------
    InvalidArgumentError
        A weight of the wrong shape, a bound of the wrong length, a compensator whose shape does
        not match the system, or a bad option.

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), horizon=20, Q=2 * np.eye(3), R=0.5 * np.eye(2),
    ...                 P=np.eye(3), u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf],
    ...                 x_max=[10, 10, np.inf])
    >>> sol = mpc.solve([0, 0, 0], reference=[5, 8, np.pi])
    >>> sol.status == etmpc.Status.CONVERGED, sol.inputs.shape
    (True, (20, 2))
    """

    def __init__(
        self,
        system,
        horizon: int,
        Q,
        R,
        P,
        u_min=None,
        u_max=None,
        x_min=None,
        x_max=None,
        compensator=None,
        terminal_alpha: float | None = None,
        mode: str = _SETTINGS["mode"],
        max_iter: int = _SETTINGS["max_iter"],
        tol: float = _SETTINGS["tol"],
        line_search: bool = _SETTINGS["line_search"],
    ):
        for name, value in (("horizon", horizon), ("max_iter", max_iter)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidArgumentError(f"{name}: must be an integer >= 1, got {value!r}")
        if not isinstance(line_search, (bool, np.bool_)):
            raise InvalidArgumentError(f"line_search: must be True or False, got {line_search!r}")
        if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating, np.integer)):
            raise InvalidArgumentError(f"tol: must be a number > 0, got {tol!r}")
        n, m = _dimensions(system, Q, R)
        if n < 1 or m < 1:
            raise InvalidArgumentError(f"system: needs at least one state and one input, has {n} and {m}")
        Q = _matrix("Q", Q, n, f"the system has {n} states")
        R = _matrix("R", R, m, f"the system has {m} inputs")
        P = _matrix("P", P, n, f"the system has {n} states")
        self.system = system
        """The nominal model f, as given."""
        self.horizon = int(horizon)
        """N, in samples."""
        self.Q, self.R, self.P = Q, R, P
        self.u_min, self.u_max = _bounds("u_min", u_min, m, -np.inf), _bounds("u_max", u_max, m, np.inf)
        self.x_min, self.x_max = _bounds("x_min", x_min, n, -np.inf), _bounds("x_max", x_max, n, np.inf)
        _check_compensator(compensator, n, m)
        self.compensator = compensator
        """The compensator g used by default (None: the nominal model)."""
        self.terminal_alpha = terminal_alpha
        """The level of the terminal set X_f (None: no terminal constraint)."""
        self._core = _core.MpcCore(
            system,
            self.horizon,
            Q,
            R,
            P,
            self.u_min,
            self.u_max,
            self.x_min,
            self.x_max,
            None if terminal_alpha is None else float(terminal_alpha),
            mode,
            max_iter,
            float(tol),
            bool(line_search),
        )
        self.mode = mode
        """The default mode, "sqp" or "rti"."""

    @property
    def nx(self) -> int:
        """n, the number of states."""
        return self._core.nx

    @property
    def nu(self) -> int:
        """m, the number of inputs."""
        return self._core.nu

    def _warm_parts(self, warm_start):
        """(inputs, states, multipliers), flat or None, from an array, a WarmStart or a Solution."""
        if warm_start is None:
            return None, None, None
        N, n, m = self.horizon, self.nx, self.nu
        if isinstance(warm_start, (WarmStart, Solution)):
            parts = (warm_start.inputs, warm_start.states, warm_start.multipliers)
        else:
            parts = (warm_start, None, None)
        out = []
        for (name, shape), v in zip(
            (("warm_start", (N, m)), ("warm_start.states", (N + 1, n)), ("warm_start.multipliers", (N, n))), parts
        ):
            if v is None or (name == "warm_start.multipliers" and np.size(v) == 0):
                out.append(None)
                continue
            arr = to_float(name, v)
            if arr.shape != shape and not (name == "warm_start" and m == 1 and arr.shape == (N,)):
                raise InvalidArgumentError(f"{name}: expected shape {shape}, got {arr.shape}")
            out.append(arr.reshape(-1).tolist())
        return tuple(out)

    def _check_jacobian(self, comp, x0) -> None:
        """A compensator object's Jacobian against its predictions, at its first solve
        (:func:`~etmpc.compensator.check_jacobian_once`; the LSSVR family's are the core's own)."""
        if comp is None or isinstance(comp, (LSSVR, OnlineLSSVR, FixedSizeLSSVR)):
            return
        x = np.asarray(x0, dtype=float).reshape(-1)[: self.nx]
        # halfway to the upper input bound: at u = 0 many models' input terms vanish
        hi = np.asarray(self.u_max, dtype=float)
        u = np.clip(0.5 * np.where(np.isfinite(hi), hi, 1.0), self.u_min, self.u_max)
        check_jacobian_once(comp, np.concatenate([x, u]))

    def solve(
        self,
        x0,
        reference,
        warm_start=None,
        tightening=None,
        raise_on_failure: bool = False,
        mode: str | None = None,
        compensator="default",
        u_ref=None,
    ) -> Solution:
        """Solves the problem from ``x0`` towards ``reference``.

        Parameters
        ----------
        x0 : array_like, shape (n,)
            The measured state.
        reference : array_like, shape (n,) or (N+1, n)
            r*: one target, or one per step 0 … N.
        warm_start : array_like of shape (N, m), WarmStart or Solution, optional
            Inputs alone (the states start at their rollout), a :class:`WarmStart` (e.g.
            ``previous.shifted()``, with states and multipliers) or a :class:`Solution`. Without
            one the SQP starts from zero inputs (clipped to the input box) and every state at x0
            (a rollout of zero inputs lets an unstable plant run away).
        tightening : array_like of shape (N+1,), optional
            Radii by which the state box of step j shrinks (see :meth:`etmpc.Constants.radii`).
        raise_on_failure : bool, default False
            Raise :class:`SolveError` instead of returning a plan with ``success=False``.
        mode : {"sqp", "rti"}, optional
            Overrides the MPC's mode for this solve.
        compensator : LSSVR, OnlineLSSVR, FixedSizeLSSVR, Compensator or None, optional
            Overrides the MPC's compensator for this solve (None: the nominal model); any object
            following :class:`~etmpc.compensator.Compensator` (its methods are called during the
            solve).
        u_ref : array_like of shape (m,) or (N, m), optional
            The input reference of ‖u − u_ref‖²_R (zeros by default).

        Returns
        -------
        Solution
            ``status`` is a :class:`Status`: ``converged``, ``max_iterations`` (the last
            iterate, usable), ``rti``, ``qp_failed`` (the last iterate's inputs are returned;
            Clarabel's status in ``message``), ``state_box_violated`` (a linearisation's state
            boxes were infeasible, so the QPs softened them with an exact ℓ₁ penalty, and the
            plan still leaves them; where the hard problem is feasible the soft one has its
            solution) or, with a terminal set, ``terminal_set_not_reached`` (the terminal cone
            is elastic in the QPs, and the plan ends outside X_f). The last three have
            ``success=False``; the amount of violation is ``constraint_violation``. The MPC
            stays usable either way, and a solve does not depend on earlier ones (except through
            ``warm_start``).

        Raises
        ------
        InvalidArgumentError
            A wrong shape (named), NaN or infinite values.
        SolveError
            With ``raise_on_failure``, for a solve with ``success=False``.
        NumericalError
            The prediction model returned NaN or infinite values where the SQP has no trial
            point to fall back on (e.g. the initial guess's rollout overflows): there is no plan
            to return. Trial points of the line search where it does so are only rejected.
        Exception
            Whatever a Python system's method raised (with a note naming the method).
        """
        N = self.horizon
        x0 = _per_stage("x0", x0, self.nx, 1, "one state")
        reference = _per_stage("reference", reference, self.nx, N + 1, "one state, or one per step 0 … N")
        if u_ref is not None:
            u_ref = _per_stage("u_ref", u_ref, self.nu, N, "one input, or one per step 0 … N−1")
        warm_inputs, warm_states, warm_multipliers = self._warm_parts(warm_start)
        if tightening is not None:
            tightening = to_float("tightening", tightening).reshape(-1).tolist()
        comp = self.compensator if _is_default(compensator) else compensator
        self._check_jacobian(comp, x0)
        out = self._core.solve(
            x0, reference, u_ref, warm_inputs, warm_states, warm_multipliers, tightening, _compensator_core(comp), mode
        )
        out["status"] = Status(out["status"])
        sol = Solution(**out)
        if raise_on_failure and not sol.success:
            raise SolveError(f"MPC solve failed: {sol.status.value}: {sol.message}")
        return sol

    def solve_multistart(self, x0, reference, warm_starts=None, **solve_options) -> Solution:
        """Solves from several starting points and returns the best plan.

        The SQP finds a local minimum, and on a non-convex problem which one depends on where it
        starts (the unicycle of the paper: turning left or right, driving forwards or
        backwards). For a cold start that matters, such as the first plan of a closed loop,
        whose later warm starts stay in its basin, this solves from each starting point and
        keeps the lowest-cost successful plan (without any, the one that violates its
        constraints least; the earliest start among equals).

        The core solves the starts in parallel, one solver per thread, without the GIL; where
        the system or the compensator is a Python object (its methods need the GIL) it solves
        them one after the other. Either way a start is dropped once its SQP iterate is
        estimated unable to beat the best plan finished so far (design note 22). The estimate
        is not a bound: on the 990 searches it was measured on (the paper's problem, nominal and
        compensated) the drop never changed the plan returned, and saved 19 % of the iterations.

        Parameters
        ----------
        x0 : array_like, shape (n,)
            The measured state.
        reference : array_like, shape (n,) or (N+1, n)
            r*.
        warm_starts : sequence, optional
            The starting points, each anything :meth:`solve` takes as ``warm_start`` (None for
            its cold start). Default: the cold start and the constant inputs at the midpoints
            between the centre of the input box and its corners (2^m of them; an unbounded input
            counts as centre 0 and half-width 1, so ±0.5), i.e. 1 + 2^m solves.
        **solve_options
            Passed to every :meth:`solve` (``tightening``, ``compensator``, ``u_ref``, ``mode``);
            ``raise_on_failure`` applies to the returned plan.

        Returns
        -------
        Solution
            The best plan.

        Raises
        ------
        InvalidArgumentError
            An empty ``warm_starts``, or what :meth:`solve` raises for a bad argument.
        SolveError
            With ``raise_on_failure=True``, when the best plan has ``success=False``.

        Examples
        --------
        From (−5, 2, −1) the cold start ends in a worse local minimum than IPOPT's 3502.39:

        >>> import numpy as np, etmpc
        >>> mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), horizon=20, Q=2 * np.eye(3), R=0.5 * np.eye(2),
        ...                 P=np.eye(3), u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf],
        ...                 x_max=[10, 10, np.inf])
        >>> round(mpc.solve([-5, 2, -1], [5, 8, np.pi]).cost, 1)
        3723.7
        >>> round(mpc.solve_multistart([-5, 2, -1], [5, 8, np.pi]).cost, 1)
        3502.4
        """
        raise_on_failure = bool(solve_options.pop("raise_on_failure", False))
        if "warm_start" in solve_options:
            raise InvalidArgumentError("warm_start: give the starting points as warm_starts")
        if isinstance(warm_starts, (np.ndarray, Solution, WarmStart)):
            raise InvalidArgumentError("warm_starts: give a list of starting points, e.g. [None, inputs, solution]")
        try:
            starts = self.input_corner_guesses() if warm_starts is None else list(warm_starts)
        except TypeError:
            raise InvalidTypeError(
                f"warm_starts: must be a list of starting points, got {type(warm_starts).__name__}"
            ) from None
        if not starts:
            raise InvalidArgumentError("warm_starts: give at least one starting point (None for the cold start)")
        sol = self._multistart(x0, reference, starts, solve_options)
        if raise_on_failure and not sol.success:
            raise SolveError(f"MPC solve failed: {sol.status.value}: {sol.message}")
        return sol

    def _multistart(self, x0, reference, starts, options, early_drop=None, parallel=True) -> Solution:
        """The core's multistart (see :meth:`solve_multistart`; ``early_drop``: None for the
        core's rule, False for none, or its five constants (after, slope_factor, margin,
        settled_contraction, settled_margin; see the core's ``EarlyDrop``); ``parallel=False`` solves
        the starts one after the other); the returned Solution's extra keys are dropped."""
        unknown = set(options) - {"tightening", "compensator", "u_ref", "mode"}
        if unknown:
            raise TypeError(f"solve() got an unexpected keyword argument {sorted(unknown)[0]!r}")
        N = self.horizon
        x0 = _per_stage("x0", x0, self.nx, 1, "one state")
        reference = _per_stage("reference", reference, self.nx, N + 1, "one state, or one per step 0 … N")
        u_ref = options.get("u_ref")
        if u_ref is not None:
            u_ref = _per_stage("u_ref", u_ref, self.nu, N, "one input, or one per step 0 … N−1")
        parts = [self._warm_parts(start) for start in starts]
        tightening = options.get("tightening")
        if tightening is not None:
            tightening = to_float("tightening", tightening).reshape(-1).tolist()
        compensator = options.get("compensator", "default")
        comp = self.compensator if _is_default(compensator) else compensator
        self._check_jacobian(comp, x0)
        out = self._core.solve_multistart(
            x0,
            reference,
            parts,
            u_ref,
            tightening,
            _compensator_core(comp),
            options.get("mode"),
            early_drop,
            parallel,
        )
        for key in ("start", "dropped", "total_iterations"):
            out.pop(key)
        out["status"] = Status(out["status"])
        return Solution(**out)

    def input_corner_guesses(self, fraction: float = 0.5) -> list:
        """The default starting points of :meth:`solve_multistart`: None (the cold start) and,
        for each corner of the input box, the constant inputs ``fraction`` of the way from the
        box's centre to that corner (an unbounded input: centre 0, half-width 1).

        Parameters
        ----------
        fraction : float, default 0.5
            In (0, 1].

        Returns
        -------
        list
            None and 2^m arrays of shape (N, m).
        """
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float, np.integer, np.floating)):
            raise InvalidTypeError(f"fraction: must be a number in (0, 1], got {fraction!r}")
        if not (0 < fraction <= 1):
            raise InvalidArgumentError(f"fraction: must lie in (0, 1], got {fraction}")
        lo, hi = np.asarray(self.u_min, dtype=float), np.asarray(self.u_max, dtype=float)
        bounded = np.isfinite(lo) & np.isfinite(hi)
        lo_f, hi_f = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
        one_sided = np.where(np.isfinite(lo), lo_f + 1, np.where(np.isfinite(hi), hi_f - 1, 0.0))
        centre = np.where(bounded, (lo_f + hi_f) / 2, one_sided)
        half = np.where(bounded, (hi_f - lo_f) / 2, 1.0)
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * self.nu, indexing="ij")).reshape(self.nu, -1).T
        return [None] + [np.tile(centre + fraction * half * c, (self.horizon, 1)) for c in corners]

    def predict(self, x0, inputs, compensator="default") -> np.ndarray:
        """The rollout of the prediction model f + g from x0 (in Python, one step at a time).

        Parameters
        ----------
        x0 : array_like, shape (n,)
            The initial state.
        inputs : array_like, shape (K, m)
            The inputs, any number K of steps (shape (K,) for a single input).
        compensator : LSSVR, OnlineLSSVR, FixedSizeLSSVR, Compensator or None, optional
            Overrides the MPC's compensator.

        Returns
        -------
        numpy.ndarray, shape (K+1, n)
            x0, x̂_1, … x̂_K.
        """
        comp = self.compensator if _is_default(compensator) else compensator
        x = finite_vector("x0", x0, self.nx)
        U = to_float("inputs", inputs)
        if U.ndim == 1:  # K inputs of a single-input system, or one step of several inputs
            U = U.reshape(-1, 1) if self.nu == 1 else U.reshape(1, -1)
        if U.ndim != 2 or U.shape[1] != self.nu or not np.all(np.isfinite(U)):
            raise InvalidArgumentError(f"inputs: need shape (K, {self.nu}) with finite values, got {np.shape(inputs)}")
        states = [x]
        for u in U:
            nxt = np.asarray(self.system.f(x, u), dtype=np.float64).reshape(-1)
            if comp is not None:
                g = predict_one(comp, np.concatenate([x, u]))
                if g.shape != nxt.shape:
                    raise InvalidArgumentError(
                        f"compensator: predict returned {g.size} values for one point, expected shape (1, {self.nx})"
                    )
                nxt = nxt + g
            states.append(nxt)
            x = nxt
        return np.array(states)
