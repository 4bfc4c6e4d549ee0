"""Beyond the paper: the four controllers over a grid of δ and random initial states and goals.

One task is one (δ, trial): a start/goal pair drawn from a generator seeded by ``(seed, trial)``
alone (so every δ sees the same pairs) and the four controllers' closed loops from it. Tasks
share no state, so the rows are the same whichever engine runs them and in whatever order.
``etmpc sweep`` runs :func:`run_sweep` and :func:`write`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .._arrays import check_count
from ..errors import InvalidArgumentError
from . import paper
from ._engine import check_engine, run_logged, write_csv

FIELDS = {
    "delta": float,
    "trial": int,
    "controller": str,
    "status": str,
    "triggers": int,
    "tracking_cost": float,
    "final_error": float,
    "input_variation": float,
    "solve_time_median_ms": float,
    "qp_failures": int,
    "x0": list,
    "reference": list,
    "closed_loop_cost": float,
    "safety_solves": int,
    "solve_iterations_median": float,
    "steps": int,
    "seed": int,
    "kappa": float,
    "sigma": float,
    "error": str,
}
"""The columns of ``sweep.csv`` and their types (``list`` columns hold JSON); a row of a failed
task has empty outcomes."""
MEANS = ("triggers", "tracking_cost", "final_error", "input_variation")
"""The outcomes averaged per controller and δ in the aggregate."""


def _start_goal(seed: int, trial: int):
    rng = np.random.default_rng([seed, trial])
    x0 = (*rng.uniform(-8, 8, 2), rng.uniform(-math.pi, math.pi))
    goal = (*rng.uniform(-8, 8, 2), rng.uniform(-math.pi, math.pi))
    return tuple(map(float, x0)), tuple(map(float, goal))


def _task(args):
    # plain numbers in, plain rows out: this tuple is all a worker receives
    delta, trial, seed, steps, kappa, sigma = args
    x0, goal = _start_goal(seed, trial)
    s = paper.Setting(delta=delta, x0=x0, reference=goal, steps=steps, sigma=sigma, seed=seed + trial)
    consts = paper.constants_for(s).with_kappa(kappa)
    rows = []
    for name in paper.CONTROLLERS:
        summ = paper.run_one(name, s, consts).summary()
        rows.append(
            {
                "delta": delta,
                "trial": trial,
                "controller": name,
                "x0": list(s.x0),
                "reference": list(s.reference),
                **summ,
            }
        )
    return rows


def _key(row_or_task) -> tuple:
    if isinstance(row_or_task, dict):
        r = row_or_task
        return (r["delta"], r["trial"], r["seed"], r["steps"], r["kappa"], r["sigma"])
    return tuple(row_or_task)


def _rows(task, value, error) -> list[dict]:
    """The CSV rows of one task: its four controllers' outcomes, or four failed rows."""
    delta, trial, seed, steps, kappa, sigma = task
    blank = dict.fromkeys(FIELDS)
    base = {"delta": delta, "trial": trial, "steps": steps, "seed": seed, "kappa": kappa, "sigma": sigma}
    if error is None:
        return [
            {
                **blank,
                **{
                    k: (v if v is None or FIELDS[k] in (str, list) else FIELDS[k](v))
                    for k, v in r.items()
                    if k in FIELDS
                },
                **base,
                "status": "ok",
                "error": "",
            }
            for r in value
        ]
    x0, goal = _start_goal(seed, trial)
    return [
        {
            **blank,
            **base,
            "controller": name,
            "x0": list(x0),
            "reference": list(goal),
            "status": "failed",
            "error": error,
        }
        for name in paper.CONTROLLERS
    ]


def _aggregate(rows, deltas) -> dict:
    aggregate: dict[str, dict] = {}
    for name in paper.CONTROLLERS:
        aggregate[name] = {}
        for d in deltas:
            sel = [r for r in rows if r["controller"] == name and r["delta"] == d and r["status"] == "ok"]
            aggregate[name][str(d)] = {k: float(np.mean([r[k] for r in sel])) if sel else None for k in MEANS}
            aggregate[name][str(d)]["n"] = len(sel)
    return aggregate


def run_sweep(
    deltas,
    trials: int = 3,
    steps: int = 60,
    jobs: int = 1,
    kappa: float | None = None,
    sigma: float = 0.5,
    seed: int = 0,
    progress: bool = True,
    executor=None,
    out=None,
    resume: bool = False,
):
    """The four controllers of :mod:`etmpc.experiments.paper` over ``deltas`` × ``trials`` random start/goal pairs.

    Parameters
    ----------
    deltas : sequence of float
        The plant's δ values (finite, > −0.9, no repeats).
    trials : int
        Start/goal pairs per δ; pair ``t`` is drawn from ``default_rng([seed, t])``.
    steps : int
        Closed-loop steps.
    jobs : int
        Without ``executor``: 1 runs the tasks in this process, more a local pool of worker processes.
    kappa : float, optional
        Scale on the L_Z_j; ``None`` calibrates it as the paper does (in this process, before the tasks).
    sigma : float
        σ of the trigger rules, in (0, 1).
    seed : int
        Seed of the start/goal pairs and of the pre-training data (``seed + trial``).
    progress : bool
        A tqdm bar over finished tasks.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Runs the tasks instead of ``jobs``: any executor (its futures must work with
        :func:`concurrent.futures.as_completed`) or a Dask client, whose tasks get
        ``retries=2``. Workers import etmpc themselves; each receives one tuple of numbers per task.
    out : path-like, optional
        A folder: each task's rows are appended to ``out/sweep.csv`` as it finishes, and the
        file is rewritten in task order at the end.
    resume : bool
        Keep the finished tasks of an earlier, interrupted run with the same parameters in
        ``out/sweep.csv`` and run only the others (failed tasks run again). Needs ``out``.

    Returns
    -------
    rows : list of dict
        Four rows per task (one per controller) in task order (δ, then trial), with the columns of
        :data:`FIELDS`; ``status`` is "ok" or "failed" (then ``error`` says why and outcomes are None).
    aggregate : dict
        ``{controller: {str(δ): {mean of each of MEANS over the ok rows (None if none), "n": rows}}}``.
    kappa : float
        The κ used.

    Raises
    ------
    InvalidArgumentError
        For a bad argument, or with ``resume`` a CSV of another run. A task that raises does not:
        it becomes failed rows.
    """
    deltas = [float(d) for d in deltas]
    if not deltas:
        raise InvalidArgumentError("deltas: is empty")
    if any(not math.isfinite(d) or d < -0.9 for d in deltas):
        raise InvalidArgumentError(f"deltas: must be finite and > -0.9, got {deltas}")
    if len(set(deltas)) != len(deltas):
        raise InvalidArgumentError(f"deltas: has repeated values, got {deltas}")
    check_count("trials", trials)
    check_count("steps", steps)
    check_count("seed", seed, least=0)
    if not 0 < sigma < 1:
        raise InvalidArgumentError(f"sigma: must lie in (0, 1), got {sigma}")
    if kappa is not None and not (math.isfinite(kappa) and kappa > 0):
        raise InvalidArgumentError(f"kappa: must be finite and > 0, got {kappa}")
    check_engine(executor, jobs)
    if resume and out is None:
        raise InvalidArgumentError("resume: needs out, the folder holding the interrupted run's sweep.csv")
    trials, steps, seed, sigma = int(trials), int(steps), int(seed), float(sigma)
    if kappa is None:
        kappa = paper.calibrate_kappa(paper.Setting(steps=steps, sigma=sigma))
    kappa = float(kappa)
    tasks = [(d, t, seed, steps, kappa, sigma) for d in deltas for t in range(trials)]
    order = {name: i for i, name in enumerate(paper.CONTROLLERS)}
    rows = run_logged(
        _task,
        tasks,
        _key,
        _rows,
        csv_path=None if out is None else Path(out) / "sweep.csv",
        fields=FIELDS,
        resume=resume,
        rows_per_task=len(paper.CONTROLLERS),
        row_order=lambda r: order[r["controller"]],
        controllers=paper.CONTROLLERS,
        executor=executor,
        jobs=jobs,
        progress=progress,
        desc="sweep",
    )
    return rows, _aggregate(rows, deltas), kappa


def failed_tasks(rows) -> list[dict]:
    """The failed tasks of a sweep's rows.

    Parameters
    ----------
    rows : list of dict
        As returned by :func:`run_sweep`.

    Returns
    -------
    list of dict
        ``[{"delta", "trial", "error"}, ...]``: one per failed task, in the rows' order.
    """
    seen, out = set(), []
    for r in rows:
        if r.get("status") == "failed" and (r["delta"], r["trial"]) not in seen:
            seen.add((r["delta"], r["trial"]))
            out.append({"delta": r["delta"], "trial": r["trial"], "error": r["error"]})
    return out


def write(rows, aggregate, kappa, out) -> None:
    """Writes a sweep's files.

    Parameters
    ----------
    rows, aggregate, kappa
        As returned by :func:`run_sweep`.
    out : str or os.PathLike
        The folder (created): ``sweep.csv`` (the rows), ``sweep.json`` (κ, the aggregate and the
        failed tasks) and ``sweep.png`` (mean triggers and tracking cost against δ).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "sweep.csv", FIELDS, rows)
    (out / "sweep.json").write_text(
        json.dumps({"kappa": kappa, "mean_by_delta": aggregate, "failed": failed_tasks(rows)}, indent=2) + "\n"
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def mean(v):
        return math.nan if v is None else v

    fig, ax = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for name, per in aggregate.items():
        ds = sorted(per, key=float)
        ax[0].plot([float(d) for d in ds], [mean(per[d]["triggers"]) for d in ds], "o-", label=name)
        ax[1].plot([float(d) for d in ds], [mean(per[d]["tracking_cost"]) for d in ds], "o-", label=name)
    ax[0].set(xlabel="δ", ylabel="triggers (mean)", title="event-triggering instants")
    ax[1].set(xlabel="δ", ylabel="Σ‖x − r*‖² (mean)", title="tracking cost")
    ax[0].legend(fontsize=8)
    fig.savefig(out / "sweep.png", dpi=110)
    plt.close(fig)
