"""The trade-off behind the paper's claim: closed-loop cost against the number of solves.

One κ mixes two effects: fewer solves, and a better model. Comparing the two event-triggered
controllers at one κ (the paper's experiment) therefore cannot say whether learning tracks
better for the same number of solves. Here both run over a grid of κ — from "horizon lapse
only" to "every step" — and a few σ, in the paper's setting; each controller's points of
(solves, closed-loop cost) and their lower-left front are the honest comparison. ``etmpc
tradeoff`` runs :func:`run_tradeoff`, :func:`write` and prints :func:`compare_fronts`.

Examples
--------
The front and its comparison need no runs:

>>> from etmpc.experiments import tradeoff
>>> rows = [{"triggers": 3, "closed_loop_cost": 10.0}, {"triggers": 5, "closed_loop_cost": 12.0},
...         {"triggers": 6, "closed_loop_cost": 8.0}]
>>> [r["triggers"] for r in tradeoff.front(rows)]     # (5, 12) is beaten by (3, 10)
[3, 6]
>>> result = {"fronts": {"a": tradeoff.front(rows), "b": [{"triggers": 4, "closed_loop_cost": 9.0}]}}
>>> tradeoff.compare_fronts(result)[1]
{'max_triggers': 4, 'a': 10.0, 'b': 9.0}
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .._arrays import check_count
from ..calibrate import front
from ..errors import InvalidArgumentError
from . import paper
from ._engine import check_engine, run_logged

DEFAULT_KAPPAS = tuple(float(k) for k in np.logspace(-6, 0, 19))
"""κ from 1e-6 (only the horizon lapse triggers) to 1 (every step triggers), 19 values."""
DEFAULT_SIGMAS = (0.3, 0.5, 0.8)
"""The σ of the default trade-off."""
EVENT_TRIGGERED = ("standard_etmpc", "lssvr_etmpc")
"""The controllers compared (the names of :data:`etmpc.experiments.paper.CONTROLLERS`)."""

FIELDS = {
    "controller": str,
    "kappa": float,
    "sigma": float,
    "steps": int,
    "status": str,
    "triggers": int,
    "closed_loop_cost": float,
    "tracking_cost": float,
    "error": str,
}
"""The columns of ``tradeoff.csv`` and their types; a row of a failed task has empty outcomes."""
OUTCOMES = ("triggers", "closed_loop_cost", "tracking_cost")
"""The outcomes of each (controller, κ, σ) task."""


def _task(args):
    # plain numbers in, plain numbers out: this tuple is all a worker receives
    name, kappa, sigma, steps = args
    s = paper.Setting(steps=steps, sigma=sigma)
    consts = paper.constants_for(s).with_kappa(kappa)
    summ = paper.run_one(name, s, consts).summary()
    return name, {
        "kappa": kappa,
        "sigma": sigma,
        "triggers": summ["triggers"],
        "closed_loop_cost": summ["closed_loop_cost"],
        "tracking_cost": summ["tracking_cost"],
    }


def _key(row_or_task) -> tuple:
    if isinstance(row_or_task, dict):
        r = row_or_task
        return (r["controller"], r["kappa"], r["sigma"], r["steps"])
    return tuple(row_or_task)


def _row(task, value, error) -> dict:
    name, kappa, sigma, steps = task
    row = {**dict.fromkeys(FIELDS), "controller": name, "kappa": kappa, "sigma": sigma, "steps": steps}
    if error is not None:
        return {**row, "status": "failed", "error": error}
    return {**row, **{k: FIELDS[k](value[1][k]) for k in OUTCOMES}, "status": "ok", "error": ""}


def run_tradeoff(
    kappas=DEFAULT_KAPPAS,
    sigmas=DEFAULT_SIGMAS,
    steps: int = 60,
    jobs: int = 1,
    progress: bool = True,
    executor=None,
    out=None,
    resume: bool = False,
) -> dict:
    """Both event-triggered controllers of the paper over κ × σ, one task per (controller, κ, σ).

    Parameters
    ----------
    kappas : sequence of float
        Scales on the L_Z_j (finite, > 0, no repeats).
    sigmas : sequence of float
        σ of the trigger rules, in (0, 1), no repeats.
    steps : int
        Closed-loop steps.
    jobs : int
        Without ``executor``: 1 runs the tasks in this process, more a local pool of worker processes.
    progress : bool
        A tqdm bar over finished tasks.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Runs the tasks instead of ``jobs`` (see :func:`etmpc.experiments.sweep.run_sweep`).
    out : path-like, optional
        A folder: each task's row is appended to ``out/tradeoff.csv`` as it finishes, and the
        file is rewritten in task order at the end.
    resume : bool
        Keep the finished tasks of an earlier, interrupted run with the same parameters in
        ``out/tradeoff.csv`` and run only the others (failed tasks run again). Needs ``out``.

    Returns
    -------
    dict
        ``{"controllers": {name: [{"kappa", "sigma", "triggers", "closed_loop_cost",
        "tracking_cost"}, ...]}, "fronts": {name: front(rows)}, "failed": [{"controller",
        "kappa", "sigma", "error"}, ...], "steps": steps}``, rows in task order (σ, then κ);
        failed tasks are only in ``"failed"``.

    Raises
    ------
    InvalidArgumentError
        For a bad argument, or with ``resume`` a CSV of another run. A task that raises does not:
        it becomes a failed row.
    """
    kappas, sigmas = [float(k) for k in kappas], [float(s) for s in sigmas]
    if not kappas or any(not (math.isfinite(k) and k > 0) for k in kappas):
        raise InvalidArgumentError(f"kappas: need finite values > 0, got {kappas}")
    if len(set(kappas)) != len(kappas):
        raise InvalidArgumentError(f"kappas: has repeated values, got {kappas}")
    if not sigmas or any(not 0 < s < 1 for s in sigmas):
        raise InvalidArgumentError(f"sigmas: need values in (0, 1), got {sigmas}")
    if len(set(sigmas)) != len(sigmas):
        raise InvalidArgumentError(f"sigmas: has repeated values, got {sigmas}")
    check_count("steps", steps)
    check_engine(executor, jobs)
    if resume and out is None:
        raise InvalidArgumentError("resume: needs out, the folder holding the interrupted run's tradeoff.csv")
    tasks = [(name, k, s, int(steps)) for name in EVENT_TRIGGERED for s in sigmas for k in kappas]
    rows = run_logged(
        _task,
        tasks,
        _key,
        lambda task, value, error: [_row(task, value, error)],
        csv_path=None if out is None else Path(out) / "tradeoff.csv",
        fields=FIELDS,
        resume=resume,
        rows_per_task=1,
        controllers=EVENT_TRIGGERED,
        executor=executor,
        jobs=jobs,
        progress=progress,
        desc="tradeoff",
    )
    result: dict = {"controllers": {name: [] for name in EVENT_TRIGGERED}, "failed": []}
    for r in rows:
        if r["status"] == "ok":
            result["controllers"][r["controller"]].append({k: r[k] for k in ("kappa", "sigma", *OUTCOMES)})
        else:
            result["failed"].append({k: r[k] for k in ("controller", "kappa", "sigma", "error")})
    result["fronts"] = {name: front(rows) for name, rows in result["controllers"].items()}
    result["steps"] = int(steps)
    return result


def compare_fronts(result: dict) -> list[dict]:
    """The best closed-loop cost each controller reaches with at most n solves, for each n on a front.

    Parameters
    ----------
    result : dict
        As returned by :func:`run_tradeoff` (only ``"fronts"`` is read).

    Returns
    -------
    list of dict
        ``{"max_triggers": n, name: best cost (NaN if none), ...}`` by n.
    """
    fronts = result["fronts"]
    counts = sorted({r["triggers"] for rows in fronts.values() for r in rows})
    out = []
    for n in counts:
        best = {}
        for name, rows in fronts.items():
            costs = [r["closed_loop_cost"] for r in rows if r["triggers"] <= n]
            best[name] = min(costs) if costs else math.nan
        out.append({"max_triggers": n, **best})
    return out


def write(result: dict, out) -> None:
    """Writes a trade-off's files.

    Parameters
    ----------
    result : dict
        As returned by :func:`run_tradeoff`.
    out : str or os.PathLike
        The folder (created): ``tradeoff.json`` (the result) and ``tradeoff.png`` (cost against
        solves with each controller's front); ``tradeoff.csv`` is :func:`run_tradeoff`'s.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tradeoff.json").write_text(json.dumps(result, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    markers = "osd^v<>"
    for c, (name, rows) in enumerate(result["controllers"].items()):
        sigmas = sorted({r["sigma"] for r in rows})
        for i, s in enumerate(sigmas):
            sel = [r for r in rows if r["sigma"] == s]
            ax.plot(
                [r["triggers"] for r in sel],
                [r["closed_loop_cost"] for r in sel],
                markers[i % len(markers)],
                color=f"C{c}",
                alpha=0.5,
                label=f"{name}, σ = {s}",
            )
        f = result["fronts"][name]
        ax.step(
            [r["triggers"] for r in f],
            [r["closed_loop_cost"] for r in f],
            where="post",
            color=f"C{c}",
            lw=2,
            label=f"{name}: front",
        )
    ax.set(
        xlabel=f"solves in {result['steps']} steps",
        ylabel="closed-loop cost (the MPC's Q, R, P)",
        title="cost against solves, over κ and σ (paper's setting)",
    )
    ax.legend(fontsize=7, ncol=2, loc="center right")
    fig.savefig(out / "tradeoff.png", dpi=110)
    plt.close(fig)
