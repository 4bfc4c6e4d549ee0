"""The analysis of Sections III–IV: Lipschitz constants, horizon constants, tightening, and the
event-trigger rules, computed by the Rust core.

Where the paper writes L_f in (9), (12), (20) and (21), the prediction error propagates through the
prediction model f̂ = f + g (Lemma 1's recursion), so those places use L_f̂ = L_f + L_g: the
functions below take ``lfhat``. Everything works in error coordinates x − r*.

Functions (all raise :class:`~etmpc.InvalidArgumentError` naming the bad argument):

* ``growth(L, j)`` — (Lʲ − 1)/(L − 1), equal to j at L = 1.
* ``lz(lfhat, lv, lc, horizon)`` — L_Z_j of (17), j = 0 … N−1.
* ``tightening_radii(lfhat, eps, horizon)`` — radii of B_j(ε) in (12), j = 0 … N.
* ``tighten_box(x_min, x_max, radius, j)`` — X ∼ B(r): the box shrunk by r on every side.
* ``feasibility_eps_bound(alpha_phi, alpha_v, lv, lfhat, horizon)`` — Lemma 3 (14).
* ``cost_decrease_bound_0`` / ``cost_decrease_bound_j`` — Theorem 1 (15)–(16).
* ``unicycle_state_lipschitz(dt, v_max, delta=0)`` — exact L_f of the unicycle.
* ``quadratic_lipschitz(P, x_min, x_max, reference)`` — Lipschitz constant of ‖x − r‖²_P on a box.
* ``sampled_state_lipschitz(system, ...)`` — max ‖∂f/∂x‖ over a sample, for any system.
* ``sampled_lipschitz(g, Z)`` — the compensator's Lipschitz constant in x estimated on samples
  (tight), beside ``g.lipschitz_bound()`` (global, valid everywhere, loose).

Triggers: :class:`PaperTrigger`, :class:`MeasuredErrorTrigger`, :class:`PeriodicTrigger`, each with
``solved(x_err)`` at a solve and ``check(x_err, e) -> Decision`` once per step.

Examples
--------
The growth factor is j at L = 1, and the radii of (12) grow with it:

>>> import numpy as np, etmpc
>>> from etmpc import bounds
>>> bounds.growth(1.0, 5), round(bounds.growth(2.0, 3), 12)  # j at L = 1; 1 + 2 + 4
(5.0, 7.0)
>>> bounds.tightening_radii(1.0, 0.1, 4)
array([0. , 0.1, 0.2, 0.3, 0.4])
>>> lz = bounds.lz(1.2, 10.0, 5.0, 20)
>>> lz.shape, bool(lz[0] > lz[-1] == 10.0)
((20,), True)

A trigger from constants: the first check forces a solve, then (19) compares the measured
error against σα‖x − r*‖^w:

>>> trig = etmpc.PaperTrigger(list(1e-3 * lz), 1.2, 0.5, 2.0, 0.5, 0.01)
>>> trig.check([1.0, 0.0], 0.0).rule
'initial'
>>> trig.solved([1.0, 0.0])
>>> d = trig.check([0.9, 0.0], 0.02)
>>> d.rule, d.solve, round(d.rhs, 3)
('eq19', False, 0.25)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field, replace
from typing import Protocol, runtime_checkable

import numpy as np

from . import _core
from ._arrays import check_count, float_list, real_vector
from ._warn import user_stacklevel
from .errors import EtmpcWarning, InvalidArgumentError
from .lipschitz import (
    cost_alpha_w,
    quadratic_lipschitz,
    running_cost_lipschitz,
    sampled_lipschitz,
    sampled_state_lipschitz,
)

DEFAULT_KAPPA_REL = 1e-3
"""The relative κ ν that :meth:`Constants.compute` gives by default (design note 17): κ = ν σ α
D^w / (L_Z_0 · bound), so the quiet region of the trigger's bound has the radius ν^(1/w) D,
0.03 D for w = 2, three decades below ν = 1 where it fills the box and the count jumps to a solve
at nearly every step. Chosen on five systems (the pendulum and cart-pole examples, the paper's
unicycle, a thermal model, a double integrator with drag) against calibrate_kappa(target=0.25):
within 2× of its count on 7 of their 10 controllers and on 3 of 4 of two held-out systems, at a
closed-loop cost no worse than the calibrated κ's; ν = 0.3 met the count as often but let the
nominal pendulum's quiet region cover half its box (4× the periodic MPC's cost)."""

growth = _core.growth
lz = _core.lz
tightening_radii = _core.tightening_radii
tighten_box = _core.tighten_box
feasibility_eps_bound = _core.feasibility_eps_bound
cost_decrease_bound_0 = _core.cost_decrease_bound_0
cost_decrease_bound_j = _core.cost_decrease_bound_j
unicycle_state_lipschitz = _core.unicycle_state_lipschitz
Decision = _core.Decision
PaperTrigger = _core.PaperTrigger
MeasuredErrorTrigger = _core.MeasuredErrorTrigger
PeriodicTrigger = _core.PeriodicTrigger


@runtime_checkable
class Trigger(Protocol):
    """What :class:`~etmpc.EventTriggeredMPC` needs of an event rule.

    :class:`PaperTrigger`, :class:`MeasuredErrorTrigger` and :class:`PeriodicTrigger` implement
    it (the periodic one ignores its arguments: it counts steps). A rule of your own implements
    the same three methods; ``isinstance(rule, etmpc.Trigger)`` checks that they exist. If it has
    a float attribute ``bound``, the controller sets it to its ε estimate at every step when it
    learns, and its safety rule checks the measured errors against it.

    Examples
    --------
    A rule that solves whenever the measured error exceeds a fixed tolerance:

    >>> import etmpc
    >>> from types import SimpleNamespace
    >>> class Tolerance:
    ...     def __init__(self, tol):
    ...         self.tol, self.solves = tol, 0
    ...     def reset(self):
    ...         self.solves = 0
    ...     def solved(self, x_err):
    ...         self.solves += 1
    ...     def check(self, x_err, e):
    ...         first = self.solves == 0
    ...         return SimpleNamespace(solve=first or e > self.tol, rule="initial" if first else "tolerance",
    ...                                lhs=e, rhs=self.tol, j=0)
    >>> isinstance(Tolerance(0.1), etmpc.Trigger)
    True
    """

    def reset(self) -> None:
        """Forget every solve: the state of a new run (called by ``EventTriggeredMPC.reset``)."""

    def solved(self, x_err) -> None:
        """Record a solve at this step.

        Parameters
        ----------
        x_err : numpy.ndarray, shape (n,)
            x − r* at the solve.
        """

    def check(self, x_err, e: float):
        """Decide whether to solve at this step (called once per step, before any solve).

        Parameters
        ----------
        x_err : numpy.ndarray, shape (n,)
            x − r* at this step.
        e : float
            The measured prediction error ‖x − x̂(k|s)‖ of the plan in force (0 before the
            first plan).

        Returns
        -------
        Decision or object
            Anything with ``solve`` (bool), ``rule`` (str, recorded in the results), ``lhs``,
            ``rhs`` (floats, NaN where none) and ``j`` (int).
        """


def _check_pairing(mpc, trigger, constants) -> None:
    """Constants and a trigger made for this MPC: its horizon, its number of states and the
    weights that the constants' L_V, L_c, α and w were computed from."""
    if constants is not None and int(getattr(constants, "horizon", mpc.horizon)) != mpc.horizon:
        raise InvalidArgumentError(f"constants: computed for horizon {constants.horizon}, the MPC's is {mpc.horizon}")
    if constants is not None and constants.x_min is not None and len(constants.x_min) != mpc.nx:
        raise InvalidArgumentError(
            f"constants: computed for a system with {len(constants.x_min)} states, the MPC's has {mpc.nx}"
        )
    weights = getattr(constants, "weights", None) or {}
    if not isinstance(weights, dict) or not set(weights) <= {"Q", "R", "P"}:
        raise InvalidArgumentError(f"constants: weights must be a dict of 'Q', 'R' and 'P', got {weights!r}")
    for weight, given in weights.items():
        ours = np.asarray(getattr(mpc, weight), dtype=float)
        try:
            given = np.asarray(given, dtype=float)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"constants: weights[{weight!r}] is not a matrix of numbers") from None
        if given.shape != ours.shape or not np.allclose(given, ours, rtol=1e-12, atol=0.0):
            raise InvalidArgumentError(
                f"constants: computed with another {weight} than the MPC's (L_V, L_c, α and w depend on the "
                f"weights): compute them with the MPC's {weight}, or give lv=, lc=, alpha= and w="
            )
    made_for = getattr(trigger, "horizon", None)
    numeric = isinstance(made_for, (int, float, np.integer, np.floating)) and not isinstance(made_for, bool)
    if numeric and made_for != mpc.horizon:
        raise InvalidArgumentError(
            f"trigger: made for horizon {made_for} (its constants' L_Z_j and lapse), the MPC's is {mpc.horizon}"
        )


def _checked_decision(decision, first: bool):
    """A trigger's decision, held to the :class:`~etmpc.Trigger` contract (a user's rule may not)."""
    solve = getattr(decision, "solve", None)
    if not isinstance(solve, (bool, np.bool_)) or not isinstance(getattr(decision, "rule", None), str):
        raise InvalidArgumentError(
            f"trigger: check must return a decision with a bool solve and a str rule, got {decision!r}"
        )
    if first and not solve:
        raise InvalidArgumentError(
            f"trigger: its first check of a run (no plan yet) must ask for a solve (rule 'initial'), got {decision!r}"
        )
    return decision


def _check_weights(Q, R, P, n: int, m: int) -> None:
    """Q and P n × n, R m × m, each named (a wrong Q had been reported under P's name)."""
    for name, weight, size, what in (("Q", Q, n, "states"), ("R", R, m, "inputs"), ("P", P, n, "states")):
        try:
            shape = np.atleast_2d(np.asarray(weight, dtype=float)).shape
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"{name}: must be a matrix of numbers, got {weight!r}") from None
        if shape != (size, size):
            raise InvalidArgumentError(f"{name}: must be {size}×{size} (the box has {size} {what}), got shape {shape}")


def _check_reference_in_box(reference, x_min, x_max) -> None:
    """The constants are maxima over the box around r*: an r* outside it has none (the box
    distance D would be negative)."""
    r = real_vector("reference", reference)  # booleans and strings refused by name
    lo, hi = (np.asarray(v, dtype=float).reshape(-1) for v in (x_min, x_max))
    if not (r.shape == lo.shape == hi.shape):
        raise InvalidArgumentError(
            f"reference: needs {lo.size} entries, one per state of x_min and x_max, got {r.size}"
        )
    if not np.all(np.isfinite(r)):
        raise InvalidArgumentError(f"reference: must be finite, got {r.tolist()}")
    outside = np.flatnonzero((r < lo) | (r > hi))
    if outside.size:
        i = int(outside[0])
        raise InvalidArgumentError(
            f"reference: entry {i} = {r[i]:g} lies outside the box the constants are computed over "
            f"([{lo[i]:g}, {hi[i]:g}])"
        )


@dataclass(frozen=True)
class Constants:
    """The constants of the analysis, and where each came from.

    Build them with :meth:`compute` (every constant not given is computed or sampled), or
    directly. κ scales every L_Z_j: rigorous constants make the trigger rules fire at every step
    on most systems (κ·L_Z_0 ≈ 1.5·10⁵·κ on the paper's unicycle), and κ is the honest knob that
    trades solves against guarantees. Set it relative to the rules (:attr:`kappa_rel`, ν; the
    default of :meth:`compute`, :data:`DEFAULT_KAPPA_REL`), or raw (:attr:`kappa`, e.g. found with
    :func:`~etmpc.calibrate_kappa`; the default of constants built directly, κ = 1).

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> c = etmpc.Constants.compute(etmpc.Unicycle(dt=0.2), Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3),
    ...                             x_min=[-10, -10, -np.pi], x_max=[10, 10, 2 * np.pi],
    ...                             u_min=[-2, -2], u_max=[2, 2], reference=[5, 8, np.pi], horizon=20)
    >>> round(c.lf, 4), c.sources["lf"], c.lz.shape, c.radii(0.01).shape
    (1.2198, 'computed', (20,), (21,))
    >>> trigger = c.paper_trigger(sigma=0.5, bound=0.16)
    """

    lf: float
    """L_f, the Lipschitz constant of the nominal model f in x over X × U (Assumption 1)."""
    lg: float
    """L_g, the compensator's Lipschitz constant in x (0 without a compensator; Remark 1)."""
    lv: float
    """L_V, the Lipschitz constant of the terminal cost V over the state box (Assumption 3)."""
    lc: float
    """L_c, the Lipschitz constant of the running cost L over X × U (Assumption 2)."""
    alpha: float
    """α > 0 of Assumption 2: L(x, u) ≥ α‖(x − r*, u)‖^w."""
    w: float
    """w ≥ 1 of Assumption 2."""
    horizon: int
    """The MPC's horizon N."""
    kappa: float | None = 1.0
    """κ > 0, the raw scale on every L_Z_j (1: the unscaled analysis); None when the constants
    scale relative to the rules (:attr:`kappa_rel`), resolved per trigger by :meth:`kappa_for`."""
    sources: dict = field(default_factory=dict)
    """Where each constant came from: ``{"lf": "computed" | "sampled" | "given", "lg": …, "lv": …,
    "lc": …, "alpha_w": …}`` (empty when built directly)."""
    x_min: tuple | None = None
    """The lower corner of the state box the constants were computed over (None when built
    directly). :class:`~etmpc.EventTriggeredMPC`'s safety rule defaults to this box."""
    x_max: tuple | None = None
    """The upper corner of that box."""
    kappa_rel: float | None = None
    """ν > 0, the relative κ (design note 17), used where :attr:`kappa` is None: κ is set per
    trigger so that the left side of (19) for an error of the trigger's ``bound`` is ν times its
    right side at the distance D from r* to this box's boundary, κ = ν σ α D^w / (L_Z_0 · bound);
    equivalently the quiet region of ``bound`` has the radius ρ = ν^(1/w) D. ν = 1 is where that
    region fills the box and turns void. :meth:`compute` defaults to :data:`DEFAULT_KAPPA_REL`."""
    reference: tuple | None = None
    """r* the constants were computed around (None when built directly): with the box, it gives
    the distance D of :attr:`kappa_rel`."""
    weights: dict | None = None
    """The weights :meth:`compute` derived constants from, as nested tuples: ``"Q"`` and ``"R"``
    where it computed L_c or α, w, ``"P"`` where it computed L_V (None when built directly). An
    :class:`~etmpc.EventTriggeredMPC` refuses constants whose weights are not its MPC's."""

    def __post_init__(self):
        if self.kappa is None:
            nu = self.kappa_rel
            if isinstance(nu, bool) or not isinstance(nu, (int, float)) or not (math.isfinite(nu) and nu > 0):
                raise InvalidArgumentError(
                    f"kappa_rel: must be a finite number > 0 where kappa is None (a relative κ), got {nu!r}"
                )
            if nu >= 1:
                warnings.warn(
                    f"kappa_rel = {nu:g} >= 1: the quiet region of the bound (radius ν^(1/w) D) fills the box the "
                    "constants hold on and turns void, so the rules fire at nearly every step at rest, on the model's "
                    "own error; ν < 1 gives a quiet region (the default is DEFAULT_KAPPA_REL = 1e-3)",
                    EtmpcWarning,
                    stacklevel=user_stacklevel(),
                )
        elif self.kappa_rel is not None:
            raise InvalidArgumentError(
                f"kappa_rel: give a raw kappa or a relative kappa_rel, not both (kappa = {self.kappa!r}, "
                f"kappa_rel = {self.kappa_rel!r}); kappa=None selects the relative one"
            )
        for name in ("lf", "lv", "lc", "alpha", "w") + (("kappa",) if self.kappa is not None else ()):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise InvalidArgumentError(f"{name}: must be a finite number, got {v!r}")
        if self.lf <= 0:
            raise InvalidArgumentError(f"lf: must be > 0, got {self.lf}")
        if not (math.isfinite(self.lg) and self.lg >= 0):
            raise InvalidArgumentError(f"lg: must be finite and >= 0, got {self.lg}")
        if self.kappa is not None and self.kappa <= 0:
            raise InvalidArgumentError(f"kappa: must be > 0, got {self.kappa}")
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise InvalidArgumentError(f"horizon: must be an integer >= 1, got {self.horizon}")
        lz(self.lfhat, self.lv, self.lc, int(self.horizon))  # validates lv, lc

    @property
    def lfhat(self) -> float:
        """L_f̂ = L_f + L_g (Remark 1)."""
        return self.lf + self.lg

    @property
    def lz(self) -> np.ndarray:
        """κ · L_Z_j of (17) for j = 0 … N−1, with L_f̂ and the raw :attr:`kappa`.

        For constants with a relative κ (:attr:`kappa` None) the κ depends on the trigger's σ and
        bound: this is then the unscaled L_Z_j (κ = 1, as before relative κ existed), and
        :meth:`lz_for` gives a trigger's; :meth:`paper_trigger` and
        :meth:`measured_error_trigger` use that.
        """
        return (1.0 if self.kappa is None else self.kappa) * self.lz_unscaled

    @property
    def lz_unscaled(self) -> np.ndarray:
        """L_Z_j of (17) for j = 0 … N−1 without κ."""
        return lz(self.lfhat, self.lv, self.lc, int(self.horizon))

    @property
    def box_distance(self) -> float:
        """D: the distance from r* to the boundary of the box the constants hold on,
        min over the coordinates of min(r*_i − x_min_i, x_max_i − r*_i) (the state units).

        The radius beyond which a quiet region makes no promise (the controller's
        ``quiet_limit`` for its default safety box), and the scale of :attr:`kappa_rel`.

        Raises
        ------
        InvalidArgumentError
            Constants built without a box or a reference (:meth:`compute` records both).
        """
        if self.x_min is None or self.x_max is None or self.reference is None:
            raise InvalidArgumentError(
                "kappa_rel: a relative κ needs the box and the reference the constants were computed around "
                "(Constants.compute records them; give x_min=, x_max=, reference= when building them directly)"
            )
        r, lo, hi = (np.asarray(v, dtype=float) for v in (self.reference, self.x_min, self.x_max))
        return float(np.min(np.minimum(r - lo, hi - r)))

    def kappa_unit(self, sigma: float, bound: float) -> float:
        """The κ of ν = 1: σ α D^w / (L_Z_0 · bound), with which the left side of (19) for an
        error of size ``bound`` equals its right side at the distance D (:attr:`box_distance`),
        i.e. the quiet region of ``bound`` just fills the box.

        Parameters
        ----------
        sigma : float
            σ ∈ (0, 1) of the trigger.
        bound : float
            The trigger's disturbance bound (> 0): γ, also for a learned trigger (whose bound the
            controller then replaces by ε, shrinking its quiet region).

        Returns
        -------
        float
        """
        for name, v, ok in (("sigma", sigma, 0 < sigma < 1), ("bound", bound, bound > 0)):
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float, np.integer, np.floating))
                or not (math.isfinite(v) and ok)
            ):
                raise InvalidArgumentError(
                    f"{name}: a relative κ needs {'σ in (0, 1)' if name == 'sigma' else 'a finite bound > 0'} "
                    f"(κ = ν σ α D^w / (L_Z_0 · bound)), got {v!r}"
                )
        D = self.box_distance
        if not (math.isfinite(D) and D > 0):
            raise InvalidArgumentError(
                f"kappa_rel: the reference must lie inside the constants' box (distance D = {D:g} to its boundary)"
            )
        return float(sigma * self.alpha * D**self.w / (self.lz_unscaled[0] * bound))

    def kappa_for(self, sigma: float, bound: float) -> float:
        """The raw κ a trigger with this σ and bound uses: :attr:`kappa`, or, relative,
        ν · :meth:`kappa_unit` (``sigma``, ``bound``).

        Examples
        --------
        >>> import numpy as np, etmpc
        >>> c = etmpc.Constants.compute(etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1]),
        ...                             Q=np.eye(2), R=[[0.1]], P=np.eye(2), x_min=[-2, -2], x_max=[2, 2],
        ...                             u_min=[-1], u_max=[1], reference=[0, 0], horizon=10, kappa_rel=0.25)
        >>> k = c.kappa_for(0.5, 0.01)
        >>> trig = c.paper_trigger(sigma=0.5, bound=0.01)
        >>> round(trig.quiet_radius / c.box_distance, 12)   # ρ(bound) = ν^(1/w) D
        0.5
        """
        if self.kappa is not None:
            return float(self.kappa)
        assert self.kappa_rel is not None  # __post_init__: a relative κ has its ν
        return float(self.kappa_rel * self.kappa_unit(sigma, bound))

    def lz_for(self, sigma: float, bound: float) -> np.ndarray:
        """κ · L_Z_j with the κ of :meth:`kappa_for` (``sigma``, ``bound``)."""
        return self.kappa_for(sigma, bound) * self.lz_unscaled

    def resolve(self, sigma: float, bound: float) -> Constants:
        """These constants with the raw κ a trigger of this σ and bound uses (itself if raw);
        ``sources["kappa"]`` records the ν it came from."""
        if self.kappa is not None:
            return self
        kappa = self.kappa_for(sigma, bound)
        how = f"relative: kappa_rel = {self.kappa_rel:g}, sigma = {sigma:g}, bound = {bound:g}"
        sources = {**self.sources, "kappa": how}
        return replace(self, kappa=kappa, kappa_rel=None, sources=sources)

    def lz_at(self, j: int) -> float:
        """κ · L_Z_j for one j ∈ 0 … N−1.

        Parameters
        ----------
        j : int
            The index.

        Returns
        -------
        float
            ``lz[j]``.
        """
        if not (0 <= j < self.horizon):
            raise InvalidArgumentError(f"j: must lie in 0 … {self.horizon - 1}, got {j}")
        return float(self.lz[j])

    def radii(self, eps: float) -> np.ndarray:
        """The tightening radii of (12), ε (L_f̂ʲ − 1)/(L_f̂ − 1) for j = 0 … N.

        Radius j bounds the error of the j-step prediction x̂(k+j|k) (Lemma 1 with L_f̂).

        Parameters
        ----------
        eps : float
            ε ≥ 0, the bound on the one-step prediction error (state units).

        Returns
        -------
        numpy.ndarray, shape (N+1,)
            The radii (state units); pass them as ``MPC.solve(tightening=...)``.
        """
        return tightening_radii(self.lfhat, float(eps), int(self.horizon))

    def tightened_box(self, j: int, eps: float, x_min, x_max):
        """The tightened state box X_j = X ∼ B_j(ε) of (12) for the prediction step j.

        Parameters
        ----------
        j : int
            The prediction step, 0 … N.
        eps : float
            ε ≥ 0.
        x_min, x_max : array_like, shape (n,)
            The box X.

        Returns
        -------
        tuple of (list of float, list of float)
            The box shrunk by radius j on every side.

        Raises
        ------
        InvalidArgumentError
            j outside 0 … N, or the tightened box is empty.
        """
        if not (0 <= j <= self.horizon):
            raise InvalidArgumentError(f"j: must lie in 0 … {self.horizon}, got {j}")
        return tighten_box(float_list("x_min", x_min), float_list("x_max", x_max), float(self.radii(eps)[j]), int(j))

    def feasibility_eps_bound(self, alpha_phi: float, alpha_v: float) -> float:
        """Lemma 3 (14) with these constants: the largest ε that keeps the problem feasible.

        Parameters
        ----------
        alpha_phi : float
            α_Φ, the level of Φ = {V ≤ α_Φ} (> ``alpha_v``).
        alpha_v : float
            α_v, the level of the terminal set X_f = {V ≤ α_v}.

        Returns
        -------
        float
            (α_Φ − α_v) / (L_V L_f̂^(N−1)).
        """
        return feasibility_eps_bound(alpha_phi, alpha_v, self.lv, self.lfhat, int(self.horizon))

    def paper_trigger(self, sigma: float, bound: float, quiet: bool = True) -> PaperTrigger:
        """The paper's rule (19)–(21) with these constants.

        Parameters
        ----------
        sigma : float
            σ ∈ (0, 1).
        bound : float
            The disturbance bound: ε for a learned model, γ for the nominal one (state units).
        quiet : bool, default True
            No solve within the quiet region ‖x − r*‖ ≤ ρ(bound) around r* (rule "quiet",
            see :class:`~etmpc.PaperTrigger`); False gives the rules exactly as written.

        Returns
        -------
        PaperTrigger
            With ``lz`` = κ·L_Z_j (κ of :meth:`kappa_for`: the raw one, or ν σ α D^w/(L_Z_0 bound)
            for a relative one), ``lfhat`` = L_f̂ and this α and w.
        """
        return PaperTrigger(list(self.lz_for(sigma, bound)), self.lfhat, self.alpha, self.w, sigma, bound, quiet)

    def measured_error_trigger(self, sigma: float, bound: float = 0.0, quiet: bool = True) -> MeasuredErrorTrigger:
        """The measured-error rule (Eqtami et al.) with these constants.

        Parameters
        ----------
        sigma : float
            σ ∈ (0, 1).
        bound : float, default 0
            A disturbance bound: for the quiet region (0: none), reporting and the safety rule; a
            relative κ needs one > 0 (its error scale).
        quiet : bool, default True
            No solve within the quiet region of ``bound`` (see :class:`~etmpc.PaperTrigger`).

        Returns
        -------
        MeasuredErrorTrigger
        """
        lz_j = list(self.lz_for(sigma, bound))
        return MeasuredErrorTrigger(lz_j, self.lfhat, self.alpha, self.w, sigma, bound, quiet)

    def with_kappa(self, kappa: float) -> Constants:
        """The same constants with another raw κ (checked like the constructor's); a relative
        :attr:`kappa_rel` is dropped.

        Examples
        --------
        >>> c = Constants(lf=1.2, lg=0.1, lv=10.0, lc=20.0, alpha=0.5, w=2.0, horizon=5)
        >>> c.with_kappa(1e-3).kappa, c.kappa
        (0.001, 1.0)
        """
        return replace(self, kappa=kappa, kappa_rel=None)

    def with_kappa_rel(self, kappa_rel: float) -> Constants:
        """The same constants with a relative κ ν (:attr:`kappa_rel`; checked like the
        constructor's): each trigger made from them resolves κ = ν σ α D^w/(L_Z_0 · bound)."""
        return replace(self, kappa=None, kappa_rel=kappa_rel)

    def to_dict(self) -> dict:
        """The constants as a JSON-ready dict, with ``lfhat``, ``lz`` and ``lz_unscaled`` (lists)
        added."""
        d = asdict(self)
        d.update(lfhat=self.lfhat, lz=self.lz.tolist(), lz_unscaled=self.lz_unscaled.tolist())
        return d

    @classmethod
    def compute(
        cls,
        system,
        *,
        Q,
        R,
        P,
        x_min,
        x_max,
        u_min,
        u_max,
        reference,
        horizon: int,
        compensator=None,
        kappa: float | None = None,
        kappa_rel: float | None = None,
        lf: float | None = None,
        lg: float | str | None = None,
        lg_samples=None,
        lv: float | None = None,
        lc: float | None = None,
        alpha: float | None = None,
        w: float | None = None,
        samples: int = 2000,
        safety: float = 1.0,
        seed: int = 0,
    ) -> Constants:
        """Computes every constant not given, and records how (``sources``).

        * L_f: the system's own ``state_lipschitz(u_min, u_max)`` where it has one (exact for
          :class:`~etmpc.Unicycle`, over |v| ≤ max(|u_min[0]|, |u_max[0]|)), else
          :func:`sampled_state_lipschitz` over the box.
        * L_g: the compensator's ``lipschitz_bound()`` (0 without one; valid everywhere, loose),
          or with ``lg="sampled"`` :func:`sampled_lipschitz` over ``lg_samples`` (z = (x, u)
          rows, e.g. the training data; an estimate, tight).
        * L_V (:func:`quadratic_lipschitz` of P) and L_c (:func:`running_cost_lipschitz`) over
          the boxes, which must be finite; α, w from Q and R (:func:`cost_alpha_w`). L_c is of
          the paper's ‖x − r*‖²_Q + ‖u‖²_R, centred on u = 0 and not on a controller's
          ``u_ref``; for one centred on u_ref give ``lc=running_cost_lipschitz(Q, R, x_min,
          x_max, u_min - u_ref, u_max - u_ref, reference)`` (where 0 lies nearer the input
          box's vertices than u_ref, as for u ∈ [0, 10] and u_ref = 3, the default is the
          larger, safe value).

        Parameters
        ----------
        system : object
            The nominal model f (:class:`~etmpc.Unicycle`, :class:`~etmpc.LinearSystem`,
            :class:`~etmpc.CasadiSystem` or any object with ``jacobians``).
        Q, R, P : array_like
            The MPC's weights, (n, n), (m, m), (n, n).
        x_min, x_max : array_like, shape (n,)
            The state box the constants hold over (finite: give the region you expect the
            closed loop to stay in; a wrapping angle needs a bounded range).
        u_min, u_max : array_like, shape (m,)
            The input box.
        reference : array_like, shape (n,)
            r*.
        horizon : int
            N.
        compensator : LSSVR or OnlineLSSVR, optional
            The fitted compensator g, for L_g.
        kappa : float, optional
            A raw scale κ on the L_Z_j (1: the unscaled analysis, the default before 0.1.0's
            relative κ).
        kappa_rel : float, optional
            A relative κ ν (:attr:`kappa_rel`, design note 17); without ``kappa`` and
            ``kappa_rel``, :data:`DEFAULT_KAPPA_REL`. Give one of the two, not both.
        lf, lv, lc, alpha, w : float, optional
            Given values (recorded as "given").
        lg : float or "sampled", optional
            A given L_g, or "sampled" for :func:`sampled_lipschitz` over ``lg_samples``.
        lg_samples : array_like of shape (l, n + m), optional
            The samples for ``lg="sampled"``.
        samples : int, default 2000
            Uniform samples of X × U for a sampled L_f (:func:`sampled_state_lipschitz`: used
            only where the system has no ``state_lipschitz`` and ``lf`` is not given).
        safety : float ≥ 1, default 1
            The factor on the largest sampled ‖∂f/∂x‖₂ (a sampled maximum underestimates the
            true one; 1.1 adds 10 %). Only for a sampled L_f; not for ``lg="sampled"``.
        seed : int, default 0
            The sampling seed of a sampled L_f (the constants are reproducible).

        Returns
        -------
        Constants

        Raises
        ------
        InvalidArgumentError
            An infinite box where a constant needs a finite one, Q or R not positive definite,
            or ``lg="sampled"`` without ``compensator`` and ``lg_samples``.
        """
        sources = {}
        if kappa is not None and kappa_rel is not None:
            raise InvalidArgumentError(
                "kappa_rel: give a raw kappa or a relative kappa_rel, not both "
                f"(kappa = {kappa!r}, kappa_rel = {kappa_rel!r})"
            )
        if kappa is None:
            kappa_rel = DEFAULT_KAPPA_REL if kappa_rel is None else kappa_rel
        _check_reference_in_box(reference, x_min, x_max)
        check_count("horizon", horizon)
        _check_weights(Q, R, P, len(float_list("x_min", x_min)), len(float_list("u_min", u_min)))
        if lf is None:
            if callable(getattr(system, "state_lipschitz", None)):  # the system knows its own L_f
                lf = float(system.state_lipschitz(float_list("u_min", u_min), float_list("u_max", u_max)))
                sources["lf"] = "computed"
            else:
                lf = sampled_state_lipschitz(system, x_min, x_max, u_min, u_max, samples, safety, seed)
                sources["lf"] = "sampled"
        else:
            sources["lf"] = "given"
        if lg == "sampled":
            if compensator is None or lg_samples is None:
                raise InvalidArgumentError("lg: 'sampled' needs compensator= and lg_samples= (z = (x, u) rows)")
            lg = sampled_lipschitz(compensator, lg_samples, n_states=len(np.atleast_1d(reference)))
            sources["lg"] = "sampled"
        elif isinstance(lg, str):
            raise InvalidArgumentError(f"lg: must be a number, None or 'sampled', got {lg!r}")
        elif lg is None:
            lg = 0.0 if compensator is None else float(compensator.lipschitz_bound())
            sources["lg"] = "computed"
        else:
            sources["lg"] = "given"
        if lv is None:
            lv = quadratic_lipschitz(P, x_min, x_max, reference)
            sources["lv"] = "computed"
        else:
            sources["lv"] = "given"
        if lc is None:
            lc = running_cost_lipschitz(Q, R, x_min, x_max, u_min, u_max, reference)
            sources["lc"] = "computed"
        else:
            sources["lc"] = "given"
        if alpha is None or w is None:
            try:
                a, ww = cost_alpha_w(Q, R)
            except InvalidArgumentError as exc:
                raise InvalidArgumentError(
                    f"{exc} — give alpha= and w= for a semidefinite Q"
                    " (Assumption 2: L(x, u) ≥ α‖(x − r*, u)‖^w on the box)"
                ) from None
            alpha = a if alpha is None else alpha
            w = ww if w is None else w
            sources["alpha_w"] = "computed"
        else:
            sources["alpha_w"] = "given"
        return cls(
            lf=float(lf),
            lg=float(lg),
            lv=float(lv),
            lc=float(lc),
            alpha=float(alpha),
            w=float(w),
            horizon=int(horizon),
            kappa=None if kappa is None else _number("kappa", kappa),
            kappa_rel=None if kappa_rel is None else _number("kappa_rel", kappa_rel),
            sources=sources,
            x_min=tuple(float_list("x_min", x_min)),
            x_max=tuple(float_list("x_max", x_max)),
            reference=tuple(float_list("reference", reference)),
            weights=_used_weights(sources, Q, R, P),
        )


def _used_weights(sources: dict, Q, R, P) -> dict:
    """The weights that computed constants depend on (L_c, α and w on Q and R; L_V on P)."""
    used: dict = {}
    if "computed" in (sources.get("lc"), sources.get("alpha_w")):
        used.update(Q=Q, R=R)
    if sources.get("lv") == "computed":
        used["P"] = P
    return {k: tuple(map(tuple, np.atleast_2d(np.asarray(v, dtype=float)))) for k, v in used.items()}


def _number(name, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InvalidArgumentError(f"{name}: must be a finite number > 0, got {v!r}")
    return float(v)
