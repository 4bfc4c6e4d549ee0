"""The goals of issue 20 ("event triggers that save work safely"), measured with default settings.

    python benches/triggers.py [--quick] [--json out.json] [--safety-threshold NAME]

For every system, from the same start and on the same plant: the periodic MPC, the nominal
event-triggered MPC and the learned one (online LSSVR pre-trained on the box, as the examples),
each with the library's defaults: the relative κ DEFAULT_KAPPA_REL (no calibration), the safety
rule on, its box the constants' box, the quiet region on. The systems are the two examples
(examples/pendulum.py, examples/cartpole.py), three of tests/kappa_systems.py (the double
integrator with drag and the thermal model, on which DEFAULT_KAPPA_REL was chosen; the Van der
Pol oscillator, held out of that choice but run by the tests), a CSTR defined here and held
out of every choice (nothing was tuned on it; its set-up was written once, before its first
run), and a new user's ball-and-beam, held out likewise. The goals (GOALS below):

  (a) learned: solves in the last LAST steps once settled (0), and the plant never leaves the
      box the constants were computed over;
  (b) learned: solves / periodic solves (≤ ½) and closed-loop cost / periodic cost (≤ 1.02);
  (c) nominal ET-MPC on the swing-ups of tests/kappa_systems.py (pendulum and cart-pole from
      hanging): ends upright, or an AssumptionWarning named the failing assumption;
  (d) the default κ's solve count against calibrate_kappa(target=CALIBRATION_TARGET)'s (within 2×);
  (e) the paper's table (etmpc.experiments.paper.run_paper, as `etmpc paper`): fewer solves with
      learning than without.

Progress goes to stderr, the tables to stdout; --json writes every number and, for the learned
runs, the decisions of the last LAST steps (rule, sides, ε, ‖x − r*‖, the quiet radius). Solve
counts do not depend on timing. For comparisons: --safety-threshold makes "auto" mean another
threshold (the previous default was "measured").
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import sys
import time
import warnings
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

import etmpc
from etmpc.errors import CalibrationWarning
from etmpc.safety import SAFETY_THRESHOLDS, SafetyRule

# The goals and the bench's own constants, in one place.
GOALS = {"last_solves": 0, "solve_ratio": 0.5, "cost_ratio": 1.02, "kappa_factor": 2.0}
LAST = 30  # (a): the steps at rest in which the learned controller should not solve
SETTLED = 0.05  # (a): settled when ‖x − r*‖ ≤ SETTLED × D over the last LAST steps (D: r* to the constants' box)
CALIBRATION_TARGET = 0.25  # (d): the examples' target, a quarter of the steps
CALIBRATION_ITERS = {"full": 14, "quick": 8}  # (d): calibrate_kappa's trial runs (its default is 14)
UPRIGHT = 0.2  # (c): rad; a swing-up ends upright when |θ| (wrapped) ≤ UPRIGHT over its last UPRIGHT_STEPS
UPRIGHT_STEPS = 20

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")


def _load(path: str, name: str):
    if name in sys.modules:  # loaded once: the systems and the swing-ups share kappa_systems
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, path))
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses of the module look themselves up here
    spec.loader.exec_module(module)
    return module


@dataclass
class Case:
    """One system as the bench runs it: ``controller(kind, kappa=None)`` gives the default
    (relative) κ for None, a raw κ otherwise."""

    name: str
    plant: Any
    x0: np.ndarray
    reference: np.ndarray
    steps: int
    constants: Any
    controller: Callable
    note: str


def _example(name: str, steps: int, note: str) -> Case:
    s = _load(f"examples/{name}.py", f"etmpc_bench_example_{name}").setup()
    return Case(name, s.plant, s.x0, s.reference, steps, s.constants, s.controller, note)


def _kappa_system(ks, name: str, note: str, **kw) -> Case:
    s = getattr(ks, name)(**kw)
    return Case(name, s.plant, s.x0, s.ref, s.steps, s.constants(), s.controller, note)


def cstr(ks, steps: int = 80):
    """An exothermic CSTR (Uppal–Ray, dimensionless), held at its open-loop unstable middle
    steady state by the coolant temperature u, in deviation variables (x = 0, u = 0 there):
    ẋ₁ = −x₁ + Da (1 − x₁) e^(x₂/(1 + x₂/φ)), ẋ₂ = −x₂ + B Da (1 − x₁) e^(…) − β (x₂ − u), with
    Da = 0.072, φ = 20, B = 8, β = 0.3; the plant's Damköhler number is 20 % higher. Held out:
    written once, before its first run, and not changed after it."""
    import casadi as ca
    from scipy.optimize import fsolve

    phi, heat, beta, da = 20.0, 8.0, 0.3, 0.072

    def rhs(X, u, damkohler, np_or_ca):
        rate = damkohler * (1 - X[0]) * np_or_ca.exp(X[1] / (1 + X[1] / phi))
        return [-X[0] + rate, -X[1] + heat * rate - beta * (X[1] - u)]

    xs = fsolve(lambda X: rhs(X, 0.0, da, np), [0.45, 2.7])  # the middle (unstable) steady state

    def system(damkohler):
        x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
        return ks._ode(x, u, ca.vertcat(*rhs(x + ca.DM(xs), u[0], damkohler, ca)), 0.2)

    return ks.setup(system(da), system(1.2 * da), ([-0.25, -1.5], [0.25, 1.5]), [2.0], np.diag([10.0, 1.0]),
                    np.array([[0.1]]), np.diag([100.0, 10.0]), 20, ([-0.44, -2.7], [0.5, 3.0]), [-0.1, -0.8],
                    [0.0, 0.0], steps, [0.25, 1.5, 2.0])  # fmt: skip


def ballbeam(ks, steps: int = 200):
    """A ball on a beam driven by its torque (x = (r, ṙ, θ, θ̇), |τ| ≤ 2 N·m, RK4 over two
    substeps of 0.025 s), balanced at r = 0 from r = 0.3 m: r̈ = 5/7 (r θ̇² − g sin θ) − c_b ṙ,
    θ̈ = (τ − 2 m r ṙ θ̇ − m g r cos θ − F tanh(20 θ̇) − 0.01 θ̇)/(J + m r²); the plant's ball is
    30 % heavier, its beam 25 % more inert, with pivot friction F = 0.03 and ball drag c_b = 0.3
    the model has not. Held out: a new user's plant (session 11), added after its trial and run
    here as written, with ks.setup's learner (its default β = 0.5) and γ = max ‖d‖."""
    import casadi as ca
    from scipy.linalg import solve_discrete_are

    def system(m, inertia, friction, drag):
        x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
        r, rd, th, thd = x[0], x[1], x[2], x[3]
        rdd = (5.0 / 7.0) * (r * thd**2 - 9.81 * ca.sin(th)) - drag * rd
        thdd = (u[0] - 2 * m * r * rd * thd - m * 9.81 * r * ca.cos(th) - friction * ca.tanh(20 * thd) - 0.01 * thd) / (
            inertia + m * r**2
        )
        return etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(rd, rdd, thd, thdd), dt=0.05, method="rk4", substeps=2)

    model, plant = system(0.1, 0.02, 0.0, 0.0), system(0.13, 0.025, 0.03, 0.3)
    Q, R = np.diag([50.0, 1.0, 5.0, 0.1]), np.array([[1.0]])
    A, B = model.jacobians(np.zeros(4), np.zeros(1))
    box = ([-0.5, -1.0, -0.5, -3.0], [0.5, 1.0, 0.5, 3.0])
    return ks.setup(model, plant, box, [2.0], Q, R, solve_discrete_are(A, B, Q, R), 30, box, [0.3, 0.0, 0.0, 0.0],
                    [0.0] * 4, steps, [0.5, 1.0, 0.5, 3.0, 2.0])  # fmt: skip


def cases(quick: bool) -> list[Case]:
    ks = _load("tests/kappa_systems.py", "etmpc_bench_kappa_systems")
    out = [
        _example("pendulum", 80, "example"),
        _example("cartpole", 160, "example"),  # 60 steps leave its cart still travelling
        _kappa_system(ks, "drag", "own (κ default chosen on it)"),
    ]
    if not quick:
        out += [
            _kappa_system(ks, "thermal", "own (κ default chosen on it)"),
            _kappa_system(ks, "vanderpol", "own (held out of the κ default)"),
        ]
    s = cstr(ks)
    out.append(Case("cstr", s.plant, s.x0, s.ref, s.steps, s.constants(), s.controller, "held out (CSTR)"))
    if not quick:
        s = ballbeam(ks)
        note = "held out (ball-and-beam)"
        out.append(Case("ballbeam", s.plant, s.x0, s.ref, s.steps, s.constants(), s.controller, note))
    return out


def swing_ups(quick: bool) -> list[tuple[Case, int]]:
    """The swing-ups of tests/kappa_systems.py and the index of their angle."""
    ks = _load("tests/kappa_systems.py", "etmpc_bench_kappa_systems")
    out = [(_kappa_system(ks, "pendulum_swing_up", "pendulum from hanging"), 0)]
    if not quick:
        out.append((_kappa_system(ks, "cartpole_swing_up", "cart-pole from hanging"), 1))
    return out


def run(case: Case, kind: str, kappa=None):
    """One closed loop; the controller's recorded assumption failures with it."""
    ctrl = case.controller(kind, kappa)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # counted from ctrl.assumption_violations instead
        res = etmpc.simulate(case.plant, ctrl, case.x0, case.steps, case.reference)
    return res, ctrl


def box_distance(case: Case) -> float:
    c = case.constants
    return float(np.min(np.minimum(case.reference - c.x_min, c.x_max - case.reference)))


def outside_box(case: Case, res) -> float:
    """How far the run went outside the constants' box (0: never)."""
    c = case.constants
    return float(np.max(np.maximum(c.x_min - res.states, res.states - c.x_max), initial=0.0).clip(min=0.0))


def last_decisions(res, ctrl, last: int) -> list[dict]:
    """The decisions of the last steps: what (a) is about."""
    steps = len(res.triggered)
    err = np.linalg.norm(res.states[:steps] - res.reference, axis=1)
    return [
        {
            "k": k,
            "solve": bool(res.triggered[k]),
            "rule": str(res.trigger_rules[k]),
            "lhs": float(res.trigger_sides[k, 0]),
            "rhs": float(res.trigger_sides[k, 1]),
            "eps": float(res.eps[k]),
            "error": float(err[k]),
            "prediction_error": float(res.prediction_errors[k]),
        }
        for k in range(max(0, steps - last), steps)
    ]


def system_row(case: Case, quick: bool, log) -> dict:
    runs = {}
    for kind in ("periodic_mpc", "standard_etmpc", "lssvr_etmpc"):
        res, ctrl = run(case, kind)
        runs[kind] = (res, ctrl)
        s = res.summary()
        log(f"  {case.name:<10} {kind:<15} solves {s['triggers']:>3} (safety {s['safety_solves']:>2}) "
            f"cost {s['closed_loop_cost']:.4g}")  # fmt: skip
    per, nom, lrn = (runs[k][0].summary() for k in ("periodic_mpc", "standard_etmpc", "lssvr_etmpc"))
    res, ctrl = runs["lssvr_etmpc"]
    tail = res.triggered[-LAST:]
    err = np.linalg.norm(res.states[-LAST:] - case.reference, axis=1)
    D = box_distance(case)
    row: dict[str, Any] = {
        "system": case.name,
        "note": case.note,
        "steps": case.steps,
        "box_distance": D,
        "periodic": per,
        "nominal": nom,
        "learned": lrn,
        "nominal_violations": dict(runs["standard_etmpc"][1].assumption_violations),
        "learned_violations": dict(ctrl.assumption_violations),
        # (a)
        "last_solves": int(tail.sum()),
        "last_rules": dict(Counter(r for r, t in zip(res.trigger_rules[-LAST:].tolist(), tail) if t)),
        "last_max_error": float(err.max()),
        "settled": bool(err.max() <= SETTLED * D),
        "quiet_radius_end": float(getattr(ctrl.trigger, "quiet_radius", math.nan)),
        "outside_box": {k: outside_box(case, r) for k, (r, _) in runs.items()},
        "last_decisions": last_decisions(res, ctrl, LAST),
        # (b)
        "solve_ratio": lrn["triggers"] / per["triggers"],
        "cost_ratio": lrn["closed_loop_cost"] / per["closed_loop_cost"],
        "nominal_solve_ratio": nom["triggers"] / per["triggers"],
        "nominal_cost_ratio": nom["closed_loop_cost"] / per["closed_loop_cost"],
    }
    # (d): the default κ's count against the calibrated one, for both event-triggered controllers
    iters = CALIBRATION_ITERS["quick" if quick else "full"]
    for kind, summary in (("standard_etmpc", nom), ("lssvr_etmpc", lrn)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("ignore")
            warnings.simplefilter("always", CalibrationWarning)
            kappa, count = etmpc.calibrate_kappa(
                lambda k, kind=kind: case.controller(kind, k), case.plant, case.x0, case.steps, case.reference,
                target=CALIBRATION_TARGET, iters=iters, full_output=True,
            )  # fmt: skip
        key = "nominal" if kind == "standard_etmpc" else "learned"
        row[f"{key}_calibrated"] = {
            "kappa": float(kappa),
            "triggers": int(count),
            "default_kappa": float(res.constants.get("kappa", math.nan)) if key == "learned" else None,
            "default_triggers": summary["triggers"],
            "ratio": summary["triggers"] / max(int(count), 1),
            "warnings": [str(w.message)[:300] for w in caught if issubclass(w.category, CalibrationWarning)],
        }  # fmt: skip
        log(f"  {case.name:<10} {kind:<15} calibrated κ {kappa:.3g}: {count} solves (default: {summary['triggers']})")
    return row


def swing_up_row(case: Case, angle: int, log) -> dict:
    res, ctrl = run(case, "standard_etmpc")
    theta = np.arctan2(np.sin(res.states[:, angle]), np.cos(res.states[:, angle]))
    tail = np.abs(theta[-UPRIGHT_STEPS:])
    upright = bool(tail.max() <= UPRIGHT)
    violations = dict(ctrl.assumption_violations)
    s = res.summary()
    log(f"  {case.name:<18} nominal: solves {s['triggers']} (safety {s['safety_solves']}), "
        f"last |θ| ≤ {tail.max():.3g}, assumptions failed: {violations}")  # fmt: skip
    return {
        "system": case.name,
        "note": case.note,
        "steps": case.steps,
        "nominal": s,
        "rules": dict(Counter(r for r, t in zip(res.trigger_rules.tolist(), res.triggered) if t)),
        "last_max_abs_theta": float(tail.max()),
        "upright": upright,
        "violations": violations,
        "goal": upright or bool(violations),
    }


def paper_row(log) -> dict:
    from etmpc.experiments.paper import run_paper

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary, _ = run_paper()
    c = summary["controllers"]
    counts = {k: v["triggers"] for k, v in c.items()}
    log(f"  paper: {counts}, κ = {summary['constants']['kappa']:.3g}")
    return {
        "kappa": summary["constants"]["kappa"],
        "controllers": c,
        "goal": c["lssvr_etmpc"]["triggers"] < c["standard_etmpc"]["triggers"],
    }


def _resolve_auto_to(name: str) -> None:
    """Makes safety_threshold="auto" (every controller here leaves it at that) mean ``name``: the
    examples' controllers take no safety options, so the comparison goes through the rule."""
    build = SafetyRule.from_options.__func__  # type: ignore[attr-defined]

    def from_options(cls, safety, safety_box, safety_threshold, mpc, constants):
        return build(cls, safety, safety_box, name if safety_threshold == "auto" else safety_threshold, mpc, constants)

    SafetyRule.from_options = classmethod(from_options)  # type: ignore[method-assign,assignment]


def ok(flag: bool) -> str:
    return "yes" if flag else "NO"


def within(ratio: float) -> bool:
    return 1 / GOALS["kappa_factor"] <= ratio <= GOALS["kappa_factor"]


def table(report: dict) -> str:
    lines = [
        "(a) learned, at rest and in the box; (b) learned against the periodic MPC; (d) default κ against "
        f"calibrate_kappa(target={CALIBRATION_TARGET})",
        "",
        "| system | steps | (a) solves in last 30 (rules) | settled | left box | (b) solves/periodic | "
        "(b) cost/periodic | (d) nominal default/calibrated | (d) learned default/calibrated |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["systems"]:
        rules = ", ".join(f"{k} {v}" for k, v in sorted(r["last_rules"].items()))
        out = r["outside_box"]["lssvr_etmpc"]
        nc, lc = r["nominal_calibrated"], r["learned_calibrated"]
        lines.append(
            f"| {r['system']} ({r['note']}) | {r['steps']} | {r['last_solves']}{f' ({rules})' if rules else ''} | "
            f"{ok(r['settled'])} | {'no' if out == 0 else f'YES (by {out:.3g})'} | "
            f"{r['learned']['triggers']}/{r['periodic']['triggers']} = {r['solve_ratio']:.2f} | "
            f"{r['cost_ratio']:.3f} | {nc['default_triggers']}/{nc['triggers']} = {nc['ratio']:.2f} | "
            f"{lc['default_triggers']}/{lc['triggers']} = {lc['ratio']:.2f} |"
        )
    lines.append(
        f"| goal | | {GOALS['last_solves']} | | never | ≤ {GOALS['solve_ratio']} | ≤ {GOALS['cost_ratio']} | "
        f"within {GOALS['kappa_factor']:g}× | within {GOALS['kappa_factor']:g}× |"
    )
    lines += ["", "(c) nominal event-triggered MPC on a swing-up", "",
              "| swing-up | steps | solves (safety) | max abs(θ), last 20 steps | upright | assumptions failed |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for r in report["swing_ups"]:
        v = ", ".join(f"{k} (step {s})" for k, s in r["violations"].items()) or "none"
        lines.append(
            f"| {r['note']} | {r['steps']} | {r['nominal']['triggers']} ({r['nominal']['safety_solves']}) | "
            f"{r['last_max_abs_theta']:.3g} | {ok(r['upright'])} | {v} |"
        )
    if report.get("paper"):
        p = report["paper"]["controllers"]
        lines += ["", "(e) the paper's table (`etmpc paper`, κ calibrated as it does)", "",
                  "| controller | solves (safety) | closed-loop cost |", "|---|---|---|"]  # fmt: skip
        lines += [
            f"| {k} | {v['triggers']} ({v['safety_solves']}) | {v['closed_loop_cost']:.1f} |" for k, v in p.items()
        ]
    lines += ["", "goals held:"] + [f"  {k}: {v}" for k, v in report["goals"].items()]
    return "\n".join(lines)


def goals(report: dict) -> dict:
    sy = report["systems"]
    held = {
        "(a) no solves in the last 30 steps once settled": [
            r["system"] for r in sy if r["settled"] and r["last_solves"] > GOALS["last_solves"]
        ],
        "(a) never left the constants' box": [r["system"] for r in sy if r["outside_box"]["lssvr_etmpc"] > 0],
        "(b) solves ≤ ½ periodic": [r["system"] for r in sy if r["solve_ratio"] > GOALS["solve_ratio"]],
        "(b) cost ≤ 1.02 periodic": [r["system"] for r in sy if r["cost_ratio"] > GOALS["cost_ratio"]],
        "(c) swing-up upright or warned": [r["system"] for r in report["swing_ups"] if not r["goal"]],
        "(d) default κ within 2× of calibrated": [
            f"{r['system']}/{k}"
            for r in sy
            for k in ("nominal", "learned")
            if not within(r[f"{k}_calibrated"]["ratio"])
        ],
    }
    if report.get("paper"):
        held["(e) paper: fewer solves with learning"] = [] if report["paper"]["goal"] else ["paper"]
    out = {k: "held" if not v else "FAILS on " + ", ".join(v) for k, v in held.items()}
    unsettled = [r["system"] for r in sy if not r["settled"]]
    if unsettled:  # (a) at rest says nothing about them
        out["(a) no solves in the last 30 steps once settled"] += "; not settled: " + ", ".join(unsettled)
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="four systems, one swing-up, shorter calibrations (≲ 2 min)")
    ap.add_argument("--json", help="write every number (and the learned runs' last decisions) here")
    ap.add_argument("--safety-threshold", choices=SAFETY_THRESHOLDS[1:],
                    help="what 'auto' resolves to, instead of the library's choice (for comparisons)")  # fmt: skip
    args = ap.parse_args(argv)
    if args.safety_threshold:
        _resolve_auto_to(args.safety_threshold)

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    report: dict[str, Any] = {"quick": args.quick, "goals_set": GOALS, "last": LAST, "settled": SETTLED,
                              "safety_threshold": args.safety_threshold or "auto"}  # fmt: skip
    log("systems:")
    report["systems"] = [system_row(c, args.quick, log) for c in cases(args.quick)]
    log("swing-ups:")
    report["swing_ups"] = [swing_up_row(c, i, log) for c, i in swing_ups(args.quick)]
    log("paper:")
    report["paper"] = paper_row(log)
    report["goals"] = goals(report)
    report["wall_seconds"] = time.perf_counter() - t0
    print(table(report))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1, default=float)
            f.write("\n")
    log(f"done in {report['wall_seconds']:.0f} s")
    return report


if __name__ == "__main__":
    main()
