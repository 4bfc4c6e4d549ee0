"""Figures of closed-loop runs for any number of states and inputs.

Axis-level functions (``states``, ``inputs``, ``triggers``, ``rule_sides``,
``prediction_error``, ``disturbance``) draw one panel of a :class:`~etmpc.SimulationResult` into a matplotlib axis;
:func:`plot_result` (also ``SimulationResult.plot``) puts them on one figure and :func:`compare`
overlays several runs. matplotlib is imported when a figure is made, with the Agg backend when a
file is written. The time axis is ``result.time``: t = k·dt in the system's time unit, labelled
with the sample time ("t (dt = 0.2)"), or the step k ("step k") for a system without ``dt``.

Examples
--------
>>> import numpy as np, etmpc
>>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([0.005, 0.1])
>>> mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
>>> res = etmpc.simulate(etmpc.LinearSystem(A, 1.2 * B), etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=2)),
...                      x0=[1.0, 0.0], steps=8, reference=[0.0, 0.0])
>>> fig = etmpc.plot.plot_result(res, state_names=["position", "velocity"], input_names=["force"])
>>> len(fig.axes)          # states, inputs, solves, rule sides, prediction error (and the disturbance with a learner)
5
>>> fig = etmpc.plot.compare([res, res])    # or res.plot("run.png") / compare(..., "compare.png") to write
"""

from __future__ import annotations

import os

import numpy as np

from .errors import InvalidArgumentError

RULE_COLOURS = {
    "initial": "k",
    "eq19": "C0",
    "eq20": "C1",
    "eq21": "C2",
    "measured_error": "C4",
    "horizon_lapse": "C5",
    "periodic": "C7",
    "bound_exceeded": "C3",
    "left_box": "C6",
    "quiet": "0.85",
}
"""Colours of the trigger rules in :func:`triggers` (matplotlib colour names); another rule is drawn in C9."""


_NAME_ARGUMENTS = {"x": "state_names", "u": "input_names", "d": "state_names"}


def _names(prefix, n, names):
    if names is None:
        return [f"{prefix}{i}" for i in range(n)]
    if isinstance(names, str) or len(names) != n:
        got = "a string" if isinstance(names, str) else f"{len(names)}"
        raise InvalidArgumentError(f"{_NAME_ARGUMENTS.get(prefix, prefix)}: expected {n} names, got {got}")
    return [str(v) for v in names]


def _series(result, values, prefix, names):
    """The time axis of ``values`` (one row per step) and its columns' labels, checked."""
    return result.time[: len(values)], _names(prefix, values.shape[1], names)


def states(ax, result, names=None, which=None, time_unit=None):
    """The states against the reference (dotted), over time.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axis to draw into.
    result : SimulationResult
        The run.
    time_unit : str, optional
        The unit of the system's ``dt`` (e.g. "s"), for the time axis' label.
    names : sequence of str, optional
        n labels (default x0, x1, …).
    which : sequence of int, optional
        The indices of the states to draw (default all).
    """
    t, names = _series(result, result.states, "x", names)
    for i in range(len(names)) if which is None else which:
        (line,) = ax.plot(t, result.states[:, i], label=names[i])
        ax.axhline(result.reference[i], color=line.get_color(), ls=":", lw=1)
    ylabel = names[which[0]] if which is not None and len(which) == 1 else "state"
    ax.set(xlabel=_time_label(result, time_unit), ylabel=ylabel, title=f"states, {result.name} (dotted: reference)")
    _legend(ax)


def inputs(ax, result, names=None, time_unit=None):
    """The applied inputs, held over each sample, with their bounds (dashed).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axis to draw into.
    result : SimulationResult
        The run.
    time_unit : str, optional
        The unit of the system's ``dt`` (e.g. "s"), for the time axis' label.
    names : sequence of str, optional
        m labels (default u0, u1, …).
    """
    t, names = _series(result, result.inputs, "u", names)
    for i in range(len(names)):
        (line,) = ax.step(t, result.inputs[:, i], where="post", label=names[i])
        for b in (result.u_min, result.u_max):
            if b is not None and np.isfinite(b[i]):
                ax.axhline(b[i], color=line.get_color(), ls="--", lw=0.8)
    ax.set(
        xlabel=_time_label(result, time_unit),
        ylabel=names[0] if len(names) == 1 else "input",
        title=f"inputs, {result.name} (dashed: bounds)",
    )
    _legend(ax)


def triggers(ax, result, time_unit=None):
    """The steps where the optimal control problem was solved, coloured by the rule that decided
    (:data:`RULE_COLOURS`), with each rule's count in the legend; the steps a trigger spent in its
    quiet region near r* (rule "quiet") are shaded.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axis to draw into.
    result : SimulationResult
        The run.
    time_unit : str, optional
        The unit of the system's ``dt`` (e.g. "s"), for the time axis' label.
    """
    k = np.arange(len(result.triggered))
    t = result.time[: len(k)]
    rules = np.array(result.trigger_rules, dtype=object)
    quiet = rules == "quiet"
    if quiet.any():
        ax.fill_between(
            t, 0, 1.4, where=quiet, step="mid", color=RULE_COLOURS["quiet"], lw=0,
            label=f"quiet region ({int(quiet.sum())} steps)",
        )  # fmt: skip
    for rule in dict.fromkeys(r for r, t in zip(rules, result.triggered) if t):
        sel = result.triggered & (rules == rule)
        ax.stem(
            t[sel],
            np.ones(sel.sum()),
            linefmt=RULE_COLOURS.get(rule, "C9"),
            markerfmt="o",
            basefmt=" ",
            label=f"{rule} ({int(sel.sum())})",
        )
    ax.set(
        xlabel=_time_label(result, time_unit),
        ylabel="solve",
        xlim=_span(result),
        yticks=[],
        ylim=(0, 1.4),
        title=f"solves, {result.name}: {int(result.triggered.sum())} of {len(k)}",
    )
    _legend(ax)


def rule_sides(ax, result, time_unit=None):
    """The two sides of the rule that decided each step (``result.trigger_sides``), on a
    symmetric log scale: the left side (solid) and the right side (dashed); a step whose left
    side passes its right side solved. Each left-side marker has its rule's colour
    (:data:`RULE_COLOURS`).

    The sides' units are the rule's: a bound on the cost increase against σ times the guaranteed
    decrease for (19)–(21) and ``measured_error``, the distance from r* against the quiet
    region's radius for ``quiet``, an error against its threshold for ``bound_exceeded``. Forced
    steps (``initial``, ``horizon_lapse``, ``periodic``) have no sides and are left out. A side
    ≤ 0 is drawn as it is, below the axis' linear band around 0 (its width is the smallest
    non-zero |side|, so every positive side lies on the log part): (21)'s left side is negative
    where L_Z_j·(L_f̂ʲ − 1)/(L_f̂ − 1) falls with j, and the rule then holds whatever its right
    side. Negative left sides also get a downward triangle (legend "left side < 0").

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axis to draw into.
    result : SimulationResult
        The run.
    time_unit : str, optional
        The unit of the system's ``dt`` (e.g. "s"), for the time axis' label.
    """
    sides = np.asarray(result.trigger_sides, dtype=float)
    t = result.time[: len(sides)]
    lhs, rhs = sides[:, 0], sides[:, 1]
    ax.plot(t, lhs, color="k", lw=1, label="left side: cost increase bound (or error, distance)", gid="lhs")
    ax.plot(t, rhs, color="k", ls="--", lw=1, label="right side: σ × guaranteed decrease (or threshold)", gid="rhs")
    rules = np.array(result.trigger_rules, dtype=object)
    for rule in dict.fromkeys(rules):
        sel = (rules == rule) & np.isfinite(lhs)
        if sel.any():
            ax.plot(t[sel], lhs[sel], "o", ms=3.5, color=RULE_COLOURS.get(rule, "C9"), label=rule, gid=f"lhs:{rule}")
    negative = np.isfinite(lhs) & (lhs < 0)
    if negative.any():
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.plot(t[negative], lhs[negative], "v", ms=5, mfc="none", color="k",
                label="left side < 0 (the rule holds)", gid="lhs:negative")  # fmt: skip
    magnitudes = np.abs(sides[np.isfinite(sides) & (sides != 0)])
    ax.set_yscale("symlog", linthresh=float(magnitudes.min()) if magnitudes.size else 1.0, linscale=0.3)
    _thin_ticks(ax)
    title = f"rule sides, {result.name}: a solve where left > right"
    ax.set(xlabel=_time_label(result, time_unit), ylabel="rule side (symlog)", xlim=_span(result), title=title)
    _legend(ax)


def prediction_error(ax, result, time_unit=None):
    """The measured prediction error e(k|s) = ‖x_k − x̂(k|s)‖, the disturbance bound in force (ε or
    γ, dashed) and the error the safety rule allows (dotted), on a log scale.

    The error is multi-step: x̂(k|s) is the plan's prediction j + 1 steps after its solve at s,
    so it grows along a plan and is 0 at a solve. The bound is on one-step errors
    ‖x_(k+1) − f̂(x_k, u_k)‖; it is drawn for scale, not as a limit of the error shown (Lemma 1's
    j-step radius is (L_f̂^j − 1)/(L_f̂ − 1) times it). The safety rule's threshold is the one
    the error is checked against.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axis to draw into.
    result : SimulationResult
        The run.
    time_unit : str, optional
        The unit of the system's ``dt`` (e.g. "s"), for the time axis' label.
    """
    t = result.time[: len(result.prediction_errors)]
    # An exact prediction (e = 0, as at a solve) has no place on a log scale: left out.
    e = np.where(result.prediction_errors > 0, result.prediction_errors, np.nan)
    ax.semilogy(t, e, label="e(k|s): multi-step error since the solve", gid="error")
    if np.any(np.isfinite(result.eps)):
        ax.semilogy(t, result.eps[: len(t)], "k--", lw=1, label="one-step bound in force (ε or γ)", gid="bound")
    allowed = getattr(result, "safety_threshold", None)
    if allowed is not None and np.any(np.isfinite(allowed) & (allowed > 0)):
        shown = np.where(allowed > 0, allowed, np.nan)[: len(t)]
        ax.semilogy(t, shown, color="C3", ls=":", lw=1, label="safety rule's threshold", gid="threshold")
    if allowed is not None and np.any(allowed[: len(t)] == 0):
        # a threshold of 0 has no place on a log scale: marked along the axis' bottom edge
        zero = allowed[: len(t)] == 0
        ax.plot(t[zero], np.full(int(zero.sum()), 0.02), "|", color="C3", ms=6, transform=ax.get_xaxis_transform(),
                label="safety threshold 0 (no error allowed)", gid="threshold:zero")  # fmt: skip
    ax.set(
        xlabel=_time_label(result, time_unit),
        ylabel="‖x − x̂‖",
        xlim=_span(result),
        title=f"prediction error, {result.name}: multi-step e(k|s) against the one-step bound",
    )
    _legend(ax)


def disturbance(ax, result, names=None, time_unit=None):
    """Each component of the true disturbance d_k = x_(k+1) − f(x_k, u_k) against the learner's
    prediction g(x_k, u_k) before its update (dashed).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axis to draw into.
    result : SimulationResult
        The run.
    time_unit : str, optional
        The unit of the system's ``dt`` (e.g. "s"), for the time axis' label.
    names : sequence of str, optional
        n labels (default d0, d1, …).
    """
    t, names = _series(result, result.disturbance, "d", names)
    for i in range(len(names)):
        (line,) = ax.plot(t, result.disturbance[:, i], lw=2, label=f"true {names[i]}")
        ax.plot(t, result.disturbance_predicted[:, i], "--", color=line.get_color(), label=f"predicted {names[i]}")
    ax.set(xlabel=_time_label(result, time_unit), ylabel="d, g", title=f"disturbance and its prediction, {result.name}")
    _legend(ax)


def _legend(ax) -> None:
    """The panel's legend beside it, right of the axes, so that it covers no data (the figure's
    constrained layout narrows the axes to make room)."""
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _time_label(result, time_unit=None):
    """The time axis' label: the time t = k·dt with the sample time where the system has one (in
    ``time_unit`` where given: etmpc does not know the system's), else the step k."""
    dt = getattr(result, "dt", None)
    if dt is None:
        return "step k"
    return f"t (dt = {dt:g})" if time_unit is None else f"t [{time_unit}] (dt = {dt:g} {time_unit})"


MAX_SYMLOG_TICKS = 9
"""Most labelled ticks on a symlog axis: one per decade on both sides of 0 piles labels up."""


def _thin_ticks(ax) -> None:
    """Has the y axis label at most MAX_SYMLOG_TICKS of its locator's ticks in view (0 and both
    ends among them), whatever the limits the figure ends with."""
    from matplotlib.ticker import Locator, NullLocator

    inner = ax.yaxis.get_major_locator()

    class Thinned(Locator):
        def __call__(self):
            lo, hi = sorted(self.axis.get_view_interval())
            ticks = [float(t) for t in inner() if lo <= t <= hi]
            if len(ticks) <= MAX_SYMLOG_TICKS:
                return ticks
            step = -(-len(ticks) // (MAX_SYMLOG_TICKS - 2))
            kept = set(ticks[::step]) | {ticks[0], ticks[-1]} | ({0.0} if 0.0 in ticks else set())
            return sorted(kept)

        def tick_values(self, vmin, vmax):
            return inner.tick_values(vmin, vmax)

    ax.yaxis.set_major_locator(Thinned())
    ax.yaxis.set_minor_locator(NullLocator())


def _span(result):
    """The run's time axis, from its first to its last state."""
    return float(result.time[0]), float(result.time[len(result.states) - 1])


MAX_STATES_PER_PANEL = 4
"""More states than this get a panel each in :func:`plot_result` (six states of mixed units on one
axis were unreadable), as do states whose magnitudes differ by more than 20×."""

#: Line styles that tell overlaid runs apart where their lines coincide.
_STYLES = ("-", "--", "-.", ":")


def _check_path(path) -> None:
    """A file name for ``savefig``, checked before a figure exists: matplotlib would write an
    empty name as a hidden ``.png``, a folder ``figs`` as ``figs.png`` beside it and ``.png`` as
    ``.png.png``. File objects (anything that is not a path) are left to matplotlib."""
    if path is None or not isinstance(path, (str, bytes, os.PathLike)):
        return
    text = os.fsdecode(os.fspath(path))
    if not text.strip():
        raise InvalidArgumentError("path: is empty; give a file name such as run.png")
    if os.path.isdir(text) or text.endswith(("/", os.sep)):
        raise InvalidArgumentError(
            f"path: {text!r} is a folder; give a file in it such as {os.path.join(text, 'run.png')!r}"
        )
    name = os.path.basename(text)
    if name.startswith(".") and "." not in name[1:]:
        raise InvalidArgumentError(
            f"path: {text!r} has no name before its suffix; give a file name such as {'run' + name!r}"
        )


def _pyplot(path):
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_result(result, path=None, state_names=None, input_names=None, time_unit=None):
    """One run on one figure: states, inputs, solves with their rules, the rules' two sides,
    prediction error against its bound and, where a learner ran, the disturbance against its
    prediction.

    Parameters
    ----------
    result : SimulationResult
        The run.
    path : str or os.PathLike, optional
        Write the figure there (the format by the suffix; ``.png`` is appended to a name without
        one) and close it. An empty path, a folder or a name that is only a suffix (``.png``) is
        an :class:`~etmpc.InvalidArgumentError`.
    state_names : sequence of str, optional
        n labels.
    input_names : sequence of str, optional
        m labels.
    time_unit : str, optional
        The unit of the system's ``dt`` (e.g. "s"), for the time axes' labels.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when no ``path`` is given: the states (one panel, or one per state where
        there are more than :data:`MAX_STATES_PER_PANEL` or their magnitudes differ by more than
        20×), inputs, solves, rule sides, prediction error and, after learning, the disturbance;
        each panel's legend beside it.
    """
    _check_path(path)
    n = result.states.shape[1]
    names = _names("x", n, state_names)
    _names("u", result.inputs.shape[1], input_names)  # checked before a figure exists
    plt = _pyplot(path)
    learned = bool(np.any(result.disturbance_predicted != 0))
    many = n > MAX_STATES_PER_PANEL
    rows = n if many or _different_scales(np.vstack([result.states, result.reference])) else 1
    panels = rows + (5 if learned else 4)
    heights = [1.6 if rows > 1 else 2.6] * rows + [2.6] * (panels - rows)
    fig, ax = plt.subplots(panels, 1, figsize=(9, sum(heights)), constrained_layout=True, height_ratios=heights)
    for i in range(rows):
        states(ax[i], result, names, which=[i] if rows > 1 else None, time_unit=time_unit)
    inputs(ax[rows], result, input_names, time_unit=time_unit)
    triggers(ax[rows + 1], result, time_unit=time_unit)
    rule_sides(ax[rows + 2], result, time_unit=time_unit)
    prediction_error(ax[rows + 3], result, time_unit=time_unit)
    if learned:
        disturbance(ax[rows + 4], result, [f"d({name})" for name in names], time_unit=time_unit)
    return _finish(fig, plt, path)


def _different_scales(values) -> bool:
    """Whether the columns' magnitudes differ by more than 20× (e.g. a concentration next to a
    temperature): then each gets its own panel, or the small ones would be flat lines."""
    size = np.nanmax(np.abs(values), axis=0)
    size = size[size > 0]
    return size.size > 1 and bool(size.max() > 20 * size.min())


def compare(results, path=None, state_names=None, input_names=None, time_unit=None):
    """Several runs overlaid: each state, each input and the cumulative number of solves, with
    each run's solves and closed-loop cost in the legend.

    Parameters
    ----------
    results : sequence of SimulationResult, or dict of them
        The runs (of one system: the first gives n, m and the reference), labelled by their
        ``name``, or by their keys when given as a dict.
    path : str or os.PathLike, optional
        Write the figure there and close it (checked as in :func:`plot_result`).
    state_names : sequence of str, optional
        n labels.
    input_names : sequence of str, optional
        m labels.
    time_unit : str, optional
        The unit of the runs' ``dt`` (e.g. "s"), for the time axis' label.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure (n + m + 1 panels) when no ``path`` is given.
    """
    _check_path(path)
    from collections.abc import Mapping

    from .simulation import SimulationResult

    if isinstance(results, SimulationResult):
        results = [results]
    names = [str(k) for k in results] if isinstance(results, Mapping) else None
    try:
        results = list(results.values()) if isinstance(results, Mapping) else list(results)
    except TypeError:
        raise InvalidArgumentError(f"results: give SimulationResults (a sequence or a dict), got {results!r}") from None
    if not results:
        raise InvalidArgumentError("results: give at least one SimulationResult")
    bad = [r for r in results if not isinstance(r, SimulationResult)]
    if bad:
        raise InvalidArgumentError(f"results: every entry must be a SimulationResult, got {type(bad[0]).__name__}")
    # matplotlib leaves a label starting with "_" out of the legend
    names = [n if not n.startswith("_") else " " + n for n in (names or [r.name for r in results])]
    n, m = results[0].states.shape[1], results[0].inputs.shape[1]
    xs, us = _names("x", n, state_names), _names("u", m, input_names)
    plt = _pyplot(path)
    fig, ax = plt.subplots(n + m + 1, 1, figsize=(9, 2.0 * (n + m + 1)), constrained_layout=True, sharex=True)
    for j, r in enumerate(results):
        label = f"{names[j]}: {int(r.triggered.sum())} solves, cost {r.summary()['closed_loop_cost']:.4g}"
        style = dict(color=f"C{j % 10}", ls=_STYLES[j % len(_STYLES)])
        for i in range(n):
            ax[i].plot(r.time[: len(r.states)], r.states[:, i], label=label if i == 0 else None, **style)
        for i in range(m):
            ax[n + i].step(r.time[: len(r.inputs)], r.inputs[:, i], where="post", **style)
        ax[-1].step(r.time[: len(r.triggered)], np.cumsum(r.triggered), where="post", **style)
    for i in range(n):
        ax[i].axhline(results[0].reference[i], color="k", ls=":", lw=1)
        ax[i].margins(y=0.1)
        ax[i].set(ylabel=xs[i])
    for i in range(m):
        ax[n + i].set(ylabel=us[i])
    labels = {_time_label(r, time_unit) for r in results}
    # runs of other sample times share the axis in their own times: no one dt describes it
    ax[-1].set(ylabel="solves", xlabel=labels.pop() if len(labels) == 1 else "t (each run's own dt)")
    ax[0].legend(fontsize=8)
    return _finish(fig, plt, path)


def _finish(fig, plt, path):
    if path is None:
        return fig
    try:
        fig.savefig(path, dpi=110)
    finally:  # a bad path or suffix must not leave the figure open
        plt.close(fig)
    return None
