"""The trade-off behind the paper's claim: closed-loop cost against the number of solves.

One κ mixes two effects: fewer solves, and a better model. Comparing the two event-triggered
controllers at one κ (the paper's experiment) therefore cannot say whether learning tracks
better for the same number of solves. Here both run over a grid of κ — from "horizon lapse
only" to "every step" — and a few σ, in the paper's setting; each controller's points of
(solves, closed-loop cost) and their lower-left front are the honest comparison.
"""

from __future__ import annotations

import json
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from . import bounds, paper
from .errors import InvalidArgumentError

#: κ from 1e-6 (only the horizon lapse triggers) to 1 (every step triggers), 19 values.
DEFAULT_KAPPAS = tuple(float(k) for k in np.logspace(-6, 0, 19))
DEFAULT_SIGMAS = (0.3, 0.5, 0.8)
EVENT_TRIGGERED = ("standard_etmpc", "lssvr_etmpc")


def _task(args):
    name, kappa, sigma, steps = args
    s = paper.Setting(steps=steps, sigma=sigma)
    consts = bounds.Constants(**{**paper._fields(paper.constants_for(s)), "kappa": kappa})
    summ = paper.run_one(name, s, consts).summary()
    return name, {"kappa": kappa, "sigma": sigma, "triggers": summ["triggers"],
                  "closed_loop_cost": summ["closed_loop_cost"], "tracking_cost": summ["tracking_cost"]}


def front(rows) -> list[dict]:
    """The rows no other row beats in both solves and closed-loop cost, by number of solves."""
    out, best = [], math.inf
    for r in sorted(rows, key=lambda r: (r["triggers"], r["closed_loop_cost"])):
        if r["closed_loop_cost"] < best:
            out.append(r)
            best = r["closed_loop_cost"]
    return out


def run_tradeoff(kappas=DEFAULT_KAPPAS, sigmas=DEFAULT_SIGMAS, steps: int = 60, jobs: int = 1, progress: bool = True) -> dict:
    """Both event-triggered controllers of the paper over κ × σ: ``{"controllers": {name: [{"kappa",
    "sigma", "triggers", "closed_loop_cost", "tracking_cost"}, ...]}, "fronts": {...}}``."""
    kappas, sigmas = [float(k) for k in kappas], [float(s) for s in sigmas]
    if not kappas or any(not (math.isfinite(k) and k > 0) for k in kappas):
        raise InvalidArgumentError(f"kappas: need finite values > 0, got {kappas}")
    if not sigmas or any(not 0 < s < 1 for s in sigmas):
        raise InvalidArgumentError(f"sigmas: need values in (0, 1), got {sigmas}")
    if jobs < 1:
        raise InvalidArgumentError(f"jobs: must be at least 1, got {jobs}")
    tasks = [(name, k, s, int(steps)) for name in EVENT_TRIGGERED for s in sigmas for k in kappas]
    if jobs == 1:
        it = map(_task, tasks)
        pool = None
    else:
        # "spawn": forking a process whose Rust worker threads already exist deadlocks the child.
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))
        it = pool.map(_task, tasks)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, total=len(tasks), desc="tradeoff")
    result: dict = {"controllers": {name: [] for name in EVENT_TRIGGERED}}
    for name, row in it:
        result["controllers"][name].append(row)
    if pool is not None:
        pool.shutdown()
    result["fronts"] = {name: front(rows) for name, rows in result["controllers"].items()}
    result["steps"] = int(steps)
    return result


def compare_fronts(result: dict) -> list[dict]:
    """For each number of solves reached on both fronts' range, the best closed-loop cost each
    controller reaches with at most that many solves."""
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
            ax.plot([r["triggers"] for r in sel], [r["closed_loop_cost"] for r in sel], markers[i % len(markers)],
                    color=f"C{c}", alpha=0.5, label=f"{name}, σ = {s}")
        f = result["fronts"][name]
        ax.step([r["triggers"] for r in f], [r["closed_loop_cost"] for r in f], where="post", color=f"C{c}", lw=2,
                label=f"{name}: front")
    ax.set(xlabel=f"solves in {result['steps']} steps", ylabel="closed-loop cost (the MPC's Q, R, P)",
           title="cost against solves, over κ and σ (paper's setting)")
    ax.legend(fontsize=7, ncol=2, loc="center right")
    fig.savefig(out / "tradeoff.png", dpi=110)
    plt.close(fig)
