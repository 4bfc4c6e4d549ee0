"""Side-by-side timings of etmpc's LSSVR against its peers, in one run, printed as JSON ratios.

    python benches/compare.py [--quick] [--out FILE]

Peers: scipy (RBF kernel matrix by cdist + exp, then cho_factor / cho_solve for the same bordered
system), scikit-learn's KernelRidge (fit, and predict of one row), and a refit of the window for
the sliding-window step. Every figure is the median of repeated calls; each method is timed in a
block of its own after a pause, because OpenBLAS worker threads keep spinning for a while after a
call and would otherwise take one of the two cores from whichever method runs next.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np
import scipy
import scipy.linalg
import sklearn
from scipy.spatial.distance import cdist
from sklearn.kernel_ridge import KernelRidge

import etmpc

D, M, GAMMA, C = 5, 3, 0.5, 1e3
PAUSE = 0.3  # seconds between blocks, for spinning BLAS threads to park


def median_time(fn, repeats: int, inner: int = 1) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return float(np.median(times))


def scipy_fit(X, Y):
    """The same LSSVR solve written with scipy: K + I/c, one Cholesky, the bias trick."""
    H = np.exp(-GAMMA * cdist(X, X, "sqeuclidean"))
    H[np.diag_indices_from(H)] += 1.0 / C
    f = scipy.linalg.cho_factor(H, lower=True, check_finite=False)
    eta = scipy.linalg.cho_solve(f, np.ones(len(X)), check_finite=False)
    nu = scipy.linalg.cho_solve(f, Y, check_finite=False)
    b = nu.sum(0) / eta.sum()
    return nu - np.outer(eta, b), b


def bench_fit(rng, n, repeats):
    X, Y = rng.uniform(-2, 2, (n, D)), rng.normal(size=(n, M))
    ours = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False)
    kr = KernelRidge(kernel="rbf", gamma=GAMMA, alpha=1.0 / C)
    # same answer first: the scipy solve is the oracle of the comparison
    a_ref, b_ref = scipy_fit(X, Y)
    ours.fit(X, Y)
    err = float(np.max(np.abs(ours.alpha_ - a_ref)) / np.max(np.abs(a_ref)))
    med = {}
    for name, fn in (("etmpc", lambda: ours.fit(X, Y)), ("scipy", lambda: scipy_fit(X, Y)), ("sklearn", lambda: kr.fit(X, Y))):
        time.sleep(PAUSE)
        fn()
        med[name] = median_time(fn, repeats)
    return {
        "l": n,
        "seconds": med,
        "etmpc_over_scipy": med["etmpc"] / med["scipy"],
        "sklearn_over_etmpc": med["sklearn"] / med["etmpc"],
        "alpha_rel_diff_vs_scipy": err,
    }


def bench_window(rng, w, steps):
    X, Y = rng.uniform(-2, 2, (w + steps, D)), rng.normal(size=(w + steps, M))
    online = etmpc.OnlineLSSVR(window=w, gamma=GAMMA, c=C)
    online.extend(X[:w], Y[:w])
    refit = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False)
    upd = []
    for i in range(w, w + steps):
        t0 = time.perf_counter()
        online.update(X[i], Y[i])
        upd.append(time.perf_counter() - t0)
    windows = [slice(i + 1 - w, i + 1) for i in range(w, w + steps, max(1, steps // 20))]
    time.sleep(PAUSE)
    ref = [median_time(lambda: refit.fit(X[win], Y[win]), 1) for win in windows]
    time.sleep(PAUSE)
    ref_scipy = [median_time(lambda: scipy_fit(X[win], Y[win]), 1) for win in windows]
    fresh = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False).fit(X[-w:], Y[-w:])
    err = float(np.max(np.abs(online.alpha_ - fresh.alpha_)) / np.max(np.abs(fresh.alpha_)))
    med = {"update": float(np.median(upd)), "refit_etmpc": float(np.median(ref)), "refit_scipy": float(np.median(ref_scipy))}
    return {
        "window": w,
        "seconds": med,
        "refit_over_update": med["refit_etmpc"] / med["update"],
        "scipy_refit_over_update": med["refit_scipy"] / med["update"],
        "refactors": online.n_refactors_,
        "alpha_rel_diff_vs_fresh_fit": err,
    }


def bench_predict_one(rng, n, repeats):
    X, Y = rng.uniform(-2, 2, (n, D)), rng.normal(size=(n, M))
    ours = etmpc.LSSVR(gamma=GAMMA, c=C, standardize=False).fit(X, Y)
    kr = KernelRidge(kernel="rbf", gamma=GAMMA, alpha=1.0 / C).fit(X, Y)
    x = rng.uniform(-2, 2, D)
    row = x[None, :]
    t_ours = median_time(lambda: ours.predict_one(x), repeats, 200)
    time.sleep(PAUSE)
    t_sk = median_time(lambda: kr.predict(row), repeats, 20)
    return {"l": n, "seconds": {"etmpc": t_ours, "sklearn": t_sk}, "sklearn_over_etmpc": t_sk / t_ours}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    ap.add_argument("--out", help="also write the JSON to this file")
    args = ap.parse_args(argv)
    rep = 3 if args.quick else 9
    rng = np.random.default_rng(0)
    try:
        from threadpoolctl import threadpool_info

        blas = [{k: i.get(k) for k in ("internal_api", "num_threads", "architecture")} for i in threadpool_info()]
    except ImportError:
        blas = None
    result = {
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "sklearn": sklearn.__version__,
            "etmpc": etmpc.__version__,
            "blas": blas,
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        },
        "fit": [bench_fit(rng, n, rep) for n in (500, 2000)],
        "window_step": [bench_window(rng, w, 40 if args.quick else 200) for w in (500, 2000)],
        "predict_one": [bench_predict_one(rng, n, rep) for n in (500, 2000)],
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
