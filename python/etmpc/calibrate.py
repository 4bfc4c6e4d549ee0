"""Calibration of the scale κ of the analysis' constants: :func:`calibrate_kappa` finds the κ
whose closed loop triggers a target number of solves.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .errors import InvalidArgumentError
from .simulation import simulate

__all__ = ["calibrate_kappa"]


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
