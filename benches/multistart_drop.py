"""The multistart's early drop measured on the paper's OCP: which rules change the minimum found.

    python benches/multistart_drop.py [--extra N] [--compensated K] [--out FILE]

For each of compare.py's 68 paper-OCP cold starts (and `--extra` more random ones, seed 8),
`MPC.solve_multistart`'s default starting points (the cold start and the 4 input corners) are
solved to their ends one after the other (no drop): the reference; the first `--compensated`
of them again with the paper's pretrained LSSVR compensator (a second problem). Each rule
(after, slope_factor, margin, settled_contraction, settled_margin) of the core's early drop
(design note 22) is then run one start after the other (deterministic: the best finished plan
is known when each later start runs) and, where that loses nothing, in parallel. A rule
*loses* a problem where its plan's cost is above the reference's by more than 1e-9 relative.
Reported per rule: problems lost, SQP iterations summed over all starts (against the
reference's) and starts dropped; for the default rule and for no drop also the median wall
time of the whole multistart over the 68.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

import etmpc
from etmpc.experiments import paper

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare import median_time, paper_ocp_starts  # noqa: E402

OFF = 10**6  # `after` beyond max_iter: the "far above" rule off
RULES = [
    # far above only: (after, slope_factor, margin), the settled rule off
    *[(1, f, m, 0.0, 0.0) for f in (1.0, 3.0, 10.0) for m in (0.0, 0.05, 0.1, 0.2)],
    # settled elsewhere only: (settled_contraction, settled_margin)
    *[(OFF, 0.0, 0.0, c, m) for c in (0.1, 0.3) for m in (1e-6, 1e-3)],
    # both (the core's default: (1, 10.0, 0.1, 0.1, 1e-3))
    *[(1, f, m, 0.1, 1e-3) for f, m in ((3.0, 0.2), (10.0, 0.1))],
]


def run(extra: int, compensated: int, rules=RULES):
    s = paper.Setting()
    mpc = etmpc.MPC(etmpc.Unicycle(dt=s.dt), **s.mpc_options())
    r = np.array(s.reference)
    rng = np.random.default_rng(8)
    x0s = [np.array(x, float) for x in paper_ocp_starts(60)]
    x0s += [np.array([rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-np.pi, np.pi)]) for _ in range(extra)]
    # The paper's pretrained compensator (LSSVR on 400 samples of d), on the first starts
    Z, D = paper.pretraining_data(s)
    g = etmpc.LSSVR(gamma=0.2, c=1e4).fit(Z, D)._fitted()
    n_plain = len(x0s)
    x0s += x0s[:compensated]
    parts = [mpc._warm_parts(guess) for guess in mpc.input_corner_guesses()]

    def core(k, rule, parallel):
        comp = g if k >= n_plain else None
        return mpc._core.solve_multistart(
            x0s[k].tolist(), r.tolist(), parts, compensator=comp, early_drop=rule, parallel=parallel
        )

    ks = range(len(x0s))
    ref = [core(k, False, False) for k in ks]
    ref_iterations = sum(o["total_iterations"] for o in ref)
    rows = []
    for rule in rules:
        row = {"rule": list(rule)}
        for label, parallel in (("sequential", False), ("parallel", True)):
            if parallel and row["sequential"]["lost"]:
                continue  # only the rules that lose nothing one start after the other
            outs = [core(k, rule, parallel) for k in ks]
            lost = [i for i, (o, b) in enumerate(zip(outs, ref)) if o["cost"] > b["cost"] * (1 + 1e-9)]
            row[label] = {
                "lost": len(lost),
                "lost_in_paper_68": sum(i < 68 for i in lost),
                "lost_compensated": sum(i >= n_plain for i in lost),
                "lost_starts": lost[:10],
                "worst_loss_rel": max([(outs[i]["cost"] - ref[i]["cost"]) / ref[i]["cost"] for i in lost], default=0.0),
                "iterations_over_reference": sum(o["total_iterations"] for o in outs) / ref_iterations,
                "dropped": sum(o["dropped"] for o in outs),
            }
        rows.append(row)
    # Timed per start, the variants interleaved (one start's variants back to back), so that a
    # change of the machine's load between starts touches every variant alike.
    variants = {
        "no_drop_sequential": (False, False),
        "no_drop_parallel": (False, True),
        "default_sequential": (None, False),
        "default_parallel": (None, True),
    }
    times: dict[str, list[float]] = {k: [] for k in variants}
    time.sleep(0.3)
    for k in range(68):
        for label, (rule, parallel) in variants.items():
            times[label].append(median_time(lambda: core(k, rule, parallel), 5))
    timing = {label: float(np.median(t)) for label, t in times.items()}
    return {
        "starts": n_plain,
        "compensated_starts": compensated,
        "reference_iterations": ref_iterations,
        "median_seconds_paper_68": timing,
        "rules": rows,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--extra", type=int, default=100, help="random starts beyond compare.py's 68 (seed 8)")
    ap.add_argument(
        "--compensated", type=int, default=30, help="of those starts, solved again with the paper's compensator"
    )
    ap.add_argument("--out", help="also write the JSON to this file")
    args = ap.parse_args(argv)
    text = json.dumps(run(args.extra, args.compensated), indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
