"""The scale κ of the analysis' constants: :func:`calibrate_kappa` finds the κ whose closed loop
triggers a target number of solves; :func:`kappa_tradeoff` runs controllers of any system over a
κ grid and returns their fronts of closed-loop cost against solves.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .errors import InvalidArgumentError
from .simulation import simulate

__all__ = ["Tradeoff", "calibrate_kappa", "front", "kappa_tradeoff"]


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
    if not callable(make_controller):
        raise InvalidArgumentError("make_controller: must be callable, make_controller(kappa) -> EventTriggeredMPC")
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
        """The points and fronts of every controller: mean solves against mean closed-loop cost.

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
            ax.scatter([p["triggers"] for p in ok], [p["closed_loop_cost"] for p in ok], s=12, color=f"C{i}", alpha=0.5)
            fr = self.fronts[name]
            ax.step([p["triggers"] for p in fr], [p["closed_loop_cost"] for p in fr], where="post", color=f"C{i}",
                    label=f"{name} (front)")  # fmt: skip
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
    u_ref : array_like or "equilibrium", optional
        As in :func:`~etmpc.simulate`.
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
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidArgumentError(f"steps: must be an integer >= 1, got {steps!r}")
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
                res = simulate(plant, ctrl, starts[c], int(steps), reference, u_ref=u_ref)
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
