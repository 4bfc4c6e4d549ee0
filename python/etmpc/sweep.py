"""Beyond the paper: the four controllers over a grid of δ and random initial states and goals."""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from . import bounds, paper
from .errors import InvalidArgumentError


def _task(args):
    delta, trial, seed, steps, kappa, sigma = args
    rng = np.random.default_rng([seed, trial])
    x0 = (*rng.uniform(-8, 8, 2), rng.uniform(-math.pi, math.pi))
    goal = (*rng.uniform(-8, 8, 2), rng.uniform(-math.pi, math.pi))
    s = paper.Setting(delta=delta, x0=tuple(map(float, x0)), reference=tuple(map(float, goal)), steps=steps,
                      sigma=sigma, seed=seed + trial)
    consts = bounds.Constants(**{**paper._fields(paper.constants_for(s)), "kappa": kappa})
    rows = []
    for name in paper.CONTROLLERS:
        summ = paper.run_one(name, s, consts).summary()
        rows.append({"delta": delta, "trial": trial, "controller": name,
                     "x0": list(s.x0), "reference": list(s.reference), **summ})
    return rows


def run_sweep(deltas, trials: int = 3, steps: int = 60, jobs: int = 1, kappa: float | None = None,
              sigma: float = 0.5, seed: int = 0, progress: bool = True):
    """Returns (rows, aggregate, kappa). κ defaults to the paper's calibration (δ = 0.4)."""
    deltas = [float(d) for d in deltas]
    if not deltas:
        raise InvalidArgumentError("deltas: is empty")
    if any(not math.isfinite(d) or d < -0.9 for d in deltas):
        raise InvalidArgumentError(f"deltas: must be finite and > -0.9, got {deltas}")
    if trials < 1:
        raise InvalidArgumentError(f"trials: must be at least 1, got {trials}")
    if jobs < 1:
        raise InvalidArgumentError(f"jobs: must be at least 1, got {jobs}")
    if kappa is None:
        kappa = paper.calibrate_kappa(paper.Setting(steps=steps, sigma=sigma))
    tasks = [(d, t, seed, steps, kappa, sigma) for d in deltas for t in range(trials)]
    rows = []
    if jobs == 1:
        it = map(_task, tasks)
    else:
        # "spawn": forking a process whose Rust worker threads already exist deadlocks the child.
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))
        it = pool.map(_task, tasks)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, total=len(tasks), desc="sweep")
    for r in it:
        rows.extend(r)
    if jobs > 1:
        pool.shutdown()
    aggregate = {}
    for name in paper.CONTROLLERS:
        aggregate[name] = {}
        for d in deltas:
            sel = [r for r in rows if r["controller"] == name and r["delta"] == d]
            aggregate[name][str(d)] = {k: float(np.mean([r[k] for r in sel])) for k in
                                       ("triggers", "tracking_cost", "final_error", "input_variation")}
    return rows, aggregate, kappa


def write(rows, aggregate, kappa, out) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keys = ["delta", "trial", "controller", "triggers", "tracking_cost", "final_error", "input_variation",
            "solve_time_median_ms", "qp_failures", "x0", "reference"]
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in keys})
    (out / "sweep.json").write_text(json.dumps({"kappa": kappa, "mean_by_delta": aggregate}, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for name, per in aggregate.items():
        ds = sorted(per, key=float)
        ax[0].plot([float(d) for d in ds], [per[d]["triggers"] for d in ds], "o-", label=name)
        ax[1].plot([float(d) for d in ds], [per[d]["tracking_cost"] for d in ds], "o-", label=name)
    ax[0].set(xlabel="δ", ylabel="triggers (mean)", title="event-triggering instants")
    ax[1].set(xlabel="δ", ylabel="Σ‖x − r*‖² (mean)", title="tracking cost")
    ax[0].legend(fontsize=8)
    fig.savefig(out / "sweep.png", dpi=110)
    plt.close(fig)

