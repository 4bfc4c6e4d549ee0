"""The controller's safety rule and its run-time checks of the analysis' assumptions.

:class:`SafetyRule` forces a solve where the paper's rules cannot see trouble: the state left the
box the constants hold on, a one-step error of the prediction model passed the bound the rules
assume, or the prediction error passed its threshold (by default the error that could carry the
next state out of the box, and away from r* what the measured one-step errors since the solve
explain).
:class:`AssumptionChecks` warns once per run (:class:`~etmpc.errors.AssumptionWarning`) where an
assumption of the analysis fails, whether or not the rule acts on it. Design note 18 gives the
reasons; :class:`~etmpc.EventTriggeredMPC` owns one of each.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from ._warn import user_stacklevel
from .errors import AssumptionWarning, EtmpcWarning, InvalidArgumentError

__all__ = ["SafetyDecision", "SafetyRule", "AssumptionChecks"]

VOID_MARGIN_SOLVES = 10
"""Safety solves in one run with "margin" allowing no error before the rule warns that it solves
at every step there: one or two happen where a plan passes close to a face on its way, ten mean
the state stays within the bound of the face (e.g. a nominal model settled at an offset)."""

SAFETY_STREAK = 20
"""Safety solves at consecutive steps after which the rule warns once per run that the controller
is a periodic MPC there: a transient on an unstable plant is renewed for a few steps, twenty in a
row mean its threshold is below what the model's errors reach at every step."""

SAFETY_THRESHOLDS = ("auto", "margin", "measured", "radii", "linear")
"""The ``safety_threshold`` names; "auto" resolves to "margin" where the controller has constants
(it needs their L_f̂), else to "measured"."""


@dataclass(frozen=True)
class SafetyDecision:
    """A decision record with the fields of a :class:`~etmpc.bounds.Decision`, for triggers
    written in Python. The safety rule itself (``src/bounds/safety.rs``) returns a
    :class:`~etmpc.bounds.Decision` with rule "left_box" or "bound_exceeded"."""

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


@dataclass(frozen=True)
class SafetyRule:
    """The safety rule of a controller: on or off, its box, and its error threshold (resolved).

    Build it with :meth:`from_options`, which checks the controller's arguments and names them.
    """

    on: bool
    box: tuple[np.ndarray, np.ndarray]
    threshold: str
    constants: Any = None
    horizon: int = 0
    core: Any = field(default=None, compare=False)
    """The rule itself (``etmpc._core.SafetyRule``, in the Rust core), built from the
    fields above; this class checks the controller's options and reads the run's state for it."""

    def __post_init__(self):
        from .bounds import DEFAULT_KAPPA_REL

        # the amplification ball's ν^(1/w) of the constants (DEFAULT_KAPPA_REL for a raw κ)
        nu = getattr(self.constants, "kappa_rel", None) or DEFAULT_KAPPA_REL
        w = float(getattr(self.constants, "w", 2.0))
        lfhat = float(self.constants.lfhat) if self.constants is not None else 1.0
        lo, hi = self.box
        core = _core.SafetyRule(lo, hi, self.threshold, lfhat, int(self.horizon), nu ** (1.0 / w))
        object.__setattr__(self, "core", core)

    @classmethod
    def from_options(cls, safety, safety_box, safety_threshold, mpc, constants) -> SafetyRule:
        """The rule of ``EventTriggeredMPC(safety=, safety_box=, safety_threshold=)``; the box
        defaults to the one the constants were computed over, else the MPC's state box."""
        if safety_box is None:
            box = (getattr(constants, "x_min", None), getattr(constants, "x_max", None))
            safety_box = box if all(b is not None for b in box) else (mpc.x_min, mpc.x_max)
        lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in safety_box)
        if lo.shape != (mpc.nx,) or hi.shape != (mpc.nx,) or np.any(np.isnan(lo) | np.isnan(hi)) or np.any(lo > hi):
            raise InvalidArgumentError(
                f"safety_box: must be (x_min, x_max) with {mpc.nx} entries each and x_min <= x_max"
            )
        if not isinstance(safety_threshold, str) or safety_threshold not in SAFETY_THRESHOLDS:
            raise InvalidArgumentError(
                f"safety_threshold: must be 'auto', 'margin', 'measured', 'radii' or 'linear', got {safety_threshold!r}"
            )
        if safety_threshold in ("radii", "margin") and constants is None:
            raise InvalidArgumentError(f"safety_threshold: {safety_threshold!r} needs constants")
        if safety_threshold == "auto":
            safety_threshold = "measured" if constants is None else "margin"
        rule = cls(
            on=bool(safety),
            box=(lo, hi),
            threshold=safety_threshold,
            constants=constants,
            horizon=int(mpc.horizon),
        )
        rule._warn_if_radii_stop_firing()
        return rule

    def _warn_if_radii_stop_firing(self) -> None:
        """Radius j of (12) grows like L_f̂ʲ: where it passes 1000·ε the error check is void."""
        if not (self.on and self.threshold == "radii"):
            return
        growth = self.constants.radii(1.0)
        if growth[-1] > 1e3 * self.horizon:
            j = int(np.argmax(growth > 1e3))
            warnings.warn(
                f"safety_threshold: radius j of (12) is {growth[-1]:.3g}·ε at j = N "
                f"(L_f̂ = {self.constants.lfhat:.4g}); "
                f"from j = {j} on it allows a prediction error over 1000·ε and the safety rule's error check "
                "cannot fire there; safety_threshold='linear' checks it against j·ε",
                RuntimeWarning,
                stacklevel=user_stacklevel(),
            )

    def encloses(self, lo, hi) -> bool:
        """Whether the rule's box lies within (lo, hi): then a state outside the latter is outside
        the former too, and ``left_box`` fires."""
        return bool(np.all(self.box[0] >= lo - 1e-12) and np.all(self.box[1] <= hi + 1e-12))

    def distance_inside(self, reference) -> float:
        """The distance from ``reference`` to the box's boundary (the triggers' ``quiet_limit``)."""
        return self.core.distance_inside(np.asarray(reference, dtype=float))

    def void_margin(self, reference, bound: float) -> str | None:
        """Why the "margin" threshold allows no prediction error at r*, or None: (m − b)/L_f̂ is 0
        wherever the next state's distance m to the box is at most the bound b, and near r* m is
        about the distance D from r* to the box's nearest face. With b ≥ D the rule solves at
        every step outside the quiet region, a periodic MPC there, and says nothing else."""
        if not (self.on and self.threshold == "margin" and math.isfinite(bound) and bound > 0):
            return None
        distance = self.distance_inside(reference)
        if bound < distance:
            return None
        return (
            f"safety_threshold='margin': the bound in force {bound:.4g} is at least the distance {distance:.4g} "
            "from r* to the safety box's nearest face, so the margin (m − bound)/L_f̂ allows no prediction error "
            "near r* and the safety rule solves at every step outside the quiet region (a periodic MPC there). "
            "The bound counts along every state's axis, the distance along the narrowest: pass a smaller bound "
            "(a learner's ε), a wider safety_box, or write the model in states scaled to the box (each divided by "
            "its half-width) so that both are measured alike; safety_threshold='measured' checks the drift from "
            "the plan instead of the box's margin (a plant may sag far on a stale plan under it: check the run)"
        )

    def check(self, run, x, e: float, quiet: bool, bound):
        """A forced solve (a :class:`~etmpc.bounds.Decision` with rule "left_box" or "bound_exceeded"),
        or None: the state outside the box, then (with a plan in force and outside the quiet
        region) the one-step error above the bound assumed, then the prediction error e above
        :meth:`allowed_error` (``src/bounds/safety.rs`` decides)."""
        if not self.on:
            return None
        planned = run.prediction(run.since + 1) if run.plan is not None else None
        decision = self.core.check(
            x, run.reference, e, run.since, planned, run.model_error, run.assumed_bound, run.error_sum,
            math.nan if bound is None else float(bound), quiet,
        )  # fmt: skip
        if decision is not None and decision.rule == "bound_exceeded" and decision.rhs == 0.0:
            self._count_void_margin(run, planned, bound)
        self._count_streak(run, decision)
        return decision

    def _count_streak(self, run, decision) -> None:
        """Counts the safety solves at consecutive steps, and warns once per run at the
        SAFETY_STREAK-th that the controller is a periodic MPC there (unless the void margin has
        said so): a new user's CSTR (L_f̂ = 1300 over a box 0.3 from r*) allowed 2·10⁻⁴ against
        errors of 10⁻², and solved at every step of a 3200-step run without a word."""
        forced = decision is not None and decision.rule == "bound_exceeded"
        run.safety_streak = run.safety_streak + 1 if forced and run.since == 1 else int(forced)
        if run.safety_streak != SAFETY_STREAK or run.void_margin_solves >= VOID_MARGIN_SOLVES:
            return
        lfhat = getattr(self.constants, "lfhat", None)
        if decision.lhs == run.model_error and decision.rhs == run.assumed_bound:
            why = (
                f"the model's one-step error ({decision.lhs:.3g}) passes the bound the rules assume "
                f"({decision.rhs:.3g}, γ or ε), so the controller is a periodic MPC while that lasts, whatever κ. "
                "Give the trigger a bound the plant meets (γ = the largest ‖d‖ of your data) or a learner"
            )
        else:
            slope = (
                f"; the margin (m − bound)/L_f̂ is small with L_f̂ = {float(lfhat):.4g} (∂f̂/∂x over the constants' box)"
                if self.threshold == "margin" and lfhat is not None
                else ""
            )
            why = (
                f"the prediction error ({decision.lhs:.3g}) passes the {decision.rhs:.3g} it allows{slope}, so the "
                "controller is a periodic MPC while that lasts, whatever κ. States scaled to the box (each divided "
                "by its half-width) or a smaller box where f's slope is steep make L_f̂ and the margin honest; "
                "safety=False or safety_threshold='measured' stop these solves, but neither guards the box "
                "(check the run)"
            )
        warnings.warn(
            f"safety_threshold={self.threshold!r}: the safety rule has forced a solve at each of the last "
            f"{SAFETY_STREAK} steps (the latest at step {len(run.states) - 1}): {why}",
            EtmpcWarning,
            stacklevel=user_stacklevel(),
        )

    def _count_void_margin(self, run, planned, bound) -> None:
        """Counts a solve forced because "margin" allowed no error, and warns once per run at the
        VOID_MARGIN_SOLVES-th, naming the face the plan's next state is within the bound of."""
        if self.threshold != "margin" or planned is None or bound is None:
            return
        run.void_margin_solves += 1
        if run.void_margin_solves != VOID_MARGIN_SOLVES:
            return
        lo, hi = self.box
        gaps = np.concatenate([planned - lo, hi - planned])
        face = int(np.argmin(gaps))
        i, side = face % len(lo), ("x_min" if face < len(lo) else "x_max")
        warnings.warn(
            f"safety_threshold='margin': the safety rule has now solved {VOID_MARGIN_SOLVES} times because the "
            f"plan's next state lies within the bound in force ({float(bound):.4g}) of the safety box's face "
            f"x[{i}] = {side}[{i}] = {(lo if side == 'x_min' else hi)[i]:.4g} (distance {gaps[face]:.4g}, at step "
            f"{len(run.states) - 1}), where (m − bound)/L_f̂ allows no prediction error: it solves at every step while "
            "the state stays there, whatever κ, and a re-solve does not move it away if it is where the MPC "
            "settles (e.g. a nominal model's offset). Pass a smaller bound (a learner's ε) or a wider safety_box; "
            "safety_threshold='measured' stops these solves too, but it checks the drift from the plan, not the "
            "box: a plant may sag far on a stale plan under it (check the run)",
            EtmpcWarning,
            stacklevel=user_stacklevel(),
        )

    def allowed_error(self, run, bound) -> float:
        """The prediction error the rule allows j = run.since steps after a solve: by "margin",
        the smaller of the error that could carry the next state out of the box and, outside a
        ball around r*, the "measured" one (below); by "measured", the one-step errors measured
        since the solve, summed; by "radii", radius j of (12) with the bound in force; by
        "linear", j × the bound. NaN where the rule is off or the trigger has no bound (a
        periodic one makes no claim about the error), and for radii and linear where the bound
        is 0.

        "margin" (the default with constants) is Lemma 1 for one step: with x̂⁺ the plan's next
        state, ‖x⁺ − x̂⁺‖ ≤ L_f̂ e + b (b the one-step bound in force, ε or γ), so x⁺ stays in the
        box while L_f̂ e + b is at most x̂⁺'s distance m to the box's boundary; the rule allows
        e ≤ (m − b)/L_f̂ (0 where m < b). Where ‖x − r*‖ > :meth:`amplification_radius`, it also
        allows no more than "measured" does: a plan that an unstable plant amplifies away from is
        renewed early on the way to r*, where that costs. Inside that ball (at rest) the
        amplified errors are small against the box and only the one-step margin applies."""
        if not self.on or bound is None:
            return math.nan
        x, planned = run.states[-1], run.prediction(run.since + 1)
        return self.core.allowed_error(x, run.reference, run.since, planned, run.error_sum, float(bound))

    def amplification_radius(self, reference) -> float:
        """The ball around r* inside which "margin" leaves out the "measured" check:
        ν^(1/w)·D, the quiet region of the nominal bound γ (design note 17), with D the distance
        from r* to the box and ν the constants' ``kappa_rel`` (DEFAULT_KAPPA_REL for a raw κ).
        A state inside it is at rest by the nominal rules' own scale, where the quiet region of ε
        (smaller) does not reach and re-planning on errors of ε's size amplified along the plan
        buys nothing; the box margin still applies there."""
        return self.core.amplification_radius(np.asarray(reference, dtype=float))


class AssumptionChecks:
    """Warns once per run where an assumption of the analysis fails, and records the step in
    ``run.violations``: the box the constants were computed over (``"box"``), the one-step error
    bound (``"bound"``), Theorem 1's cost decrease (``"decrease"``) and the constants' reference
    (``"reference"``: a run towards another one).

    Parameters
    ----------
    constants : Constants or None
        Their box is the one checked (no box check without them).
    trigger
        A trigger with a ``bound`` makes claims (a periodic one makes none: no box check).
    safety : SafetyRule
        What the warnings say the safety rule does about a failure.
    """

    def __init__(self, constants, trigger, safety: SafetyRule):
        box = (getattr(constants, "x_min", None), getattr(constants, "x_max", None))
        self.box = (
            tuple(np.asarray(b, dtype=float) for b in box)
            if all(b is not None for b in box) and hasattr(trigger, "bound")
            else None
        )
        self.safety = safety
        reference = getattr(constants, "reference", None)
        self.reference = None if reference is None or self.box is None else np.asarray(reference, dtype=float)

    def check_reference(self, run) -> None:
        """L_V, L_c and the box's distance to r* hold around the reference the constants were
        computed for: warn when a run tracks another one (recorded as ``"reference"``)."""
        if self.reference is None or np.allclose(run.reference, self.reference, rtol=1e-12, atol=1e-12):
            return
        run.violations["reference"] = 0
        warnings.warn(
            f"assumption failed at step 0: the constants were computed around r* = {self.reference.tolist()}, this run "
            f"tracks {run.reference.tolist()}; L_V, L_c, the quiet region and the rules (19)–(21) hold around the "
            "former: compute them for this reference (Constants.compute(..., reference=...))",
            AssumptionWarning,
            stacklevel=user_stacklevel(),
        )

    def check_box(self, run, x) -> None:
        """Assumptions 1–3 hold on the constants' box: warn when the state leaves it (the
        constants, the quiet region and the rules say nothing there)."""
        if self.box is None or "box" in run.violations:
            return
        lo, hi = self.box
        outside = np.concatenate([lo - x, x - hi])
        if not np.any(outside > 0):
            return
        k = len(run.states) - 1
        run.violations["box"] = k
        i = int(np.argmax(outside)) % len(x)
        # four digits, unless they would print a value just outside as a bound (6 outside [-6, 6])
        digits = 4 if f"{x[i]:.4g}" not in (f"{lo[i]:.4g}", f"{hi[i]:.4g}") else 10
        value, low, high = (f"{v:.{digits}g}" for v in (x[i], lo[i], hi[i]))
        warnings.warn(
            f"assumption failed at step {k}: the state is outside the box the constants were computed over (x[{i}] = "
            f"{value} outside [{low}, {high}], by {float(np.max(outside)):.3g}); L_f, L_V, L_c and so "
            "the rules (19)–(21) and the quiet "
            "region hold only inside it"
            + (
                " (the safety rule solves while the state is outside: rule 'left_box')"
                if self.safety.on and self.safety.encloses(lo, hi)
                else "; the safety box is not that box, or the safety rule is off, so nothing forces a solve there"
            ),
            AssumptionWarning,
            stacklevel=user_stacklevel(),
        )

    def check_bound(self, run, model_error: float, learned: bool, source: str | None = None) -> None:
        """Lemma 1 and the rules assume ‖x⁺ − f̂(x, u)‖ ≤ the bound in force (γ, or ε with a
        learner): warn when a measured one-step error passes it (by a relative margin: an error
        exactly at γ is not a failure, and its rounding is not either). ``source`` says where a
        learned ε came from before any error was measured (the first transition)."""
        if not model_error > run.assumed_bound * (1 + 1e-9) > 0 or "bound" in run.violations:
            return
        k = len(run.states) - 1  # the step whose transition this is
        run.violations["bound"] = k
        if not learned:
            which = "γ, the nominal model's disturbance bound (6) ‖d‖ ≤ γ"
        elif source:
            which = f"ε, the learned model's bound (3) ‖d − g‖ ≤ ε, before any error was measured: {source}"
        else:
            which = "ε, the learned model's bound (3) ‖d − g‖ ≤ ε, estimated from the errors measured so far"
        warnings.warn(
            f"assumption failed at step {k}: the plant's one-step error ‖x⁺ − f̂(x, u)‖ = {model_error:.4g} exceeds "
            f"{run.assumed_bound:.4g} = {which}; Lemma 1 and the rules (19)–(21) assume it does not, so the "
            "trigger guarantees nothing while it does"
            + (
                " (the safety rule solves: rule 'bound_exceeded')"
                if self.safety.on
                else "; the safety rule is off (safety=False), so nothing forces a solve"
            ),
            AssumptionWarning,
            stacklevel=user_stacklevel(),
        )

    def check_decrease(self, run, trigger, x_err, e: float, decision) -> None:
        """Theorem 1 while the rules hold: ΔJ_j ≤ −(1 − σ) α Σᵢ‖x_(s+i) − r*‖^w since the solve at
        s, and J ≥ 0, so (1 − σ) α Σᵢ‖x_(s+i) − r*‖^w ≤ J*(x_s), the plan's cost. Measured here;
        warn where it fails: the constants scaled by κ let through errors that cost more than they
        say (a stale plan the rules cannot see). Quiet steps are left out, as the analysis
        promises only the neighbourhood there."""
        try:
            sigma, alpha, w = float(trigger.sigma), float(trigger.alpha), float(trigger.w)
        except (AttributeError, TypeError, ValueError):  # a rule without Theorem 1's constants
            return
        step = alpha * float(np.linalg.norm(x_err)) ** w
        if decision.solve:
            run.since_solve_states, run.decrease_sum = 1, step
            return
        if decision.rule == "quiet":
            return
        run.decrease_sum += step
        run.since_solve_states += 1
        promised, budget = (1.0 - sigma) * run.decrease_sum, float(getattr(run.plan, "cost", math.nan))
        if not promised > budget >= 0 or "decrease" in run.violations:
            return
        k = len(run.states) - 1
        run.violations["decrease"] = k
        bound = float(getattr(trigger, "bound", math.nan))
        warnings.warn(
            f"assumption failed at step {k}: the rules held at every step since the solve at step "
            f"{k - run.since_solve_states + 1}, but (1 − σ)·α·Σ‖x − r*‖^w = {promised:.4g} over those steps "
            f"exceeds the plan's cost J* = {budget:.4g}, which Theorem 1 (ΔJ_j ≤ −(1 − σ)α Σ‖x‖^w while the rules "
            f"hold, J ≥ 0) bounds it by: the plan went stale (‖x − r*‖ = {np.linalg.norm(x_err):.4g}, e(k|s) = {e:.4g}"
            + (f" = {e / bound:.3g} × the bound" if bound > 0 else "")
            + ") and the constants, scaled by κ, count its errors as harmless; a larger κ (calibrate_kappa, a "
            "larger kappa_rel) lets the rules see them (the safety rule does not act on this)",
            AssumptionWarning,
            stacklevel=user_stacklevel(),
        )
