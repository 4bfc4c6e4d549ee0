"""Wall time of one sweep in this process against the same sweep on a local Dask cluster, as JSON.

    python benches/dask_speedup.py [--workers 2] [--deltas 0,0.2,0.4,0.6,0.8] [--trials 4] [--steps 60]
                                   [--kappa K] [--quick] [--out FILE]

The default grid is 5 δ × 4 trials = 20 tasks of 4 closed loops each (80 closed loops of 60
steps). κ is calibrated once beforehand (untimed) unless given. The cluster is started and every
worker imports etmpc before the clock starts, as the in-process run has it imported too; the
startup is reported apart. The rows of both runs must be identical (but for the measured solve
times), or the script exits with 1. A benchmark, not a test: it keeps every core busy for a
while, so run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time


def untimed(rows):
    return [{k: v for k, v in r.items() if k != "solve_time_median_ms"} for r in rows]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2, help="Dask worker processes, one thread each (default: 2)")
    parser.add_argument(
        "--deltas", default="0,0.2,0.4,0.6,0.8", help="comma-separated δ values (default: 0,0.2,0.4,0.6,0.8)"
    )
    parser.add_argument("--trials", type=int, default=4, help="start/goal pairs per δ (default: 4)")
    parser.add_argument("--steps", type=int, default=60, help="closed-loop steps (default: 60)")
    parser.add_argument("--kappa", type=float, default=None, help="κ (default: the paper's calibration, untimed)")
    parser.add_argument(
        "--quick", action="store_true", help="a tiny grid (2 δ × 2 trials, 10 steps) to check the script runs"
    )
    parser.add_argument("--out", default=None, help="also write the JSON to this file")
    args = parser.parse_args(argv)
    if args.quick:
        args.deltas, args.trials, args.steps = "0,0.6", 2, 10

    from distributed import Client, LocalCluster

    import etmpc
    from etmpc.experiments import paper, sweep

    deltas = [float(d) for d in args.deltas.split(",") if d.strip()]
    kappa = args.kappa
    if kappa is None:
        kappa = paper.calibrate_kappa(paper.Setting(steps=args.steps))
    grid = {"deltas": deltas, "trials": args.trials, "steps": args.steps, "kappa": kappa, "progress": False}

    t0 = time.perf_counter()
    serial, _, _ = sweep.run_sweep(**grid)
    serial_seconds = time.perf_counter() - t0

    t0 = time.perf_counter()
    with (
        LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        client.run(lambda: __import__("etmpc.experiments.sweep"))
        startup_seconds = time.perf_counter() - t0
        t0 = time.perf_counter()
        remote, _, _ = sweep.run_sweep(**grid, executor=client)
        dask_seconds = time.perf_counter() - t0

    identical = untimed(serial) == untimed(remote)
    report = {
        "grid": {"deltas": deltas, "trials": args.trials, "steps": args.steps, "kappa": kappa},
        "tasks": len(deltas) * args.trials,
        "closed_loops": len(serial),
        "workers": args.workers,
        "in_process_seconds": round(serial_seconds, 3),
        "dask_seconds": round(dask_seconds, 3),
        "speedup": round(serial_seconds / dask_seconds, 3),
        "cluster_startup_seconds": round(startup_seconds, 3),
        "rows_identical": identical,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "etmpc": etmpc.__version__,
        "distributed": sys.modules["distributed"].__version__,
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
