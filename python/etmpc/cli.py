"""The `etmpc` command line."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict

from . import __version__
from .errors import EtmpcError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _demo(args) -> int:
    from . import demo

    if args.window < 2:
        print("etmpc demo: error: --window must be at least 2", file=sys.stderr)
        return 2
    s = demo.run(samples=args.samples, seed=args.seed, window=args.window, out=args.out)
    if args.json:
        print(json.dumps(asdict(s), indent=2))
        return 0
    print(f"LSSVR compensator for d = {s.delta}·v·T·cos θ (T = {s.dt}), {s.samples} samples, seed {s.seed}")
    rows = [
        ("tuned gamma, c (LOO)", f"{s.gamma:g}, {s.c:g}"),
        ("tune + fit time", f"{s.fit_seconds * 1e3:.1f} ms"),
        ("max |d| over the boxes", f"{s.disturbance_max_abs:.4f}"),
        ("test RMSE (2000 points)", f"{s.test_rmse:.2e}"),
        ("test max |g − d|", f"{s.test_max_abs_error:.2e}"),
        ("leave-one-out RMSE", f"{s.loo_rmse:.2e}"),
        ("Lipschitz bound L_g", f"{s.lipschitz_bound:.3g}"),
        ("sampled max ‖∂g/∂z‖", f"{s.sampled_max_jacobian_norm:.3g}"),
        ("predict_one latency", f"{s.predict_one_microseconds:.1f} µs"),
        (f"OnlineLSSVR (W = {s.online_window}) test RMSE", f"{s.online_test_rmse:.2e}"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    if args.out:
        print(f"wrote {args.out}/compensator.png and {args.out}/summary.json")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="etmpc", description="Learning-aided event-triggered MPC.")
    parser.add_argument("--version", action="version", version=f"etmpc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="fit the LSSVR compensator to the paper's disturbance and report its error")
    p.add_argument("--out", default="results", help="folder for compensator.png and summary.json (default: results)")
    p.add_argument("--samples", type=_positive_int, default=400, help="training samples (default: 400)")
    p.add_argument("--window", type=int, default=200, help="OnlineLSSVR window (default: 200)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_demo)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except EtmpcError as exc:
        print(f"etmpc {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
