"""The scale κ of the analysis' constants: :func:`calibrate_kappa` finds the κ whose closed loop
triggers a target number of solves; :func:`kappa_tradeoff` runs controllers of any system over a
κ grid and returns their fronts of closed-loop cost against solves.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._arrays import check_count
from ._warn import user_stacklevel
from .errors import CalibrationWarning, EtmpcWarning, InvalidArgumentError
from .simulation import SimulationError, simulate

__all__ = ["Tradeoff", "calibrate_kappa", "front", "kappa_tradeoff"]


def calibrate_kappa(
    make_controller,
    plant,
    x0,
    steps: int,
    reference,
    target,
    iters: int = 14,
    log10_range: tuple[float, float] | None = None,
    full_output: bool = False,
    u_ref=None,
):
    """The raw scale κ of the constants L_Z_j whose closed loop triggers a target number of solves.

    A search in log₁₀ κ over ``log10_range``: by default from 10⁻⁸ κ₁(γ) to 10² κ₁(ε), where
    κ₁(b) = σ α D^w/(L_Z_0 · b) is the κ of ν = 1 for a bound b (design note 17), read from
    ``make_controller(1.0)``'s trigger and safety box: γ is the bound the trigger is made with,
    ε the smallest bound a learned controller gives it instead (its :meth:`initial_eps
    <etmpc.controller.EventTriggeredMPC.initial_eps>` and the median of the running ε of the
    first trial run), which sits decades below γ once the learner has data, so its rules come
    alive at a κ decades above the nominal's (−30 … 5 where the trigger does not give κ₁). First
    :data:`SCAN_POINTS` even points, then bisection on the first pair of neighbours whose counts
    straddle the target, in either direction; with no straddling pair, refinement around the
    count closest to the target. The search stops at the first count within ±20 % of the target
    (:data:`CALIBRATION_TOLERANCE`, at least ±1).

    Which way the count moves with κ depends on where the state settles. A larger κ makes the
    rules (19)–(21) stricter, so where the state stays away from r* (a plant whose holding input
    differs from the model's: an offset) the count rises with κ, for the nominal and the learned
    controller alike. Near r* a larger κ also widens the quiet region (design note 16), so there
    the count can fall as κ grows, until the region turns void and the rules fire at nearly every
    step at rest. The search follows the counts it observes, and the warning's advice on where to
    widen the bracket is read from them too.

    The count is a step function of κ and can jump (where the quiet region turns void, the rules
    fire at nearly every step at rest; where the state settles at an offset, only at the lapses or
    at every step). Where no trial meets the target, a :class:`~etmpc.errors.CalibrationWarning`
    (a ``UserWarning``) says why: the counts and κ on both sides of the jump and what changed
    between them, read from the runs' ``trigger_rules`` (which rule fires more, a quiet region
    that turned void); a count that is not monotone in κ; solves that only the safety rule makes
    (which κ does not scale); or which way to widen the bracket (towards the counts that came
    closer to the target; where they did not move, upwards for more solves). Check the count you
    get (``full_output=True``). The trial runs' :class:`~etmpc.errors.AssumptionWarning` are not
    repeated (the warning names the assumptions that failed).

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
        The most trial runs (one :func:`simulate` each), the scan included.
    log10_range : (float, float), optional
        The bracket (low, high) of the absolute log₁₀ κ, the raw κ that multiplies the L_Z_j
        (``Constants.with_kappa(kappa)``), not of ν and not relative to κ₁: (−6, 1) tries κ from
        10⁻⁶ to 10. Default (log₁₀ κ₁(γ) − 8, log₁₀ κ₁(ε) + 2) as above, or (−30, 5).
    full_output : bool, default False
        Also return the trigger count of the returned κ.
    u_ref : array_like of shape (m,) or "equilibrium", optional
        The runs' input reference (see :meth:`EventTriggeredMPC.reset`).

    Returns
    -------
    float, or (float, int) with ``full_output``
        The κ of the trial whose count was closest to the target (of equally close ones, the
        last, nearest the jump the bisection converges to), and with ``full_output`` its count.
        Trials whose run ended outside the controller's safety box (the plant lost, as an
        unstable plant can be with ``safety=False``) are not returned while another kept it;
        where every run lost it, the warning says so first.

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
    check_count("steps", steps)
    if isinstance(target, bool) or not isinstance(target, (int, float, np.integer, np.floating)):
        raise InvalidArgumentError(f"target: must be a trigger count or a fraction of the steps, got {target!r}")
    if isinstance(target, (float, np.floating)) and not float(target).is_integer():
        if not 0 < target < 1:
            raise InvalidArgumentError(f"target: a fraction must lie in (0, 1), got {target}")
        target = target * steps
    if not 1 <= target <= steps:
        raise InvalidArgumentError(f"target: must lie in 1 … {steps} triggers, got {target}")
    check_count("iters", iters)
    if not callable(make_controller):
        raise InvalidArgumentError("make_controller: must be callable, make_controller(kappa) -> EventTriggeredMPC")
    default = log10_range is None
    unit = _unit_kappa(make_controller, reference) if default else None
    if log10_range is None:
        log10_range = _bracket(unit, unit.bounds) if unit is not None else FALLBACK_BRACKET
    try:
        if isinstance(log10_range, (str, bytes)):  # "12" would unpack as (1, 2)
            raise TypeError
        lo, hi = (float(v) for v in log10_range)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"log10_range: must be two numbers (low, high), got {log10_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and -300 < lo < hi < 300):
        raise InvalidArgumentError(
            f"log10_range: must be finite (low, high) with -300 < low < high < 300, got {log10_range}"
        )
    tol = max(CALIBRATION_TOLERANCE * target, 1.0)
    trials: list[_Trial] = []

    def trial(log10_kappa: float) -> _Trial:
        ctrl = make_controller(10**log10_kappa)
        with warnings.catch_warnings():  # a trial's broken assumptions and failed solves: reported with its count
            warnings.simplefilter("ignore", EtmpcWarning)
            try:
                res = simulate(plant, ctrl, x0, steps, reference, u_ref=u_ref)
            except SimulationError as exc:
                if exc.result is None:  # the first step failed: nothing to count
                    raise
                res = exc.result  # the plant diverged (a non-finite state): lost, as far as it went
        broken = dict(getattr(ctrl, "assumption_violations", {}) or {})
        given = np.asarray(res.eps, dtype=float)
        given = given[np.isfinite(given) & (given > 0)]
        running = float(np.median(given)) if given.size else math.nan
        lost = _lost(res.states[-1], ctrl) or len(res.triggered) < steps
        cost = float(res.closed_loop_cost()) if len(res.triggered) else math.nan
        t = _Trial(
            10**log10_kappa, log10_kappa, int(res.triggered.sum()), _rule_counts(res), broken, running, lost, cost
        )
        trials.append(t)
        return t

    def done(t: _Trial) -> bool:
        return abs(t.count - target) <= tol

    def exact(t: _Trial) -> bool:  # nothing closer to find (a run that lost the plant does not count)
        return not t.lost and abs(t.count - target) < 0.5

    # A coarse scan of the bracket, then one loop: bisect the first pair of neighbours (by κ) whose
    # counts straddle the target, increasing or decreasing (near r* a wider quiet region can lower
    # the count as κ grows, until it turns void); a pair narrower than JUMP_RESOLUTION is a jump and
    # hands over to the next; with no straddling pair, refine around the count closest to the target
    # (a dip or a peak between two scan points).
    points = max(2, min(SCAN_POINTS, int(iters))) if iters > 1 else 1
    first = trial(lo)
    if default and unit is not None and math.isfinite(first.eps) and first.eps > 0:
        # a learner's running ε, below its pre-training estimate once it learns online, moves the
        # κ at which its rules come alive up by as much
        hi = max(hi, _bracket(unit, (*unit.bounds, first.eps))[1])
    if not exact(first):
        for x in np.linspace(lo, hi, points)[1:]:
            if exact(trial(float(x))):
                break
    while not exact(trials[-1]) and len(trials) < iters:
        pts = sorted(trials, key=lambda t: t.log10)
        pairs = [(p, q) for p, q in zip(pts, pts[1:]) if (p.count - target) * (q.count - target) < 0]
        open_pairs = [(p, q) for p, q in pairs if q.log10 - p.log10 > JUMP_RESOLUTION]
        if open_pairs:
            p, q = open_pairs[0]
            trial((p.log10 + q.log10) / 2)
            continue
        if pairs:  # only jumps are left
            break
        i = min(range(len(pts)), key=lambda i: (abs(pts[i].count - target), -i))
        gaps = [(pts[j + 1].log10 - pts[j].log10, j) for j in (i - 1, i) if 0 <= j < len(pts) - 1]
        gap, j = max(gaps, default=(0.0, 0))
        if gap <= JUMP_RESOLUTION:
            break
        trial((pts[j].log10 + pts[j + 1].log10) / 2)
    pts = sorted(trials, key=lambda t: t.log10)
    jump = next(
        ((p, q) for p, q in zip(pts, pts[1:]) if (p.count - target) * (q.count - target) < 0),
        None,
    )  # the first pair of neighbours that straddles the target: a jump, or the bracket left
    # The last of the closest trials (later ones lie nearer the jump the bisection converges to),
    # of those whose run kept the plant in the safety box: a count reached by losing it is none.
    kept = [t for t in trials if not t.lost] or trials
    best = min(reversed(kept), key=lambda t: abs(t.count - target))
    if not done(best) or best.lost:
        warnings.warn(
            _calibration_failure(kept, target, jump, trials), CalibrationWarning, stacklevel=user_stacklevel()
        )
    costly = _costly(best, kept)
    if costly:
        warnings.warn(costly, CalibrationWarning, stacklevel=user_stacklevel())
    return (best.kappa, best.count) if full_output else best.kappa


CALIBRATION_COST_EXCESS = 0.5
"""calibrate_kappa warns where the κ it returns gave a run costing more than this fraction above
the cheapest trial that kept the plant: the count target was met by letting the plant drift (a
trial's quadrotor: its nominal controller's calibrated run cost 1.99× its periodic MPC's)."""


def _costly(best: _Trial, kept: list) -> str:
    """Why the returned κ's run costs much more than the cheapest trial's, or ""."""
    costs = [t for t in kept if math.isfinite(t.cost) and not t.lost]
    if not costs or not math.isfinite(best.cost):
        return ""
    cheapest = min(costs, key=lambda t: t.cost)
    if not best.cost > (1 + CALIBRATION_COST_EXCESS) * cheapest.cost > 0:
        return ""
    return (
        f"calibrate_kappa: the run of κ = {best.kappa:.3g} ({best.count} solves) cost {best.cost:.4g}, "
        f"{best.cost / cheapest.cost:.3g}× that of the cheapest trial (κ = {cheapest.kappa:.3g}, {cheapest.count} "
        "solves): its count was reached by letting the plant drift on stale plans (a quiet region or bound too "
        "large for this plant, e.g. γ = max‖d‖ against a small box); check the run's cost against a periodic "
        "MPC's, and raise the target or give a tighter bound (a learner's ε)"
    )


def _lost(x_end, ctrl) -> bool:
    """Whether a trial run ended outside the controller's safety box (or not finite): the plant
    was lost, whatever the count."""
    x_end = np.asarray(x_end, dtype=float)
    try:
        lo, hi = (np.asarray(b, dtype=float) for b in ctrl.safety_box)
    except (AttributeError, TypeError, ValueError):
        return not bool(np.all(np.isfinite(x_end)))
    return not bool(np.all(np.isfinite(x_end)) and np.all(x_end >= lo) and np.all(x_end <= hi))


SCAN_POINTS = 5
"""The points of calibrate_kappa's first, even scan of log10 κ over the bracket (the ends
included): enough to find where the count crosses the target in either direction over the
default bracket of 10 decades (one every 2.5 decades), leaving most of the iterations to bisect."""
CALIBRATION_TOLERANCE = 0.2
"""calibrate_kappa's tolerance: a closest count within ±20 % of the target (at least ±1 solve,
counts are integers) meets it; a farther one is reported (:class:`~etmpc.errors.CalibrationWarning`)."""
BRACKET_AROUND_UNIT = (-8.0, 2.0)
"""calibrate_kappa's default bracket in decades around κ₁(b) = σ α D^w/(L_Z_0 · b), the κ of
ν = 1 (design note 17) read from a controller it makes: from the lower offset below κ₁ of the
largest bound the trigger gets (γ) to the upper offset above κ₁ of the smallest (a learner's ε,
decades below γ: the quadruple tank's learned rules come alive near κ = 0.2, four decades above
the nominal's jump). Measured on six systems: the counts move
between ν = 10⁻⁸ (the safety rule's solves, more where the quiet region is small) and the jump at
ν ≈ 1 where the quiet region turns void; above, a solve at nearly every step (the unicycle's count
still rises up to ν = 10²)."""
FALLBACK_BRACKET = (-30.0, 5.0)
"""The bracket where a controller does not give κ₁ (a trigger without lz, σ, α, w and a bound > 0,
or a box without a finite boundary around r*): the κ of useful counts has been seen from 1e-66
to 1e-4."""
JUMP_RESOLUTION = 0.01
"""The bracket width in decades of κ below which calibrate_kappa calls what remains a jump of the
count (a 2.3 % change of κ): the count is a step function of κ, and no bisection splits a step."""

_RULES = {
    "initial": "the run's first solve",
    "eq19": "rule (19): the measured one-step error against the stage cost of the solve's state",
    "eq20": "rule (20): the worst-case error of the bound against the stage costs since the solve",
    "eq21": "rule (21): the growth of (20)'s left side against the stage cost after the solve",
    "horizon_lapse": "the horizon lapse (the plan spent after N steps)",
    "measured_error": "the measured-error rule",
    "periodic": "the periodic rule",
    "bound_exceeded": "the safety rule (a measured error beyond what the bound or the one-step errors explain)",
    "left_box": "the safety rule (the state left the box the constants hold on)",
}


@dataclass(frozen=True)
class _Trial:
    kappa: float
    log10: float
    count: int
    rules: dict
    """Solves by rule, and "quiet": the number of quiet steps."""
    broken: dict
    """The run's failed assumptions (EventTriggeredMPC.assumption_violations)."""
    eps: float = math.nan
    """The median bound the run gave its trigger (γ, or the learner's running ε)."""
    lost: bool = False
    """The run ended outside the controller's safety box (or not finite)."""
    cost: float = math.nan
    """The run's closed-loop cost (SimulationResult.closed_loop_cost)."""


@dataclass(frozen=True)
class _Unit:
    """What κ₁(b) = σ α D^w/(L_Z_0 · b), the κ of ν = 1 for a bound b, needs besides b."""

    scale: float
    """σ α D^w / L_Z_0 at κ = 1."""
    bounds: tuple
    """The bounds the trigger is known to get before a run: its own (γ) and, with a learner,
    the controller's :meth:`~etmpc.controller.EventTriggeredMPC.initial_eps`."""


def _unit_kappa(make_controller, reference) -> _Unit | None:
    """σ α D^w / L_Z_0 and the known bounds, read from ``make_controller(1.0)``'s trigger and
    safety box (and its learner's ε); None where they do not give them."""
    ctrl = make_controller(1.0)
    trig: Any = getattr(ctrl, "trigger", None)
    try:
        lz0, sigma, alpha, w, bound = (
            float(trig.lz[0]), float(trig.sigma), float(trig.alpha), float(trig.w), float(trig.bound)
        )  # fmt: skip
        lo, hi = ctrl.safety_box
        r = np.asarray(reference, dtype=float).reshape(-1)
        D = float(np.min(np.minimum(r - np.asarray(lo, dtype=float), np.asarray(hi, dtype=float) - r)))
        scale = sigma * alpha * D**w / lz0
    except (AttributeError, TypeError, ValueError, IndexError, ZeroDivisionError):
        return None
    if not (math.isfinite(scale) and scale > 0 and D > 0 and math.isfinite(bound) and bound > 0):
        return None
    bounds = [bound]
    if getattr(ctrl, "learner", None) is not None:
        try:
            eps = float(ctrl.initial_eps())
        except (AttributeError, TypeError, ValueError, RuntimeError):
            eps = math.nan
        if math.isfinite(eps) and eps > 0:
            bounds.append(eps)
    return _Unit(scale, tuple(bounds))


def _bracket(unit: _Unit, bounds) -> tuple[float, float]:
    """log10 κ₁ + :data:`BRACKET_AROUND_UNIT`, from the κ₁ of the largest bound (the nominal's γ)
    to that of the smallest (a learner's ε): the rules of either come alive inside."""
    ok = [b for b in bounds if math.isfinite(b) and b > 0]
    low = math.log10(unit.scale / max(ok)) + BRACKET_AROUND_UNIT[0]
    high = math.log10(unit.scale / min(ok)) + BRACKET_AROUND_UNIT[1]
    return (max(low, -299.0), min(high, 299.0))


def _rule_counts(res) -> dict:
    rules = np.asarray(res.trigger_rules, dtype=object)
    fired = rules[np.asarray(res.triggered, dtype=bool)]
    counts = {str(r): int((fired == r).sum()) for r in set(fired.tolist())}
    counts["quiet"] = int((rules == "quiet").sum())
    return counts


def _non_monotone(trials) -> str | None:
    """The first pair of trials where a larger κ gives fewer solves, by more than one solve and
    20 % of the count (a fall from 6 to 2 solves counts, a fluctuation of one does not)."""
    ordered = sorted(trials, key=lambda t: t.kappa)
    for i, a in enumerate(ordered):
        for b in ordered[i + 1 :]:
            if b.count < a.count - max(1.0, CALIBRATION_TOLERANCE * a.count):
                return f"{a.count} solves at κ = {a.kappa:.3g} but {b.count} at the larger κ = {b.kappa:.3g}"
    return None


def _jump_cause(a: _Trial, b: _Trial) -> str:
    """What changed between two trials, read from their trigger rules."""
    names = sorted((set(a.rules) | set(b.rules)) - {"quiet"})
    change = {r: b.rules.get(r, 0) - a.rules.get(r, 0) for r in names}
    up = max(change, key=lambda r: change[r], default=None)
    down = min(change, key=lambda r: change[r], default=None)
    parts = []
    if up is not None and change[up] > 0:
        parts.append(
            f"{_RULES.get(up, 'rule ' + repr(up))} ({up!r}) fires {b.rules.get(up, 0)} times at κ = {b.kappa:.3g} "
            f"against {a.rules.get(up, 0)} at κ = {a.kappa:.3g}"
        )
    if down is not None and change[down] < 0:
        parts.append(f"{down!r} {a.rules.get(down, 0)} → {b.rules.get(down, 0)}")
    qa, qb = a.rules.get("quiet", 0), b.rules.get("quiet", 0)
    if qa > 0 and qb == 0:
        parts.append(
            f"the quiet region is void at κ = {b.kappa:.3g} ({qa} quiet steps at κ = {a.kappa:.3g}, none above): its "
            "radius ρ = (κ L_Z_0 bound/(σα))^(1/w) passed the box the constants hold on, and the rules as written "
            "fire at rest on the model's own error"
        )
    elif qa > qb:
        parts.append(f"quiet steps {qa} → {qb}")
    return "; ".join(parts)


def _calibration_failure(trials, target, jump, tried) -> str:
    """The warning's text: why ``trials`` (those that kept the plant, or all where none did)
    missed the target; ``tried``, every trial run, names the runs that lost the plant first."""
    best = min(reversed(trials), key=lambda t: abs(t.count - target))
    lost = [t for t in tried if t.lost]
    if best.lost:
        head = (
            f"calibrate_kappa: every trial run ended outside the safety box (the plant was lost; {len(lost)} runs, "
            f"κ = {min(t.kappa for t in lost):.3g} … {max(t.kappa for t in lost):.3g}), so no κ tried keeps it: "
            "a κ calibrated with the safety rule off does not carry over to an unstable plant (calibrate with "
            f"safety=True, or from a start it can hold); the closest count to the target {target:g} is "
            f"{best.count} (κ = {best.kappa:.3g})"
        )
    else:
        head = (
            f"calibrate_kappa: the closest trigger count to the target {target:g} is {best.count} "
            f"(κ = {best.kappa:.3g})"
        )
        if lost:
            head += (
                f", of the runs that kept the plant in the safety box ({len(lost)} of {len(tried)} trial runs ended "
                f"outside it, the plant lost: κ = {', '.join(f'{t.kappa:.3g} ({t.count} solves)' for t in lost[:4])}"
                + (", …" if len(lost) > 4 else "")
                + ")"
            )
    smallest, largest = min(trials, key=lambda t: t.kappa), max(trials, key=lambda t: t.kappa)
    if jump is not None:
        a, b = sorted(jump, key=lambda t: t.kappa)
        bisected = b.log10 - a.log10 <= JUMP_RESOLUTION
        why = (
            f"; the count jumps from {a.count} (κ = {a.kappa:.3g}) to {b.count} (κ = {b.kappa:.3g}) and "
            + (
                "no κ between gives another"
                if bisected
                else f"the iterations ran out with the bracket still {b.log10 - a.log10:.2g} decades wide"
            )
            + f": {_jump_cause(a, b) or 'the same rules fire on both sides'}"
        )
    else:
        above = all(t.count > target for t in trials)
        ends = sorted(trials, key=lambda t: t.kappa)
        # the closest count, and whether the smallest or the largest κ tried attains it
        closest = (min if above else max)(t.count for t in trials)
        extreme = next(t for t in reversed(ends) if t.count == closest)
        word = "fewer" if above else "more"
        at_low, at_high = ends[0].count == closest, ends[-1].count == closest
        if at_low and at_high:  # the counts did not move: what the rules say about κ decides
            quiet = any(t.rules.get("quiet", 0) > 0 for t in trials)
            up = not above or quiet
            why = f"; the count is {closest} at every κ tried ({smallest.kappa:.3g} … {largest.kappa:.3g}): " + (
                "widen log10_range upwards (a larger κ makes the rules stricter"
                + (", and turns the quiet region void" if quiet else "")
                + ")"
                if up
                else "widen log10_range downwards (a smaller κ relaxes the rules)"
            )
            if above and quiet:
                why += " (the count falls as κ grows here: the quiet region widens with κ)"
        elif at_low:
            why = (
                f"; even κ = {smallest.kappa:.3g} triggers {smallest.count} times, and the counts come closer to "
                "the target as κ falls: widen log10_range downwards"
                + (
                    " (large Lipschitz constants, e.g. of states in very different units, need κ far below 1e-30; "
                    "scaling the states helps)"
                    if above
                    else ""
                )
            )
        elif at_high:
            why = (
                f"; even κ = {largest.kappa:.3g} triggers {largest.count} times, and the counts come closer to the "
                "target as κ grows: widen log10_range upwards"
            )
            if above and largest.rules.get("quiet", 0) > 0:
                why += " (the count falls as κ grows here: the quiet region widens with κ)"
            elif not above:
                why += " (the rules grow stricter with κ: the state stays away from r*, outside any quiet region)"
        else:
            why = (
                f"; no trial triggers {word} than {extreme.count} times (κ = {extreme.kappa:.3g}, inside the bracket: "
                f"the count {'falls and then rises' if above else 'rises and then falls'} with κ)"
            )
        if above and set(extreme.rules) - {"quiet", "initial"} <= {"bound_exceeded", "left_box"}:
            why += (
                f"; every solve at κ = {extreme.kappa:.3g} is the safety rule's ({_RULES['bound_exceeded']}), "
                "which κ does not scale: no κ may reach the target"
            )
        if not above and largest.rules.get("quiet", 0) > 0:
            why += (
                f"; {largest.rules['quiet']} steps were quiet at κ = {largest.kappa:.3g}: a larger κ widens the quiet "
                "region until it turns void, where the rules fire at nearly every step, so no κ may reach the target"
            )
    bad = _non_monotone(trials)
    if bad is not None:
        why += f"; the count is not monotone in κ ({bad}), so the bisection may have missed a κ that meets the target"
    broken = sorted({a for t in trials for a in t.broken})
    if broken:
        names = {
            "box": "the state left the constants' box",
            "bound": "a one-step error passed the trigger's bound",
            "decrease": "a stale plan's cost passed what Theorem 1 allows while the rules hold",
        }
        why += "; assumptions failed in the trial runs (" + ", ".join(names.get(a, a) for a in broken) + ")"
    return head + why


@dataclass(frozen=True)
class Tradeoff:
    """Closed-loop cost against solves over κ, per controller (:func:`kappa_tradeoff`)."""

    points: dict
    """Controller name → list of ``{"kappa", "triggers", "closed_loop_cost"}``, one per κ in the
    given order; both values are means over the starts (NaN where a run failed)."""
    fronts: dict
    """Controller name → the lower-left front of its points (:func:`front`): the κ no other κ
    beats in both solves and cost, by number of solves."""
    failed: list
    """``{"controller", "kappa", "x0", "error"}`` of every run that raised."""
    steps: int
    """Closed-loop steps of each run."""

    def best_with_at_most(self, n: float) -> dict:
        """Each controller's lowest mean closed-loop cost with at most ``n`` mean solves (inf: none)."""
        return {
            name: min((p["closed_loop_cost"] for p in pts if p["triggers"] <= n), default=math.inf)
            for name, pts in self.fronts.items()
        }

    def plot(self, path=None):
        """The points and fronts of every controller: mean solves against mean closed-loop cost,
        each point labelled with its κ.

        Parameters
        ----------
        path : str or path-like, optional
            Where to save the figure (its suffix picks the format); None returns the figure.
        """
        from .plot import _check_path, _finish, _pyplot

        _check_path(path)
        plt = _pyplot(path)
        fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
        for i, (name, pts) in enumerate(self.points.items()):
            ok = [p for p in pts if math.isfinite(p["closed_loop_cost"])]
            ax.scatter([p["triggers"] for p in ok], [p["closed_loop_cost"] for p in ok], s=12, color=f"C{i}", alpha=0.5,
                       gid=f"points:{name}")  # fmt: skip
            for p in ok:  # each point's κ, so that a reader can pick one off the figure
                ax.annotate(f"{p['kappa']:.0e}", (p["triggers"], p["closed_loop_cost"]), fontsize=6, color=f"C{i}",
                            xytext=(3, 3), textcoords="offset points")  # fmt: skip
            fr = self.fronts[name]
            # a front of one point is a marker (a step line through one point draws nothing)
            ax.step([p["triggers"] for p in fr], [p["closed_loop_cost"] for p in fr], where="post", color=f"C{i}",
                    marker="o" if len(fr) == 1 else None, label=f"{name} (front)", gid=f"front:{name}")  # fmt: skip
        ax.set(xlabel=f"solves in {self.steps} steps (mean over starts)", ylabel="closed-loop cost (mean)")
        ax.set_title("closed-loop cost against solves over κ")
        ax.legend(fontsize=8)
        return _finish(fig, plt, path)


def front(points) -> list[dict]:
    """The lower-left front of (solves, cost) points: those no other point beats in both.

    Parameters
    ----------
    points : list of dict
        Each with ``"triggers"`` and ``"closed_loop_cost"`` (non-finite costs are skipped).

    Returns
    -------
    list of dict
        By number of solves; their costs strictly decrease.
    """
    out, best = [], math.inf
    finite = [p for p in points if math.isfinite(p["closed_loop_cost"]) and math.isfinite(p["triggers"])]
    for p in sorted(finite, key=lambda p: (p["triggers"], p["closed_loop_cost"])):
        if p["closed_loop_cost"] < best:
            out.append(p)
            best = p["closed_loop_cost"]
    return out


def kappa_tradeoff(plant, make_controllers, kappas, x0s, steps: int, reference, u_ref=None, progress: bool = False):
    """Closed-loop cost against the number of solves over a grid of κ, for any system.

    One κ mixes fewer solves with the model's quality; comparing controllers at one κ cannot
    say which tracks better *for the same number of solves*. This runs each controller at every
    κ from every start and returns, per controller, the mean solves and mean closed-loop cost per
    κ and their lower-left front (what ``etmpc tradeoff --system`` prints and draws).

    Parameters
    ----------
    plant : object or callable
        As in :func:`~etmpc.simulate`.
    make_controllers : callable
        ``make_controllers(kappa)`` returns an :class:`~etmpc.EventTriggeredMPC`, or a dict of
        them by name (e.g. the nominal and the learned controller with constants scaled by κ).
    kappas : sequence of float
        The κ grid (finite, > 0).
    x0s : array_like, shape (n,) or (k, n)
        One start or several; the outcomes are means over them.
    steps : int
        Closed-loop steps of each run (≥ 1).
    reference : array_like, shape (n,)
        r*.
    u_ref : array_like, "equilibrium" or dict, optional
        As in :func:`~etmpc.simulate`, for every controller; or a dict by controller name (a
        name it does not list runs with None), e.g. ``{"nominal": u_fixed, "learned":
        "equilibrium"}`` where the nominal model holds no equilibrium at r*.
    progress : bool, default False
        A tqdm bar over the runs.

    Returns
    -------
    Tradeoff

    Raises
    ------
    InvalidArgumentError
        A bad argument, or ``make_controllers`` returning something that is not a controller.
        A run that raises does not: it is listed in ``failed`` and its κ's point is NaN.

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
    ...     return {"nominal": etmpc.EventTriggeredMPC(mpc, base.with_kappa(kappa).paper_trigger(0.5, 0.01))}
    >>> t = etmpc.kappa_tradeoff(plant, make, [1e-9, 1e-3, 1.0], [[1.0, 0.0], [-1.0, 0.5]], 20, [0, 0])
    >>> [p["kappa"] for p in t.points["nominal"]], t.failed
    ([1e-09, 0.001, 1.0], [])
    >>> t.points["nominal"][0]["triggers"] <= t.points["nominal"][-1]["triggers"]
    True
    """
    try:
        grid = [float(k) for k in kappas]
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"kappas: must be numbers, got {kappas!r}") from None
    if not grid or any(not (math.isfinite(k) and k > 0) for k in grid):
        raise InvalidArgumentError(f"kappas: need finite values > 0, got {grid}")
    starts = np.atleast_2d(np.asarray(x0s, dtype=float))
    if starts.ndim != 2 or starts.shape[0] < 1 or not np.all(np.isfinite(starts)):
        raise InvalidArgumentError(
            f"x0s: must be one start (n,) or starts (k, n) of finite values, got {np.shape(x0s)}"
        )
    check_count("steps", steps)
    if not callable(make_controllers):
        raise InvalidArgumentError("make_controllers: must be callable, make_controllers(kappa) -> controller(s)")
    from .controller import EventTriggeredMPC

    def controllers(kappa) -> dict:
        made = make_controllers(kappa)
        made = made if isinstance(made, dict) else {getattr(made, "name", "controller"): made}
        bad = [n for n, c in made.items() if not isinstance(c, EventTriggeredMPC)]
        if not made or bad:
            raise InvalidArgumentError(
                f"make_controllers: must return an EventTriggeredMPC or a dict of them, got {type(made).__name__}"
                + (f" with {bad}" if bad else "")
            )
        return made

    def u_ref_of(name):
        if not isinstance(u_ref, Mapping):
            return u_ref
        unknown = set(u_ref) - set(made)
        if unknown:
            raise InvalidArgumentError(
                f"u_ref: names {', '.join(sorted(map(repr, unknown)))}, which make_controllers does not return "
                f"(it returns {', '.join(sorted(map(repr, made)))})"
            )
        return u_ref.get(name)

    runs = [(k, c) for k in grid for c in range(len(starts))]
    if progress:
        from tqdm import tqdm

        runs = tqdm(runs, desc="kappa_tradeoff", leave=False)
    outcomes: dict = {}
    failed: list = []
    made: dict = {}
    for kappa, c in runs:
        if c == 0:
            made = controllers(kappa)
        for name, ctrl in made.items():
            try:
                res = simulate(plant, ctrl, starts[c], int(steps), reference, u_ref=u_ref_of(name))
                value = (float(res.triggered.sum()), float(res.closed_loop_cost()))
            except (KeyboardInterrupt, InvalidArgumentError):
                raise
            except Exception as exc:
                failed.append({"controller": name, "kappa": kappa, "x0": starts[c].tolist(), "error": f"{exc}"})
                value = (math.nan, math.nan)
            outcomes.setdefault(name, {}).setdefault(kappa, []).append(value)

    def mean(values, i) -> float:
        return float(np.mean([v[i] for v in values]))

    points = {
        name: [{"kappa": k, "triggers": mean(per[k], 0), "closed_loop_cost": mean(per[k], 1)} for k in grid]
        for name, per in outcomes.items()
    }
    return Tradeoff(points, {n: front(p) for n, p in points.items()}, failed, int(steps))
