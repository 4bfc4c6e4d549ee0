"""The linearised MPC of (11) on the prediction model f̂ = f + g, solved by Clarabel.

:class:`MPC` builds the sparse multiple-shooting QP once per problem shape and keeps the solver
alive between calls; :meth:`MPC.solve` iterates it (SQP with a line search, or one real-time
iteration) and returns a :class:`Solution`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _core
from .errors import InvalidArgumentError, NumericalError
from .lssvr import LSSVR, OnlineLSSVR


class SolveError(NumericalError):
    """Raised by ``MPC.solve(..., raise_on_failure=True)`` when a QP fails or the plan ends
    outside the terminal set."""


@dataclass(frozen=True)
class Solution:
    """A plan: ``inputs`` (N, m) and the ``states`` (N+1, n) the prediction model gives for
    them from x0, the cost J of (11) along them, and how the solve went."""

    inputs: np.ndarray
    states: np.ndarray
    cost: float
    iterations: int
    qp_iterations: int
    status: str
    success: bool
    solve_time: float
    qp_time: float

    def shifted(self, h=None, steps: int = 1) -> np.ndarray:
        """The control law (13) as a warm start: drop the first ``steps`` inputs and append the
        terminal controller's input h(x̂) at the predicted end states (zeros without ``h``)."""
        if not (1 <= steps <= len(self.inputs)):
            raise InvalidArgumentError(f"steps: must lie in 1 … {len(self.inputs)}, got {steps}")
        tail = []
        x = self.states[-1]
        for _ in range(steps):
            tail.append(np.zeros(self.inputs.shape[1]) if h is None else np.asarray(h(x), dtype=float).reshape(-1))
        return np.vstack([self.inputs[steps:], np.array(tail)])


def _matrix(name, M, n=None):
    M = np.atleast_2d(np.asarray(M, dtype=np.float64))
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise InvalidArgumentError(f"{name}: must be a square matrix, got shape {M.shape}")
    if n is not None and M.shape[0] != n:
        raise InvalidArgumentError(f"{name}: must be {n}×{n}, got {M.shape}")
    return np.ascontiguousarray(M)


def _bounds(name, v, n, default):
    if v is None:
        return [default] * n
    arr = np.asarray(v, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        raise InvalidArgumentError(f"{name}: expected {n} entries, got {arr.size}")
    return arr.tolist()


def _compensator_core(comp):
    if comp is None:
        return None
    if isinstance(comp, LSSVR):
        return comp._fitted()
    if isinstance(comp, OnlineLSSVR):
        return comp._core
    raise InvalidArgumentError(f"compensator: must be an etmpc.LSSVR or etmpc.OnlineLSSVR, got {type(comp).__name__}")


class MPC:
    """min Σᵢ ‖x̂ᵢ − r‖²_Q + ‖uᵢ‖²_R + ‖x̂_N − r‖²_P subject to x̂_{i+1} = f(x̂ᵢ, uᵢ) + g(x̂ᵢ, uᵢ),
    input and state boxes (optionally tightened per step), and optionally the terminal set
    X_f = {(x − r)ᵀP(x − r) ≤ ``terminal_alpha``}.

    ``system`` is :class:`~etmpc.Unicycle`, :class:`~etmpc.LinearSystem`, or any object with
    ``f(x, u)`` and ``jacobians(x, u) -> (A, B)`` (numpy in and out; slower but the same MPC).
    ``compensator`` is an :class:`~etmpc.LSSVR` or :class:`~etmpc.OnlineLSSVR` over z = (x, u)
    with n outputs, or None for the nominal model; an OnlineLSSVR is read at each solve, so
    updates made between solves are used.

    ``mode="sqp"`` iterates to ``tol`` (at most ``max_iter`` QPs, a backtracking line search on
    an ℓ₁ merit unless ``line_search=False``); ``mode="rti"`` takes one QP per call from the
    warm start. With the built-in systems the QPs carry the dynamics' second derivatives, so the
    SQP takes exact Newton steps near a solution; Python systems use Gauss–Newton.

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), horizon=20, Q=2 * np.eye(3), R=0.5 * np.eye(2),
    ...                 P=np.eye(3), u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf],
    ...                 x_max=[10, 10, np.inf])
    >>> sol = mpc.solve([0, 0, 0], reference=[5, 8, np.pi])
    >>> sol.status, sol.inputs.shape
    ('converged', (20, 2))
    """

    def __init__(self, system, horizon: int, Q, R, P, u_min=None, u_max=None, x_min=None, x_max=None,
                 compensator=None, terminal_alpha: float | None = None, mode: str = "sqp",
                 max_iter: int = 100, tol: float = 1e-8, line_search: bool = True):
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise InvalidArgumentError(f"horizon: must be an integer >= 1, got {horizon!r}")
        Q = _matrix("Q", Q)
        n = Q.shape[0]
        R = _matrix("R", R)
        m = R.shape[0]
        P = _matrix("P", P, n)
        self.system = system
        self.horizon = int(horizon)
        self.Q, self.R, self.P = Q, R, P
        self.u_min, self.u_max = _bounds("u_min", u_min, m, -np.inf), _bounds("u_max", u_max, m, np.inf)
        self.x_min, self.x_max = _bounds("x_min", x_min, n, -np.inf), _bounds("x_max", x_max, n, np.inf)
        _compensator_core(compensator)
        self.compensator = compensator
        self.terminal_alpha = terminal_alpha
        self._core = _core.MpcCore(system, self.horizon, Q, R, P, self.u_min, self.u_max, self.x_min, self.x_max,
                                   None if terminal_alpha is None else float(terminal_alpha), str(mode),
                                   int(max_iter), float(tol), bool(line_search))
        self.mode = mode

    @property
    def nx(self) -> int:
        return self._core.nx

    @property
    def nu(self) -> int:
        return self._core.nu

    def solve(self, x0, reference, warm_start=None, tightening=None, raise_on_failure: bool = False,
              mode: str | None = None, compensator="default") -> Solution:
        """Solves from ``x0`` towards ``reference``.

        ``warm_start``: inputs (N, m) to start from (e.g. ``previous.shifted(h)``); the default is
        zeros clipped to the input box. ``tightening``: radii (N+1,) by which the state box of
        step j shrinks (see :meth:`etmpc.Constants.radii`).

        ``status`` is ``"converged"``, ``"max_iterations"`` (the last iterate, usable), ``"rti"``,
        ``"qp_failed: …"`` (the starting inputs are returned) or, with a terminal set,
        ``"terminal_set_not_reached: v"``: the terminal cone is elastic in the QPs (a hard cone is
        often infeasible at a cold start, where the linearised unicycle cannot turn its
        position), and the plan returned ends outside X_f by v = ‖P^½(x̂_N − r)‖ − √α, e.g.
        because X_f cannot be reached in N steps. The last two have ``success=False`` and raise
        :class:`SolveError` with ``raise_on_failure``; the MPC stays usable either way.
        """
        x0 = np.asarray(x0, dtype=np.float64).reshape(-1).tolist()
        reference = np.asarray(reference, dtype=np.float64).reshape(-1).tolist()
        if warm_start is not None:
            ws = np.asarray(warm_start, dtype=np.float64)
            if ws.shape != (self.horizon, self.nu):
                raise InvalidArgumentError(f"warm_start: expected shape ({self.horizon}, {self.nu}), got {ws.shape}")
            warm_start = ws.reshape(-1).tolist()
        if tightening is not None:
            tightening = np.asarray(tightening, dtype=np.float64).reshape(-1).tolist()
        comp = self.compensator if compensator == "default" else compensator
        out = self._core.solve(x0, reference, warm_start, tightening, _compensator_core(comp), mode)
        sol = Solution(**out)
        if raise_on_failure and not sol.success:
            raise SolveError(f"MPC solve failed: {sol.status}")
        return sol

    def predict(self, x0, inputs, compensator="default") -> np.ndarray:
        """Rollout of the prediction model f + g from x0 with ``inputs`` (N', m) → (N'+1, n)."""
        comp = self.compensator if compensator == "default" else compensator
        x = np.asarray(x0, dtype=np.float64).reshape(-1)
        states = [x]
        for u in np.atleast_2d(np.asarray(inputs, dtype=np.float64)):
            nxt = np.asarray(self.system.f(x, u), dtype=np.float64)
            if comp is not None:
                nxt = nxt + np.asarray(comp.predict_one(np.concatenate([x, u])), dtype=np.float64).reshape(-1)
            states.append(nxt)
            x = nxt
        return np.array(states)
