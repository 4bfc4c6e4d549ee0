"""The closed-loop simulation: :func:`simulate` runs an
:class:`~etmpc.controller.EventTriggeredMPC` against a plant and returns a
:class:`SimulationResult`; a failed run raises a :class:`SimulationError` with the run so far.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from ._arrays import check_count, finite_vector, object_array
from .errors import ConcurrentUseError, EtmpcError, InvalidArgumentError, ModelFormatError
from .mpc import Status

if TYPE_CHECKING:
    from .controller import EventTriggeredMPC

__all__ = ["simulate", "SimulationResult", "SimulationError"]

_RESULT_FORMAT = "etmpc.SimulationResult"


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
    trigger_rules: np.ndarray
    """The rule that decided at each step, solve or not: a numpy str array, shape (steps,), of
    "initial", "eq19", "eq20", "eq21", "measured_error", "horizon_lapse", "periodic",
    "bound_exceeded", "left_box", "quiet" or your rule's. It compares elementwise
    (``res.trigger_rules == "eq19"`` is a bool array); a rule name alone does not say whether
    the step solved (a step where (19) held is "eq19" too): ``triggered`` does."""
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
    solve_status: np.ndarray
    """The solve's :class:`~etmpc.Status` at k, None where none: an object array, shape (steps,).
    It compares elementwise (``res.solve_status == "converged"``); count the statuses with
    ``np.unique(res.solve_status[res.triggered], return_counts=True)`` (None does not sort
    with them)."""
    disturbance: np.ndarray
    """The true d(x_k, u_k) = x_(k+1) − f(x_k, u_k), shape (steps, n)."""
    disturbance_predicted: np.ndarray
    """g(x_k, u_k) before the update, shape (steps, n) (0 without a learner)."""
    qp_failures: int
    """Solves with ``success=False``."""
    tightening_skipped: int
    """Solves at which the tightening was skipped because a tightened box would be empty."""
    constants: dict = field(default_factory=dict)
    """``Constants.to_dict()`` of the controller's constants (empty without). For a relative κ,
    ``"kappa"`` is the raw κ the trigger used and ``"kappa_rel"`` the constants' ν it came from."""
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
    """The prediction error the safety rule allowed at each step (steps,), by the controller's
    ``safety_threshold``: the one-step errors measured since the solve, summed ("measured", what
    the default "auto" resolves to), radius j of (12) ("radii") or j × the bound ("linear");
    NaN where the rule was off or had no bound."""

    def save(self, path) -> None:
        """Writes the run to a portable JSON file, to plot or compare later.

        Parameters
        ----------
        path : str or os.PathLike
            The file (strict JSON: NaN and ±inf as strings); :meth:`load` restores the arrays
            bit for bit with their dtype and shape (a NaN as NaN: its sign and payload are not
            kept), the statuses as :class:`~etmpc.Status`, and ``constants`` as JSON has it
            (tuples as lists). Written through a temporary file
            that then replaces ``path``, as :meth:`LSSVR.save <etmpc.LSSVR.save>`.

        Examples
        --------
        >>> import numpy as np, etmpc, tempfile, os
        >>> sys = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
        >>> mpc = etmpc.MPC(sys, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
        >>> res = etmpc.simulate(sys, etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=3)), [1, 0], 9, [0, 0])
        >>> path = os.path.join(tempfile.mkdtemp(), "run.json")
        >>> res.save(path)
        >>> again = etmpc.SimulationResult.load(path)
        >>> bool(np.array_equal(again.states, res.states)), again.solve_status[0], again.summary() == res.summary()
        (True, <Status.CONVERGED: 'converged'>, True)
        """
        from ._expansion import write_json

        doc = {"format": _RESULT_FORMAT}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "solve_status":
                value = [None if v is None else v.value for v in value]
            elif isinstance(value, np.ndarray):
                data = _strict(value.astype(float).ravel().tolist() if value.dtype.kind == "f" else value.tolist())
                value = {"dtype": value.dtype.str, "shape": list(value.shape), "data": data}
            else:
                value = _strict(value)
            doc[f.name] = value
        write_json(path, doc)

    @classmethod
    def load(cls, path) -> SimulationResult:
        """Reads a run written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        SimulationResult

        Raises
        ------
        ModelFormatError
            The file is not a saved run (not JSON, a field missing, of the wrong kind or dtype,
            or arrays whose rows do not match the run's steps), naming the field.
        InvalidArgumentError
            ``path`` cannot be read.
        """
        from ._expansion import check_path, read_json

        path = check_path(path)
        doc = read_json(path, "simulation result")
        where = f"path: {os.fspath(path)!r}"
        if not isinstance(doc, dict) or doc.get("format") != _RESULT_FORMAT:
            raise ModelFormatError(f"{where} is not a saved etmpc SimulationResult")
        missing = [f.name for f in fields(cls) if f.name not in doc]
        if missing:
            raise ModelFormatError(f"{where}: the field {missing[0]!r} is missing")
        values = {}
        for f in fields(cls):
            try:
                values[f.name] = _decoded(f.name, doc[f.name])
            except (TypeError, ValueError, OverflowError) as exc:
                raise ModelFormatError(f"{where}: the field {f.name!r}: {exc}") from None
        try:
            _check_shapes(values)
        except ValueError as exc:
            raise ModelFormatError(f"{where}: {exc}") from None
        return cls(**values)

    def plot(self, path=None, state_names=None, input_names=None, time_unit=None):
        """The run on one figure (see :func:`etmpc.plot.plot_result`).

        Parameters
        ----------
        path : str or os.PathLike, optional
            Write the figure there (PNG, PDF, … by the suffix) and close it.
        state_names : sequence of str, optional
            n labels (default x0, x1, …).
        input_names : sequence of str, optional
            m labels (default u0, u1, …).
        time_unit : str, optional
            The unit of the system's ``dt`` (e.g. "s"), for the time axes' labels.

        Returns
        -------
        matplotlib.figure.Figure or None
            The figure when no ``path`` is given.
        """
        from .plot import plot_result

        return plot_result(self, path, state_names, input_names, time_unit)

    def closed_loop_cost(self, u_ref=None) -> float:
        """The MPC's own cost along the run.

        Parameters
        ----------
        u_ref : array_like of shape (m,), optional
            The input the cost is centred on, in place of the run's own (``self.u_ref``, per
            step). Runs whose controllers held r* with different inputs (a nominal model's
            equilibrium against a learned one's) compare only on one: pass the plant's.

        Returns
        -------
        float
            Σ_k ‖x_k − r*‖²_Q + ‖u_k − u_ref,k‖²_R over the steps, plus ‖x_final − r*‖²_P on
            the final state (when the run has one after its last input).

        Raises
        ------
        InvalidArgumentError
            A result made without the weights, or a ``u_ref`` of the wrong length or not finite.
        """
        if self.Q is None:
            raise InvalidArgumentError("closed_loop_cost: this result has no weights (Q, R, P)")
        err = self.states - self.reference
        steps = len(self.inputs)
        if u_ref is not None:
            du = self.inputs - finite_vector("u_ref", u_ref, self.inputs.shape[1], "inputs")
        else:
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
            = Σ_k ‖u_(k+1) − u_k‖₁, ``solve_time_median_ms``, ``solve_iterations_median``,
            ``qp_failures`` and ``max_error_ratio`` = max_k e(k|s)/bound_k, how far the plan in
            force went stale in units of the one-step bound (γ or ε; NaN for a trigger without
            one). Lemma 1 allows it to reach (L_f̂ʲ − 1)/(L_f̂ − 1) j steps after a solve: 8 in
            the paper's nominal run, 49 in its learned one (whose ε is small).
        """
        err = self.states - self.reference
        st = self.solve_times[np.isfinite(self.solve_times)]
        # np.asarray: a result made by hand may hold a list or a tuple of rules
        fired = np.asarray(self.trigger_rules, dtype=str)[np.asarray(self.triggered, dtype=bool)]
        return {
            "triggers": int(self.triggered.sum()),
            "closed_loop_cost": self.closed_loop_cost() if self.Q is not None else math.nan,
            "safety_solves": int(np.isin(fired, ["bound_exceeded", "left_box"]).sum()),
            "tracking_cost": float(np.sum(err**2)),
            "final_error": float(np.linalg.norm(err[-1])),
            "input_variation": float(np.sum(np.abs(np.diff(self.inputs, axis=0)))),
            "solve_time_median_ms": float(np.median(st) * 1e3) if st.size else 0.0,
            "solve_iterations_median": float(np.median(self.solve_iterations[self.triggered]))
            if self.triggered.any()
            else 0.0,
            "qp_failures": int(self.qp_failures),
            "max_error_ratio": _max_ratio(self.prediction_errors, self.eps),
        }


def _max_ratio(errors, bounds) -> float:
    """max e/bound over the steps with a bound > 0 (NaN where none has)."""
    e, b = np.asarray(errors, dtype=float), np.asarray(bounds, dtype=float)
    ok = np.isfinite(b) & (b > 0) & np.isfinite(e)
    return float(np.max(e[ok] / b[ok])) if ok.any() else math.nan


def simulate(
    plant,
    controller: EventTriggeredMPC,
    x0,
    steps: int,
    reference,
    progress: bool = False,
    u_ref=None,
    keep_learned: bool = False,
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
    keep_learned : bool, default False
        Keep what the controller's learner learned in earlier runs (see
        :meth:`EventTriggeredMPC.reset`): a schedule of set points as consecutive runs.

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
    from .controller import EventTriggeredMPC

    if not isinstance(controller, EventTriggeredMPC):
        raise InvalidArgumentError(f"controller: must be an etmpc.EventTriggeredMPC, got {type(controller).__name__}")
    check_count("steps", steps)
    x = finite_vector("x0", x0, controller.mpc.nx)
    with controller._exclusive("simulate"):
        controller.reset(reference, u_ref, keep_learned)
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


# What each array field of a saved run must decode to: its dtype kind and its leading length
# ("steps", "steps+1", or "any"); per-step fields have one row per step.
_ARRAY_FIELDS = {
    "reference": ("f", "any"),
    "time": ("f", "states"),
    "states": ("f", "any"),
    "inputs": ("f", "steps"),
    "triggered": ("b", "steps"),
    "trigger_rules": ("U", "steps"),
    "trigger_sides": ("f", "steps"),
    "predicted_states": ("f", "any"),
    "prediction_errors": ("f", "steps"),
    "eps": ("f", "steps"),
    "solve_times": ("f", "steps"),
    "solve_iterations": ("i", "steps"),
    "disturbance": ("f", "any"),
    "disturbance_predicted": ("f", "any"),
    "Q": ("f", "any"),
    "R": ("f", "any"),
    "P": ("f", "any"),
    "u_min": ("f", "any"),
    "u_max": ("f", "any"),
    "u_ref": ("f", "steps"),
    "safety_threshold": ("f", "steps"),
}
_SCALAR_FIELDS = {"name": str, "qp_failures": int, "tightening_skipped": int, "dt": float, "constants": dict}


def _strict(value):
    """``value`` with non-finite floats as "nan", "inf", "-inf" and numpy scalars as Python ones,
    so that the JSON is strict (json would write NaN and refuse numpy types)."""
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    if isinstance(value, np.ndarray):
        return _strict(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def _restored(value):
    """The inverse of :func:`_strict` for a JSON value (the strings "nan", "inf", "-inf")."""
    if isinstance(value, dict):
        return {k: _restored(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_restored(v) for v in value]
    return float(value) if value in ("nan", "inf", "-inf") else value


def _decoded(name: str, value):
    """One field of a saved run, checked against what a run holds there."""
    if name == "solve_status":
        if not isinstance(value, list):
            raise TypeError("must be a list of statuses")
        return object_array([None if v is None else Status(v) for v in value])
    if name in _ARRAY_FIELDS:
        if value is None and name in ("Q", "R", "P", "u_min", "u_max", "u_ref", "safety_threshold"):
            return None
        if not (isinstance(value, dict) and set(value) == {"dtype", "shape", "data"}):
            raise TypeError("must be an array: {dtype, shape, data}")
        kind = _ARRAY_FIELDS[name][0]
        dtype = np.dtype(value["dtype"])
        if dtype.kind != kind or not isinstance(value["data"], list):
            raise TypeError(f"dtype {dtype.str!r} is not of kind {kind!r}, or its data is not a list")
        shape = value["shape"]
        if not (isinstance(shape, list) and all(isinstance(d, int) and d >= 0 for d in shape)):
            raise ValueError(f"shape {shape!r} is not a list of sizes")
        data = value["data"]
        if kind == "f":
            data = [float(v) for v in data]
        elif not all(isinstance(v, bool if kind == "b" else (int if kind == "i" else str)) for v in data):
            raise TypeError(f"its data are not all of dtype {dtype.str!r}")
        return np.array(data, dtype=dtype).reshape(shape)
    wanted = _SCALAR_FIELDS[name]
    if value is None and name == "dt":
        return None
    if name == "constants":
        value = _restored(value)
    if wanted is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, wanted) or isinstance(value, bool):
        raise TypeError(f"must be a {wanted.__name__}, got {value!r}")
    return value


def _check_shapes(values: dict) -> None:
    """The per-step fields of a loaded run agree with its step count and state dimension."""
    steps, n = len(values["triggered"]), values["reference"].shape[0] if values["reference"].ndim == 1 else -1
    if n < 1:
        raise ValueError("the field 'reference' must be a vector of the states")
    if values["states"].ndim != 2 or values["states"].shape[1] != n or len(values["states"]) not in (steps, steps + 1):
        raise ValueError(f"the field 'states' must have shape ({steps} + 1, {n}), got {values['states'].shape}")
    for name, (_, leading) in _ARRAY_FIELDS.items():
        arr = values[name]
        if arr is None or leading == "any":
            continue
        length = len(values["states"]) if leading == "states" else steps
        if arr.ndim == 0 or len(arr) != length:
            raise ValueError(f"the field {name!r} must have {length} rows, got shape {arr.shape}")
    if len(values["solve_status"]) != steps:
        raise ValueError(f"the field 'solve_status' must have {steps} entries, got {len(values['solve_status'])}")
