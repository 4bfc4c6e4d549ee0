"""The ``etmpc`` command line: ``etmpc paper``, ``etmpc tradeoff``, ``etmpc sweep`` and ``etmpc demo``.

Argument parsing only: each subcommand calls the function of :mod:`etmpc.experiments.paper`,
:mod:`etmpc.experiments.tradeoff`, :mod:`etmpc.experiments.sweep` or :mod:`etmpc.experiments.demo`
and prints a table (or JSON with ``--json``). ``etmpc <command> --help`` lists the options.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from dataclasses import asdict
from pathlib import Path

from . import __version__
from .errors import EtmpcError, InvalidArgumentError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    if value > MAX_COUNT:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_COUNT}, got {value}")
    return value


MAX_COUNT = 1_000_000
"""The largest --steps, --samples, --trials or --jobs taken (beyond it a run would not end)."""


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"must lie in 0 … 2**63 − 1, got {value}")
    return value


def _demo(args) -> int:
    from .experiments import demo

    if args.window < 2:
        print("etmpc demo: error: --window must be at least 2", file=sys.stderr)
        return 2
    _check_out(args.out)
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


def _print_table(summary: dict) -> None:
    cols = ("triggers", "tracking_cost", "final_error", "input_variation", "solve_time_median_ms")
    heads = ("triggers", "tracking cost", "final error", "input variation", "median solve [ms]")
    width = max(len(n) for n in summary["controllers"])
    print(f"  {'controller':<{width}}  " + "  ".join(f"{h:>17}" for h in heads))
    for name, row in summary["controllers"].items():
        cells = [f"{row['triggers']:>17d}"] + [f"{row[c]:>17.4g}" for c in cols[1:]]
        print(f"  {name:<{width}}  " + "  ".join(cells))


def _paper(args) -> int:
    from .experiments import paper

    _check_out(args.out)
    summary, results = paper.run_paper(
        steps=args.steps,
        kappa=args.kappa,
        sigma=args.sigma,
        progress=args.progress,
        safety=not args.no_safety,
        quiet=not args.no_quiet,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    paper.figure(results, out / "figure1.png")
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    c = summary["constants"]
    print(
        f"Paper experiment (Section VI): unicycle, δ = {summary['setting']['delta']}, {summary['steps']} steps, "
        f"N = {summary['setting']['horizon']}, T = {summary['setting']['dt']}"
    )
    print(
        f"  constants: L_f = {c['lf']:.4f} (exact), L_g = {c['lg']:.4f} (sampled), L_f̂ = {c['lfhat']:.4f}, "
        f"L_V = {c['lv']:.3f}, L_c = {c['lc']:.3f}, α = {c['alpha']}, w = {c['w']}, σ = {summary['setting']['sigma']}"
    )
    how = (
        f"calibrated so that standard_etmpc triggers ≈ {c['kappa_target_triggers']}"
        if c["kappa_calibrated"]
        else "given"
    )
    print(
        f"  κ = {c['kappa']:.4g} ({how}); κ·L_Z_0 = {c['lz'][0]:.4g}, κ·L_Z_(N−1) = {c['lz'][-1]:.4g};"
        f" γ = {c['gamma_d']:.4g}"
    )
    _print_table(summary)
    print(f"wrote {out / 'figure1.png'} and {out / 'summary.json'} in {summary['wall_seconds']:.2f} s")
    return 0


def _default_kappas():
    from .experiments.tradeoff import DEFAULT_KAPPAS

    return DEFAULT_KAPPAS


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _connect(args):
    """The Dask client for ``--scheduler``, or None; argument errors come before any connection."""
    if args.scheduler is None:
        return None
    target = args.scheduler.strip()
    if not target:
        raise InvalidArgumentError("--scheduler: is empty; give an address (tcp://host:8786) or a scheduler JSON file")
    try:
        import distributed
    except ImportError:
        raise InvalidArgumentError(
            "--scheduler: needs dask.distributed, which is not installed; pip install 'etmpc[dask]'"
        ) from None
    is_file = Path(target).is_file()
    if not is_file and "://" not in target and target.endswith(".json"):
        raise InvalidArgumentError(f"--scheduler: no scheduler file {target!r}")
    if is_file:
        # Client(scheduler_file=...) retries a file without an address and then fails obscurely
        try:
            info = json.loads(Path(target).read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise InvalidArgumentError(f"--scheduler: cannot read the scheduler file {target!r} ({exc})") from None
        if not isinstance(info, dict) or not isinstance(info.get("address"), str):
            raise InvalidArgumentError(f'--scheduler: {target!r} is not a scheduler file (no "address")')
    address = info["address"] if is_file else target
    try:
        # distributed.Client's own timeout does not cover the handshake: an address that accepts
        # and never answers would hang it. The probe says whether a scheduler answers in time.
        _probe_scheduler(distributed, address)
        if is_file:
            return distributed.Client(scheduler_file=target, timeout=CONNECT_TIMEOUT)
        return distributed.Client(target, timeout=CONNECT_TIMEOUT)
    except Exception as exc:  # noqa: BLE001
        # Refused or timed out (OSError), a malformed address (ValueError), and whatever a service
        # that is not a Dask scheduler makes the handshake raise (e.g. a MemoryError for frame
        # lengths read from an HTTP reply): all one usage error.
        if isinstance(exc, OSError) and exc.strerror:
            reason = exc.strerror
        elif isinstance(exc, (TimeoutError, _NotAScheduler)):
            reason = str(exc)
        else:
            reason = f"{type(exc).__name__}: {' '.join(str(exc).split())}".rstrip(": ")
        raise InvalidArgumentError(
            f"--scheduler: cannot connect to a Dask scheduler at {address!r} ({reason})"
        ) from None


@contextlib.contextmanager
def _engine(args):
    """The task engine's arguments shared by ``etmpc sweep`` and ``etmpc tradeoff`` (the Dask
    client for ``--scheduler`` among them, closed when the block ends)."""
    client = _connect(args)
    try:
        yield {"jobs": args.jobs, "progress": not args.json, "executor": client, "out": args.out, "resume": args.resume}
    finally:
        if client is not None:
            client.close()


class _NotAScheduler(ValueError):
    """What answers at a ``--scheduler`` address is not a Dask scheduler."""


CONNECT_TIMEOUT = 10.0
"""Seconds ``--scheduler`` waits for a Dask scheduler to answer: a refused port, an address that
accepts but never answers, or a service that is not Dask fails within about this long."""


def _probe_scheduler(distributed, address: str) -> None:
    """Connects to ``address`` and asks who answers, all within :data:`CONNECT_TIMEOUT`; raises
    what went wrong (TimeoutError, OSError, ...) or :class:`_NotAScheduler`."""
    import asyncio
    import threading

    from distributed.comm import connect, parse_address, parse_host_port

    scheme, location = parse_address(address)
    if scheme in ("tcp", "tls"):
        # distributed retries a refused connection until its timeout (for a scheduler that is
        # still starting); a port nobody listens on is said at once
        import socket

        with socket.create_connection(parse_host_port(location), timeout=CONNECT_TIMEOUT):
            pass

    async def ask():
        from distributed.security import Security

        args = Security().get_connection_args("client")
        comm = await connect(address, timeout=CONNECT_TIMEOUT, **args)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    async def bounded():
        try:
            return await asyncio.wait_for(ask(), CONNECT_TIMEOUT)
        except asyncio.TimeoutError:
            raise TimeoutError(f"no answer within {CONNECT_TIMEOUT:g} s") from None
        except OSError:
            raise
        except Exception as exc:  # what decoding a reply that is not Dask's protocol raises
            raise _NotAScheduler(
                f"its reply is not in Dask's protocol; decoding it raised {type(exc).__name__}"
            ) from None

    outcome: list = []

    def run():  # a thread of its own: the caller may be inside a running event loop
        try:
            outcome.append((asyncio.run(bounded()), None))
        except BaseException as exc:  # noqa: BLE001 (re-raised in the caller's thread)
            outcome.append((None, exc))

    thread = threading.Thread(target=run, name="etmpc-scheduler-probe", daemon=True)
    thread.start()
    thread.join(CONNECT_TIMEOUT + 5)
    if not outcome:
        raise TimeoutError(f"no answer within {CONNECT_TIMEOUT:g} s")
    identity, error = outcome[0]
    if error is not None:
        raise error
    kind = identity.get("type") if isinstance(identity, dict) else None
    if not isinstance(kind, str):
        raise _NotAScheduler(f"its reply is not a Dask server's identity ({type(identity).__name__})")
    if kind in ("Worker", "Nanny"):
        raise _NotAScheduler(f"this is a Dask {kind.lower()}; give its scheduler's address")


def _report_failures(failed: list, csv_path) -> int:
    """Prints the failed tasks' count (and the first error) to stderr; the exit status."""
    if not failed:
        return 0
    print(
        f"{len(failed)} task(s) failed and are left out of the aggregates (see the error column of {csv_path}); "
        f"first: {failed[0]['error']}",
        file=sys.stderr,
    )
    return 1


def _sweep(args) -> int:
    from .experiments import sweep

    _check_engine_args(args)
    _check_out(args.out)
    with _engine(args) as engine:
        rows, aggregate, kappa = sweep.run_sweep(
            args.deltas,
            trials=args.trials,
            steps=args.steps,
            kappa=args.kappa,
            sigma=args.sigma,
            seed=args.seed,
            **engine,
        )
    sweep.write(rows, aggregate, kappa, args.out)
    failed = sweep.failed_tasks(rows)
    if args.json:
        print(json.dumps({"kappa": kappa, "mean_by_delta": aggregate, "failed": failed}, indent=2))
        return _report_failures(failed, Path(args.out) / "sweep.csv")
    print(f"sweep over δ = {args.deltas}, {args.trials} random start/goal pairs each, κ = {kappa:.4g}")
    for name, per in aggregate.items():
        cells = ", ".join(
            f"δ={d}: {v['triggers']:.1f} triggers / cost {v['tracking_cost']:.0f}"
            if v["n"]
            else f"δ={d}: no finished trial"
            for d, v in per.items()
        )
        print(f"  {name:<20} {cells}")
    print(f"wrote {args.out}/sweep.csv, sweep.json and sweep.png")
    return _report_failures(failed, Path(args.out) / "sweep.csv")


def _load_system(spec: str) -> dict:
    """FUNCTION() of MODULE:FUNCTION (a module name or a .py path), checked to be a set-up dict."""
    import importlib
    import importlib.util

    module_name, sep, func_name = spec.rpartition(":")
    if not sep or not module_name or not func_name:
        raise InvalidArgumentError(f"--system: expected MODULE:FUNCTION, got {spec!r}")
    # As `python FILE.py` does, FILE's folder is searched first for the modules it imports; as
    # `python -m MODULE` does, a module name is looked up in the working directory too. The
    # folder is on sys.path while the module is imported and FUNCTION() runs, then taken off.
    is_file = module_name.endswith(".py")
    folder = str(Path(module_name).resolve().parent) if is_file else os.getcwd()
    added = is_file or not {"", ".", folder} & set(sys.path)
    if added:
        sys.path.insert(0, folder)
    try:
        try:
            importlib.invalidate_caches()
            if is_file:
                loader = importlib.util.spec_from_file_location(Path(module_name).stem, module_name)
                if loader is None or not Path(module_name).is_file():
                    raise ImportError(f"no file {module_name}")
                module = importlib.util.module_from_spec(loader)
                loader.loader.exec_module(module)  # type: ignore[union-attr]
            else:
                module = importlib.import_module(module_name)
        except ImportError as exc:
            raise InvalidArgumentError(f"--system: cannot import {module_name!r} ({exc})") from None
        func = getattr(module, func_name, None)
        if not callable(func):
            raise InvalidArgumentError(f"--system: {module_name!r} has no function {func_name!r}")
        setup = func()
    finally:
        if added and folder in sys.path:
            sys.path.remove(folder)
    missing = [
        k for k in ("plant", "make_controllers", "x0s", "reference") if not isinstance(setup, dict) or k not in setup
    ]
    if missing:
        raise InvalidArgumentError(f"--system: {spec}() must return a dict with {', '.join(missing)}")
    return setup


def _tradeoff_system(args) -> int:
    """``etmpc tradeoff --system``: :func:`etmpc.kappa_tradeoff` on the user's set-up."""
    from .calibrate import kappa_tradeoff

    if args.scheduler is not None or args.jobs > 1 or args.resume:
        raise InvalidArgumentError("--system: runs in this process; drop --scheduler, --jobs and --resume")
    setup = _load_system(args.system)
    kappas = setup.get("kappas", args.kappas)
    steps = int(setup.get("steps", args.steps))
    result = kappa_tradeoff(
        setup["plant"], setup["make_controllers"], kappas, setup["x0s"], steps, setup["reference"],
        u_ref=setup.get("u_ref"), progress=not args.json,
    )  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"points": result.points, "fronts": result.fronts, "failed": result.failed, "steps": result.steps}
    (out / "tradeoff.json").write_text(json.dumps(doc, indent=2) + "\n")
    result.plot(out / "tradeoff.png")
    if args.json:
        print(json.dumps(doc, indent=2))
        return 1 if result.failed else 0
    names = list(result.fronts)
    counts = sorted({p["triggers"] for pts in result.fronts.values() for p in pts})
    print(
        f"trade-off of {args.system} over {len(kappas)} κ, {steps} steps;"
        " best mean closed-loop cost with at most n solves:"
    )
    print("  " + f"{'n':>6}" + "".join(f"{name:>18}" for name in names))
    for n in counts:
        best = result.best_with_at_most(n)
        print("  " + f"{n:>6.1f}" + "".join(f"{best[name]:>18.4g}" for name in names))
    print(f"wrote {args.out}/tradeoff.json and tradeoff.png")
    for f in result.failed:
        print(f"failed: {f['controller']} at κ = {f['kappa']:.3g} from {f['x0']}: {f['error']}", file=sys.stderr)
    return 1 if result.failed else 0


def _tradeoff(args) -> int:
    from .experiments import tradeoff

    _check_out(args.out)
    if args.system is not None:
        return _tradeoff_system(args)
    _check_engine_args(args)
    with _engine(args) as engine:
        result = tradeoff.run_tradeoff(args.kappas, args.sigmas, steps=args.steps, **engine)
    tradeoff.write(result, args.out)
    table = tradeoff.compare_fronts(result)
    if args.json:
        print(
            json.dumps(
                {"controllers": result["controllers"], "fronts": result["fronts"], "failed": result["failed"]}, indent=2
            )
        )
        return _report_failures(result["failed"], Path(args.out) / "tradeoff.csv")
    print(
        f"trade-off over {len(args.kappas)} κ × {len(args.sigmas)} σ, {args.steps} steps;"
        " best closed-loop cost with at most n solves:"
    )
    names = list(result["fronts"])
    print("  " + f"{'n':>4}" + "".join(f"{name:>18}" for name in names))
    for row in table:
        print("  " + f"{row['max_triggers']:>4}" + "".join(f"{row[name]:>18.1f}" for name in names))
    print(f"wrote {args.out}/tradeoff.csv, tradeoff.json and tradeoff.png")
    return _report_failures(result["failed"], Path(args.out) / "tradeoff.csv")


def _check_engine_args(args) -> None:
    if args.scheduler is not None and args.jobs > 1:
        raise InvalidArgumentError(
            f"--scheduler: cannot be combined with --jobs {args.jobs} (the cluster's workers run the tasks)"
        )


def _check_out(out: str) -> None:
    """The output folder must be creatable and writable before any work is done."""
    if not str(out).strip():
        raise InvalidArgumentError("--out: is empty; give a folder (e.g. results)")
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".etmpc-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InvalidArgumentError(f"--out: cannot write to {out!r} ({exc.strerror or exc})") from None


def _engine_arguments(p, csv_name: str) -> None:
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the tasks on a Dask cluster: its scheduler's address (tcp://host:8786) or scheduler JSON file",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help=f"keep the finished tasks in OUT/{csv_name} of an interrupted run with the same parameters; run the rest",
    )


def main(argv=None) -> int:
    """Runs the command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 on success, 1 if some tasks of a sweep or trade-off failed, 2 for a
        bad argument (its message is printed to stderr).

    Examples
    --------
    >>> from etmpc.cli import main
    >>> main(["paper", "--steps", "0"])
    Traceback (most recent call last):
    ...
    SystemExit: 2
    """
    parser = argparse.ArgumentParser(prog="etmpc", description="Learning-aided event-triggered MPC.")
    parser.add_argument("--version", action="version", version=f"etmpc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="fit the LSSVR compensator to the paper's disturbance and report its error")
    p.add_argument("--out", default="results", help="folder for compensator.png and summary.json (default: results)")
    p.add_argument("--samples", type=_positive_int, default=400, help="training samples (default: 400)")
    p.add_argument("--window", type=_positive_int, default=200, help="OnlineLSSVR window (default: 200)")
    p.add_argument("--seed", type=_seed, default=0, help="random seed, >= 0 (default: 0)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_demo)
    p = sub.add_parser("paper", help="reproduce the paper's unicycle experiment (Fig. 1) with four controllers")
    p.add_argument("--out", default="results", help="folder for figure1.png and summary.json (default: results)")
    p.add_argument("--steps", type=_positive_int, default=60, help="closed-loop steps (default: 60)")
    p.add_argument(
        "--kappa", type=float, default=None, help="scale on the L_Z_j (default: calibrated; 1 = unscaled analysis)"
    )
    p.add_argument("--sigma", type=float, default=0.5, help="σ of the trigger rules, in (0, 1) (default: 0.5)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--progress", action="store_true", help="show a progress bar per controller")
    p.add_argument(
        "--no-safety", action="store_true", help="the paper's trigger rules alone, without etmpc's safety rule"
    )
    p.add_argument(
        "--no-quiet", action="store_true", help="the trigger rules exactly as written, without the quiet region near r*"
    )
    p.set_defaults(func=_paper)
    p = sub.add_parser("sweep", help="compare the controllers over a grid of δ and random starts/goals")
    p.add_argument(
        "--deltas",
        type=_floats,
        default=[0.0, 0.2, 0.4, 0.6, 0.8],
        help="comma-separated δ values (default: 0,0.2,0.4,0.6,0.8)",
    )
    p.add_argument("--trials", type=_positive_int, default=3, help="random start/goal pairs per δ (default: 3)")
    p.add_argument("--steps", type=_positive_int, default=60, help="closed-loop steps (default: 60)")
    p.add_argument("--jobs", type=_positive_int, default=1, help="worker processes (default: 1)")
    p.add_argument("--kappa", type=float, default=None, help="scale on the L_Z_j (default: the paper's calibration)")
    p.add_argument("--sigma", type=float, default=0.5, help="σ in (0, 1) (default: 0.5)")
    p.add_argument("--seed", type=_seed, default=0, help="random seed, >= 0 (default: 0)")
    p.add_argument("--out", default="results/sweep", help="output folder (default: results/sweep)")
    _engine_arguments(p, "sweep.csv")
    p.add_argument("--json", action="store_true", help="print the aggregate as JSON (no progress bar)")
    p.set_defaults(func=_sweep)
    p = sub.add_parser(
        "tradeoff", help="closed-loop cost against solves for both event-triggered controllers, over κ and σ"
    )
    p.add_argument(
        "--kappas",
        type=_floats,
        default=list(_default_kappas()),
        help="comma-separated κ values (default: 19 from 1e-6 to 1)",
    )
    p.add_argument(
        "--sigmas",
        type=_floats,
        default=[0.3, 0.5, 0.8],
        help="comma-separated σ values in (0, 1) (default: 0.3,0.5,0.8)",
    )
    p.add_argument("--steps", type=_positive_int, default=60, help="closed-loop steps (default: 60)")
    p.add_argument("--jobs", type=_positive_int, default=1, help="worker processes (default: 1)")
    p.add_argument("--out", default="results/tradeoff", help="output folder (default: results/tradeoff)")
    _engine_arguments(p, "tradeoff.csv")
    p.add_argument("--json", action="store_true", help="print the result as JSON (no progress bar)")
    p.add_argument(
        "--system",
        metavar="MODULE:FUNCTION",
        default=None,
        help="your own system instead of the paper's: FUNCTION() in MODULE (importable, or a .py path) returns "
        "a dict with plant, make_controllers (kappa -> controller or dict of them), x0s, reference and "
        "optionally kappas, steps, u_ref (see etmpc.kappa_tradeoff)",
    )
    p.set_defaults(func=_tradeoff)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (EtmpcError, MemoryError) as exc:
        print(f"etmpc {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
