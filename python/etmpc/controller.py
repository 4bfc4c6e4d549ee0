"""The event-triggered controller: control law (13) and learning in the loop.

:class:`EventTriggeredMPC` decides once per step whether to solve the optimal control problem
(its trigger), applies the rest of the last plan otherwise, and feeds every measured transition
to its learner. :func:`~etmpc.simulation.simulate` runs it against a plant and returns a
:class:`~etmpc.simulation.SimulationResult`.
"""

from __future__ import annotations

import copy
import math
import threading
import warnings
from collections import deque
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

import numpy as np

from ._arrays import finite_vector, real_vector
from ._learning import WINDOW_COVERAGE_FLOOR, LearnerData  # noqa: F401 (the floor is documented here)
from ._run import Run
from ._warn import user_stacklevel
from .bounds import _check_pairing, _checked_decision
from .compensator import check_learner, predict_one
from .errors import ConcurrentUseError, EtmpcWarning, InvalidArgumentError
from .lssvr import FixedSizeLSSVR, OnlineLSSVR
from .mpc import Status
from .safety import AssumptionChecks, SafetyDecision, SafetyRule
from .simulation import SimulationResult
from .terminal import _least_squares_equilibrium, default_terminal_controller, equilibrium_input

__all__ = ["EventTriggeredMPC", "SafetyDecision"]


class EventTriggeredMPC:
    """An MPC that re-solves only when its trigger fires (or every step for a periodic one).

    Use it step by step on a real plant, or through :func:`~etmpc.simulation.simulate`:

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
    learner : OnlineLSSVR, FixedSizeLSSVR or a learning Compensator, optional
        The compensator g, learned online from (x_k, u_k) → x_(k+1) − f(x_k, u_k) (a
        :class:`~etmpc.FixedSizeLSSVR` learns by ``partial_fit`` and keeps what it learned early;
        a window forgets what left it). Any other regressor follows
        :class:`~etmpc.compensator.Compensator` and has ``update(z, d)``, ``extend(Z, D)``,
        ``clear()`` and ``n_samples_`` (:data:`etmpc.compensator.LEARNER`); the MPC then calls its
        methods at every solve. None gives the
        standard event-triggered MPC on the MPC's own model (f, or f + the fixed ``compensator``
        the MPC was made with). :meth:`reset` empties it and gives it
        ``pretrain`` again, so that a reused controller repeats its run.
    terminal_controller : callable h(x) -> u, optional
        Used by the control law (13) once the plan is spent; default, chosen at each
        :meth:`reset` by :func:`~etmpc.terminal.default_terminal_controller`: the system's own
        ``terminal_controller(reference, u_ref, u_min, u_max)`` where it has that method,
        :func:`~etmpc.terminal.unicycle_terminal_controller` for the unicycle (whose
        linearisation at rest is not stabilisable), else
        :func:`~etmpc.terminal.lqr_terminal_controller` of the MPC's Q and R at (r*, u_ref)
        (u_ref, with a warning, where the linearisation at the reference is not stabilisable).
    terminal_radius : float or "auto", default "auto"
        The radius around r* within which h holds the state. A bound-based trigger's horizon
        lapse is quiet within it, capped by ρ(ε)·growth(N)^(1/w) and ``quiet_limit`` (the
        trigger's ``lapse_radius``; design note 21): once the plan is spent at rest, h goes on
        instead of a re-solve that the error bound says cannot improve on it. ``"auto"``: h's
        attribute ``terminal_radius`` where it has one (the default LQR's is the ball where it
        does not saturate), else 0, which forces every lapse outside the quiet region ρ(ε).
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
        each run (at construction where the learner is empty; a learner shared by the
        controllers of a schedule keeps what it holds, and ``reset(keep_learned=True)`` does not
        add them again).
    constants : Constants, optional
        The constants of the analysis: used for the tightening, by the safety rule (the radii
        of (12)), and recorded in the results.
    safety : bool
        Force a solve when the analysis' assumptions fail (rule "bound_exceeded"): the measured
        one-step error of the prediction model passed the bound in force (ε or γ), or the
        prediction error e(k|s) passed what the measured one-step errors since the solve explain
        (``safety_threshold``); or when the state leaves ``safety_box`` (rule "left_box"). The
        paper's rules relax as ‖x − r*‖ grows, so without it a falling plant can run on a stale
        plan.
        Independently of it, the controller warns once per run
        (:class:`~etmpc.errors.AssumptionWarning`) when an assumption of the analysis fails: the
        state outside the box the constants were computed over, or a one-step error above the
        trigger's bound (:attr:`assumption_violations`).
    safety_box : (x_min, x_max), optional
        The box the constants hold on: by default the box ``constants`` were computed over
        (:attr:`Constants.x_min <etmpc.bounds.Constants.x_min>`), else the MPC's state box. It
        also limits the triggers' quiet region (``quiet_limit``: the distance from r* to its
        boundary).
    safety_threshold : {"auto", "margin", "measured", "radii", "linear"}, default "auto"
        What the safety rule allows the prediction error j steps after a solve. ``"auto"`` is
        etmpc's choice: ``"margin"`` where the controller has ``constants``, else ``"measured"``
        (the attribute :attr:`safety_threshold` holds the resolved name); name one to keep it
        should the default's choice change. ``"margin"``: the error that cannot carry the next
        state out of the safety box, (m − b)/L_f̂ with m the distance from the plan's next state
        to the box's boundary and b the bound in force (Lemma 1 for one step: ‖x⁺ − x̂⁺‖ ≤ L_f̂ e
        + b), and, outside a small ball around r* (ν^(1/w)·D, the nominal bound's quiet region),
        no more than ``"measured"`` allows; at rest, where a plan on an unstable plant amplifies
        tiny errors, only the margin applies, so the rule stops solving there.
        ``"measured"``: the sum of the one-step errors of f̂ measured since the solve. To first
        order the deviation from the plan evolves as δᵢ₊₁ = Aᵢδᵢ + dᵢ, so dynamics that do not
        amplify it keep ‖δ_j‖ ≤ Σ‖dᵢ‖; a larger error means the plant is running away from the
        plan faster than its model errors explain, which only feedback stops (an unstable plant
        on a stale plan crosses it at the onset of the divergence, not at a worst-case radius).
        ``"radii"``: radius j of (12) with the bound in force (needs ``constants``; it grows like
        L_f̂ʲ and stops firing after the first steps where L_f̂ is large, a warning says so);
        ``"linear"``: j × the bound.
    first_solve : {"cold", "multistart"}, default "cold"
        How a run's first plan is found (always by SQP, also for an MPC in ``mode="rti"``, whose
        later steps each take one real-time iteration from the plan in force): one cold solve,
        or :meth:`MPC.solve_multistart` (the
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
        :class:`~etmpc.OnlineLSSVR`, a :class:`~etmpc.FixedSizeLSSVR` or a learner with the
        methods named above (the error names those it lacks), pre-training data of the
        wrong shape, or a bad option.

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
    >>> res.triggered.tolist(), res.trigger_rules[:2].tolist(), res.states.shape
    ([True, False, False, True, False, False], ['initial', 'periodic'], (7, 2))
    """

    def __init__(
        self,
        mpc,
        trigger,
        learner: Any = None,
        terminal_controller=None,
        terminal_radius: float | str = "auto",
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
        from .bounds import Constants
        from .mpc import MPC

        if not isinstance(mpc, MPC):
            raise InvalidArgumentError(f"mpc: must be an etmpc.MPC, got {type(mpc).__name__}")
        if constants is not None and not isinstance(constants, Constants):
            raise InvalidArgumentError(f"constants: must be an etmpc.Constants or None, got {type(constants).__name__}")
        if terminal_controller is not None and not callable(terminal_controller):
            raise InvalidArgumentError(
                f"terminal_controller: must be a function h(x) -> u or None, got {type(terminal_controller).__name__}"
            )
        auto_radius = isinstance(terminal_radius, str) and terminal_radius == "auto"
        if not auto_radius and (
            isinstance(terminal_radius, bool)
            or not isinstance(terminal_radius, (int, float, np.integer, np.floating))
            or not terminal_radius >= 0
        ):
            raise InvalidArgumentError(f"terminal_radius: must be a radius >= 0 or 'auto', got {terminal_radius!r}")
        if isinstance(eps_safety, bool) or not isinstance(eps_safety, (int, float, np.integer, np.floating)):
            raise InvalidArgumentError(f"eps_safety: must be a finite factor >= 1, got {eps_safety!r}")
        if not (math.isfinite(eps_safety) and eps_safety >= 1.0):
            raise InvalidArgumentError(f"eps_safety: must be a finite factor >= 1, got {eps_safety}")
        if isinstance(eps_window, bool) or not isinstance(eps_window, (int, np.integer)) or not 0 < eps_window <= 1e9:
            raise InvalidArgumentError(f"eps_window: must be an integer in 1 … 10⁹, got {eps_window!r}")
        if learner is not None and not isinstance(learner, (OnlineLSSVR, FixedSizeLSSVR)):
            check_learner(learner)
        from .bounds import Trigger

        if isinstance(trigger, type):
            raise InvalidArgumentError(
                f"trigger: got the class {trigger.__name__}, not a trigger; pass an instance of it (e.g. "
                "etmpc.PeriodicTrigger(), or Constants.paper_trigger(sigma, bound))"
            )
        if not isinstance(trigger, Trigger):
            missing = [m for m in ("reset", "solved", "check") if not callable(getattr(trigger, m, None))]
            raise InvalidArgumentError(
                f"trigger: must implement etmpc.Trigger (reset, solved, check); missing {', '.join(missing)}"
            )
        self.mpc, self.trigger, self.learner = mpc, trigger, learner
        self.terminal_controller = terminal_controller
        """h(x) as given (None: the default, chosen at each :meth:`reset`)."""
        self.terminal_radius = "auto" if auto_radius else float(terminal_radius)
        """The radius within which h holds the state, as given ("auto": h's own, else 0)."""
        self.eps_safety, self.eps_window, self.tighten = float(eps_safety), int(eps_window), bool(tighten)
        self.constants = constants
        """The constants, as given (or None)."""
        self.name = name or ("lssvr_etmpc" if learner is not None else "standard_etmpc")
        """The name used in results."""
        _check_pairing(mpc, trigger, constants)
        self._safety = SafetyRule.from_options(safety, safety_box, safety_threshold, mpc, constants)
        if not isinstance(first_solve, str) or first_solve not in ("cold", "multistart"):
            raise InvalidArgumentError(f"first_solve: must be 'cold' or 'multistart', got {first_solve!r}")
        self.first_solve = first_solve
        """How a run's first plan is found: "cold" or "multistart"."""
        self._data = LearnerData(learner, pretrain, mpc.nx, mpc.nu)
        self._recorded_constants = _resolved(constants, trigger)
        self._assumptions = AssumptionChecks(constants, trigger, self._safety)
        self._run: Run | None = None
        self._in_use = threading.RLock()

    @contextmanager
    def _exclusive(self, caller: str):
        """One thread at a time: a second thread's call raises instead of interleaving with the
        run in progress (the holding thread may re-enter, as :func:`~etmpc.simulation.simulate` does)."""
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
        mpc = self.mpc
        return default_terminal_controller(mpc.system, mpc.Q, mpc.R, reference, u_ref, mpc.u_min, mpc.u_max)

    def initial_eps(self) -> float:
        """ε before any online data.

        Returns
        -------
        float
            ``eps_safety`` × the largest norm of the learner's leave-one-out residuals (rows of
            its pre-training; for a :class:`~etmpc.FixedSizeLSSVR`, which keeps no samples, its
            residuals on the pre-training), or, without a learner (or data), the trigger's own
            ``bound`` (γ).
        """
        return self._data.initial_eps(self.eps_safety, self.trigger)[0]

    def reset(self, reference, u_ref=None, keep_learned: bool = False) -> None:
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
            (:func:`equilibrium_input`), recomputed with the learner at every solve and, while
            the terminal controller holds the state after a plan, every N steps, so that a
            set point with a non-zero holding input is tracked without an offset once g has
            learned the plant.
        keep_learned : bool, default False
            Keep what the learner has learned in earlier runs (its data and updates) instead of
            starting it again from ``pretrain``: a schedule of set points as consecutive runs,
            each from the state the last ended in (a learner with no data yet still gets the
            pre-training).

        Raises
        ------
        InvalidArgumentError
            A reference of the wrong shape, not finite, or outside the state box; a u_ref of the
            wrong shape, outside the input box, or (``"equilibrium"`` without a compensator or
            learner) no input in the box that holds f at r*.

        Warns
        -----
        RuntimeWarning
            ``"equilibrium"`` of a learned model that holds no input at r* to its own accuracy
            (:func:`~etmpc.terminal.equilibrium_threshold`): the least-squares input is used.
        """
        with self._exclusive("reset"):
            return self._reset(reference, u_ref, keep_learned)

    def _reset(self, reference, u_ref=None, keep_learned: bool = False) -> None:
        mpc = self.mpc
        ref = finite_vector("reference", reference, mpc.nx)
        for c in range(mpc.nx):
            if not (mpc.x_min[c] <= ref[c] <= mpc.x_max[c]):
                raise InvalidArgumentError(f"reference: entry {c} = {ref[c]} lies outside the state box")
        equilibrium = isinstance(u_ref, str)
        if equilibrium and u_ref != "equilibrium":
            raise InvalidArgumentError(f"u_ref: must be an array of {mpc.nu} inputs or 'equilibrium', got {u_ref!r}")
        if u_ref is None or equilibrium:
            ur = np.zeros(mpc.nu)
        else:
            ur = finite_vector("u_ref", u_ref, mpc.nu)
            if np.any(ur < mpc.u_min) or np.any(ur > mpc.u_max):
                raise InvalidArgumentError(f"u_ref: {ur.tolist()} lies outside the input box")
        if not isinstance(keep_learned, (bool, np.bool_)):
            raise InvalidArgumentError(f"keep_learned: must be True or False, got {keep_learned!r}")
        learned_model = self.learner is not None or mpc.compensator is not None
        if equilibrium and not learned_model:
            # f alone must hold r*: refused before anything changes (a learned model's is the
            # least-squares input, further down, with a warning where it holds none)
            ur = equilibrium_input(mpc.system, ref, None, u_min=mpc.u_min, u_max=mpc.u_max)
        self._run = None  # no run in force until this one has started
        self.trigger.reset()
        self._data.start_run(keep_learned)
        warned = False
        if equilibrium and learned_model:
            # of the model the first solve predicts with (f alone while a learner has no data)
            ur, missed = self._least_squares_equilibrium(ref, self._compensator(), None)
            if missed:
                warnings.warn(missed, RuntimeWarning, stacklevel=user_stacklevel())
                warned = True
        if hasattr(self.trigger, "quiet_limit"):
            self.trigger.quiet_limit = self._safety.distance_inside(ref)
        eps, eps_source = self._data.initial_eps(self.eps_safety, self.trigger)
        self._run = Run(
            ref,
            self._h(ref, ur),
            eps,
            deque(maxlen=self.eps_window),
            u_ref=ur,
            u_ref_equilibrium=equilibrium,
            eps_source=eps_source,
            warned_equilibrium=warned,
        )
        self._set_terminal_radius(self._run)
        self._assumptions.check_reference(self._run)
        bound = self._run.eps if self.learner is not None else float(getattr(self.trigger, "bound", math.nan))
        void = self._safety.void_margin(ref, bound)
        if void is not None:
            warnings.warn(void, EtmpcWarning, stacklevel=user_stacklevel())

    def _set_terminal_radius(self, run) -> None:
        """Gives the trigger the radius within which the run's h holds the state."""
        if hasattr(self.trigger, "terminal_radius"):
            given = self.terminal_radius
            self.trigger.terminal_radius = float(getattr(run.h, "terminal_radius", 0.0)) if given == "auto" else given

    def _recentre(self, run, learner) -> None:
        """u_ref (and h, and the trigger's terminal radius) on the input that holds f + g at r*
        now: the least-squares one (with a warning, once per run) where the learned model holds
        none exactly, e.g. g has picked up noise in a state the input cannot reach."""
        u, missed = self._least_squares_equilibrium(run.reference, learner, run.u_ref)
        if missed and not run.warned_equilibrium:
            run.warned_equilibrium = True
            warnings.warn(missed, RuntimeWarning, stacklevel=user_stacklevel())
        run.set_u_ref(u)
        self._set_terminal_radius(run)

    def _least_squares_equilibrium(self, reference, learner, u0) -> tuple[np.ndarray, str]:
        """The least-squares equilibrium (`terminal._least_squares_equilibrium`) of the MPC's model and box, to the
        learner's own accuracy."""
        mpc = self.mpc
        return _least_squares_equilibrium(
            mpc.system, reference, learner, mpc.u_min, mpc.u_max, u0, lambda: self._data.equilibrium_accuracy(learner)
        )

    @property
    def last_decision(self):
        """The decision of the latest :meth:`step`: a trigger's :class:`~etmpc.Decision` or a
        :class:`SafetyDecision` (None before the first step)."""
        return None if self._run is None or not self._run.rules else self._run.last_decision

    def _require_run(self) -> Run:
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

    def _measurement(self, run, x) -> np.ndarray:
        """A measured state, checked before anything records it: n finite numbers whose distance
        from r* does not overflow (the triggers' norms)."""
        x = finite_vector("x", x, self.mpc.nx, "entries (a measured state)")
        if not np.isfinite(np.linalg.norm(x - run.reference)):
            raise InvalidArgumentError(f"x: {x} is too far from the reference (‖x − r*‖ overflows); a glitch?")
        return x

    def _observe(self, x) -> None:
        run = self._require_run()
        x = self._measurement(run, x)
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
        g_k = np.zeros(self.mpc.nx) if g is None else predict_one(g, z)
        d_k = x - f_nom
        # the one-step error of the prediction model, and the bound the last step assumed it under
        model_error = float(np.linalg.norm(d_k - g_k))
        if not math.isfinite(model_error):
            raise InvalidArgumentError(f"x: {x} is too far from the model's prediction (its error overflows)")
        if learner is not None:  # first: a refused sample leaves the run as it was
            self._data.check_window_coverage(run, z)
            learner.update(z, d_k)
        run.model_error = model_error
        run.assumed_bound = float(getattr(self.trigger, "bound", 0.0) or 0.0)
        # before any measured error (the first transition) ε is the initial one: say where it came from
        source = run.eps_source + self._data.outside_pretraining(z) if learner is not None and not run.recent else None
        self._assumptions.check_bound(run, model_error, learned=learner is not None, source=source)
        run.recent.append(run.model_error)
        run.error_sum += run.model_error
        if learner is not None:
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

    @property
    def safety(self) -> bool:
        """Whether the safety rule is on."""
        return self._safety.on

    @property
    def safety_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(x_min, x_max) of the safety rule's ``left_box``, two arrays of shape (n,)."""
        return self._safety.box

    @property
    def safety_threshold(self) -> str:
        """What the safety rule checks the prediction error against: "margin", "measured", "radii" or "linear"."""
        return self._safety.threshold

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
            given = real_vector("x", x)
            if given.shape != run.states[-1].shape or not np.array_equal(given, run.states[-1]):
                if run.retry is None:
                    raise InvalidArgumentError(
                        "x: differs from the state observed last; step(x) acts on the newest measurement, "
                        "observe(x) records the final one of a run"
                    )
                given = self._measurement(run, given)
                # The last step raised before acting: this measurement replaces the one it could not
                # act on (nothing is learned from it, as the input applied in between is unknown).
                run.states[-1] = given.copy()
        x = run.states[-1]
        mpc, trig, learner = self.mpc, self.trigger, self.learner
        x_err = x - run.reference
        self._assumptions.check_box(run, x)
        if learner is not None and hasattr(trig, "bound"):
            trig.bound = run.eps
        if run.plan is not None:
            self._extend_prediction(run, run.since + 1)
        e = 0.0 if run.plan is None else float(np.linalg.norm(x - run.prediction(run.since)))
        bound = getattr(trig, "bound", None)
        allowed = self._safety.allowed_error(run, bound) if run.plan is not None else math.nan
        if run.retry is not None:  # the decision of the step that raised, so the trigger counts it once
            decision = run.retry
        else:
            decision = _checked_decision(trig.check(x_err, e), first=run.plan is None)
            if not decision.solve:
                decision = self._safety.check(run, x, e, decision.rule == "quiet", bound) or decision
            else:
                run.safety_streak = 0  # the trigger's solve: not the safety rule's
            run.retry = decision  # until this step has acted
        solve_t, solve_it, solve_st = math.nan, 0, None
        if not decision.solve:
            self._refresh_learned_equilibrium(run)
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
                self._recentre(run, comp)
            options = dict(tightening=radii, compensator=comp, u_ref=run.u_ref)
            if run.plan is None:
                # A real-time iteration improves the plan in force; with none yet (the first step of
                # a run) the plan is a full solve, as a cold RTI plan is one QP from the guess.
                options["mode"] = "sqp"
            if run.plan is None and self.first_solve == "multistart":
                sol = mpc.solve_multistart(x, run.reference, **options)
            else:
                sol = mpc.solve(x, run.reference, warm_start=warm, **options)
            solve_t, solve_it, solve_st = sol.solve_time, sol.iterations, sol.status
            if not sol.success:
                run.qp_failures += 1
                if run.qp_failures == 1:
                    kept = sol.status == Status.QP_FAILED and run.plan is not None
                    warnings.warn(
                        f"step {len(run.states) - 1}: the MPC's solve ended with status {sol.status.value!r} "
                        f"({sol.message}); "
                        + ("the controller keeps the plan in force" if kept else "the controller uses its plan")
                        + " (said once per run: SimulationResult.solve_status and summary()['qp_failures'] "
                        "count them all)",
                        EtmpcWarning,
                        stacklevel=user_stacklevel(),
                    )
            # A plan that misses its constraints (state box, terminal set) still starts from the
            # measured state and beats the stale one; a failed QP's plan is only the old guess.
            if sol.status != Status.QP_FAILED or run.plan is None:
                run.plan, run.since, run.error_sum, run.beyond = sol, 0, 0.0, []
            trig.solved(x_err)
        # control law (13): the rest of the plan, then the terminal controller
        assert run.plan is not None  # the first step always solves
        plan_u = run.plan.inputs
        u = plan_u[run.since] if run.since < len(plan_u) else self._terminal_input(run, x)
        u = np.clip(u, mpc.u_min, mpc.u_max)
        self._assumptions.check_decrease(run, trig, x_err, e, decision)
        run.retry = None
        run.allowed.append(allowed)
        run.record(decision, e, float(getattr(trig, "bound", math.nan)), solve_t, solve_it, solve_st, u)
        run.preds.append(run.prediction(run.since + 1))
        run.u_refs.append(run.u_ref.copy())
        run.since += 1
        run.pending = True
        return u.copy()

    @property
    def assumption_violations(self) -> dict:
        """The assumptions of the analysis that failed in the current run, each with the first
        step it failed at: ``"box"`` (the state outside the box the constants were computed over),
        ``"bound"`` (a one-step error of the prediction model above the trigger's bound, γ or
        ε) and ``"decrease"`` (the cost decrease Theorem 1 promises while the rules hold did not
        happen: (1 − σ) α Σ‖x_i − r*‖^w since the solve passed the plan's cost J*, a stale plan
        that the constants scaled by κ count as harmless) and ``"reference"`` (the run tracks
        another reference than the constants were computed around; step 0). Each also raised an
        :class:`~etmpc.errors.AssumptionWarning` once, when it first failed. Empty before a run and when none failed."""
        return {} if self._run is None else dict(self._run.violations)

    def _refresh_learned_equilibrium(self, run) -> None:
        """Once the plan is spent and h holds the state, re-centres u_ref="equilibrium" (and h) on
        the learner's current equilibrium every N steps: without a solve it would keep the one of
        the last solve, and the learner's later data would never move the offset it leaves."""
        N, spent = self.mpc.horizon, run.since - len(run.plan.inputs)
        if not (run.u_ref_equilibrium and self.learner is not None and spent >= 0 and spent % N == 0):
            return
        comp = self._compensator()
        if comp is None:
            return
        self._recentre(run, comp)
        # the predictions after this step follow the new h
        del run.beyond[run.since - len(run.plan.states) + 1 :]
        self._extend_prediction(run, run.since + 1)

    def _extend_prediction(self, run, k: int) -> None:
        """Makes x̂(s + k|s) available: once the plan is spent, the prediction model f̂ runs on
        with control law (13)'s h, so that the errors after a quiet horizon lapse are measured
        against what f̂ and h predict (not against the plan's last state)."""
        xs = run.plan.states
        while len(xs) + len(run.beyond) <= k:
            last = run.beyond[-1] if run.beyond else xs[-1]
            u = np.clip(self._terminal_input(run, last), self.mpc.u_min, self.mpc.u_max)
            run.beyond.append(self.mpc.predict(last, u[None, :], compensator=self._compensator())[-1])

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
        if not run.inputs:
            raise InvalidArgumentError("result: no step taken yet; call step(x) first")
        return run.result(self.name, self.mpc, copy.deepcopy(self._recorded_constants))


def _resolved(constants, trigger) -> dict:
    """The constants as the results record them (:meth:`~etmpc.Constants.to_dict`; empty without):
    where they scale relative to the trigger, with the raw κ the trigger uses (read from its
    L_Z_0) beside the constants' ``kappa_rel`` it came from."""
    if constants is None:
        return {}
    if getattr(constants, "kappa", 1.0) is not None:
        return constants.to_dict()
    try:
        kappa = float(trigger.lz[0]) / float(constants.lz_unscaled[0])
    except (AttributeError, TypeError, ValueError, IndexError):
        return constants.to_dict()
    sources = {**constants.sources, "kappa": f"relative: kappa_rel = {constants.kappa_rel:g}"}
    # Constants holds one of kappa and kappa_rel; the record keeps both.
    return {
        **replace(constants, kappa=kappa, kappa_rel=None, sources=sources).to_dict(),
        "kappa_rel": constants.kappa_rel,
    }
