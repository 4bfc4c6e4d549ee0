"""The closed loop, the paper experiment and its command line."""

import concurrent.futures
import csv
import dataclasses
import json
import math
import pickle
import threading
import warnings

import numpy as np
import pytest
from fixtures import by_gid, has_line, png_size

import etmpc
from etmpc.cli import main
from etmpc.experiments import paper

T = 0.2
REF = [5.0, 8.0, math.pi]


def nominal_mpc(**kw):
    """The paper's MPC (etmpc.experiments.paper.mpc) with the horizon N = 10."""
    return paper.mpc(paper.Setting(horizon=10), **kw)


def test_periodic_loop_solves_every_step_and_records_a_consistent_history():
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger())
    res = etmpc.simulate(etmpc.Unicycle(dt=T, delta=0.4), ctrl, [0, 0, 0], 15, REF)
    assert res.triggered.all() and res.states.shape == (16, 3) and res.inputs.shape == (15, 2)
    plant = etmpc.Unicycle(dt=T, delta=0.4)
    for k in range(15):
        np.testing.assert_allclose(res.states[k + 1], plant.f(res.states[k], res.inputs[k]), atol=1e-14)
        np.testing.assert_allclose(
            res.disturbance[k], res.states[k + 1] - etmpc.Unicycle(dt=T).f(res.states[k], res.inputs[k]), atol=1e-14
        )
    s = res.summary()
    assert s["triggers"] == 15
    assert s["tracking_cost"] == pytest.approx(float(np.sum((res.states - np.array(REF)) ** 2)))
    assert s["input_variation"] == pytest.approx(float(np.abs(np.diff(res.inputs, axis=0)).sum()))


def test_between_events_the_plan_is_applied_open_loop():
    # A trigger that never fires after the first solve (huge sigma·alpha relative to lz = 0)
    # applies the first plan, then lapses at the horizon and solves again.
    trig = etmpc.PaperTrigger([0.0] * 10, 1.2, 1.0, 2.0, 0.5, 0.0)
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), trig)
    res = etmpc.simulate(etmpc.Unicycle(dt=T), ctrl, [0, 0, 0], 14, REF)
    assert list(np.flatnonzero(res.triggered)) == [0, 11]
    first = nominal_mpc().solve([0, 0, 0], REF)
    np.testing.assert_allclose(res.inputs[:10], first.inputs, atol=1e-9)
    # with the nominal plant, the prediction is exact until the lapse
    assert np.max(res.prediction_errors[:11]) < 1e-9
    assert res.trigger_rules[11] == "horizon_lapse"


def test_learning_in_the_loop_reduces_the_prediction_error():
    rng = np.random.default_rng(0)
    Z = rng.uniform([-10, -10, -np.pi, -2, -2], [10, 10, 2 * np.pi, 2, 2], (300, 5))
    plant, nominal = etmpc.Unicycle(dt=T, delta=0.4), etmpc.Unicycle(dt=T)
    D = np.array([plant.f(z[:3], z[3:]) - nominal.f(z[:3], z[3:]) for z in Z])
    learner = etmpc.OnlineLSSVR(window=400, gamma=0.5, c=1e4, input_scale=[10, 10, np.pi, 2, 2])
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger(), learner=learner, pretrain=(Z, D))
    res = etmpc.simulate(plant, ctrl, [0, 0, 0], 20, REF)
    assert learner.n_updates_ == 320
    base = etmpc.simulate(plant, etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger()), [0, 0, 0], 20, REF)
    # the compensator explains the disturbance: one-step errors far below the nominal ones
    learned_err = np.linalg.norm(res.disturbance - res.disturbance_predicted, axis=1)
    assert np.mean(learned_err) < 0.2 * np.mean(np.linalg.norm(base.disturbance, axis=1))
    assert np.all(np.isnan(res.eps))  # a periodic trigger has no bound


def test_paper_experiment_shows_fewer_triggers_with_learning():
    summary, results = paper.run_paper(steps=60)
    c = summary["controllers"]
    assert set(c) == set(paper.CONTROLLERS)
    assert c["periodic_mpc"]["triggers"] == 60
    assert c["lssvr_etmpc"]["triggers"] <= c["standard_etmpc"]["triggers"] / 2
    assert abs(c["standard_etmpc"]["triggers"] - 26) <= 5
    assert summary["constants"]["kappa_calibrated"]
    # deterministic
    again, _ = paper.run_paper(steps=60, kappa=summary["constants"]["kappa"])
    assert again["controllers"]["lssvr_etmpc"]["triggers"] == c["lssvr_etmpc"]["triggers"]
    assert again["controllers"]["standard_etmpc"]["tracking_cost"] == c["standard_etmpc"]["tracking_cost"]


def test_unscaled_analysis_triggers_nearly_always():
    summary, _ = paper.run_paper(steps=30, kappa=1.0)
    assert summary["controllers"]["standard_etmpc"]["triggers"] >= 28


def test_paper_cli_writes_figure_and_summary(tmp_path, capsys):
    assert main(["paper", "--out", str(tmp_path), "--steps", "20", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert printed["controllers"] == saved["controllers"] and saved["steps"] == 20
    assert png_size(tmp_path / "figure1.png") == (1650, 880)  # 15 × 8 in at 110 dpi
    for row in saved["controllers"].values():
        assert set(row) >= {"triggers", "tracking_cost", "final_error", "input_variation", "solve_time_median_ms"}


@pytest.mark.parametrize("argv", [["paper", "--steps", "0"], ["paper", "--sigma", "1.5"], ["paper", "--kappa", "-1"]])
def test_paper_cli_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as e:
        rc = main(argv)
        raise SystemExit(rc)
    assert e.value.code == 2


def test_bad_closed_loop_input():
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger())
    with pytest.raises(etmpc.InvalidArgumentError, match="^steps:"):
        etmpc.simulate(etmpc.Unicycle(dt=T), ctrl, [0, 0, 0], 0, REF)
    with pytest.raises(etmpc.InvalidArgumentError, match="^reference:"):
        etmpc.simulate(etmpc.Unicycle(dt=T), ctrl, [0, 0, 0], 5, [50, 0, 0])
    with pytest.raises(etmpc.InvalidArgumentError, match="^controller:"):
        paper.controller("nope", paper.Setting(), None)

    class NanPlant:
        def f(self, x, u):
            return np.full(3, np.nan)

    with pytest.raises(etmpc.SimulationError, match="^plant: returned") as info:
        etmpc.simulate(NanPlant(), ctrl, [0, 0, 0], 3, REF)
    assert len(info.value.result.inputs) == 1


def test_sweep_writes_csv_json_figure_and_parallel_equals_serial(tmp_path):
    from etmpc.experiments import sweep

    kappa = 5.7e-5
    rows1, agg1, _ = sweep.run_sweep([0.0, 0.6], trials=1, steps=25, jobs=1, kappa=kappa, progress=False)
    rows2, agg2, _ = sweep.run_sweep([0.0, 0.6], trials=1, steps=25, jobs=2, kappa=kappa, progress=False)
    assert agg1 == agg2 and len(rows1) == 2 * len(paper.CONTROLLERS)
    sweep.write(rows1, agg1, kappa, tmp_path)
    lines = (tmp_path / "sweep.csv").read_text().splitlines()
    assert lines[0].startswith("delta,trial,controller") and len(lines) == 1 + len(rows1)
    assert json.loads((tmp_path / "sweep.json").read_text())["kappa"] == kappa
    assert png_size(tmp_path / "sweep.png") == (1210, 440)  # 11 × 4 in at 110 dpi
    # without a disturbance the periodic controllers still solve every step
    assert agg1["periodic_mpc"]["0.0"]["triggers"] == 25
    with pytest.raises(etmpc.InvalidArgumentError, match="^deltas:"):
        sweep.run_sweep([], kappa=kappa)
    assert {r["status"] for r in rows1} == {"ok"} and all(r["error"] == "" for r in rows1)


KAPPA = 5.7e-5


def untimed(rows):
    """The rows without solve_time_median_ms, a measured wall time (every other field is exact)."""
    return [{k: v for k, v in r.items() if k != "solve_time_median_ms"} for r in rows]


class ReverseExecutor(concurrent.futures.ThreadPoolExecutor):
    """Runs its n tasks one at a time, the last submitted first (each waits for the one after it),
    records which tasks it got, and fails the indices in ``lose`` as a lost worker would."""

    def __init__(self, n, lose=()):
        super().__init__(max_workers=max(n, 1))
        self.after = [threading.Event() for _ in range(n)]
        self.tasks, self.order, self.lose = [], [], set(lose)

    def submit(self, fn, task):
        self.tasks.append(task)
        return super().submit(self._run, len(self.tasks) - 1, fn, task)

    def _run(self, i, fn, task):
        try:
            if i + 1 < len(self.after):
                self.after[i + 1].wait(timeout=120)
            self.order.append(i)
            if i in self.lose:
                raise ConnectionResetError("worker lost")
            return fn(task)
        finally:
            self.after[i].set()


def test_sweep_on_any_executor_keeps_task_order_and_a_lost_task_becomes_failed_rows(tmp_path):
    from etmpc.experiments import sweep

    deltas = [0.0, 0.3, 0.6]
    serial, serial_agg, _ = sweep.run_sweep(deltas, trials=1, steps=20, kappa=KAPPA, progress=False)
    with ReverseExecutor(3, lose={1}) as ex:
        rows, agg, _ = sweep.run_sweep(
            deltas, trials=1, steps=20, kappa=KAPPA, progress=False, executor=ex, out=tmp_path
        )
    assert ex.order == [2, 1, 0]  # they finished in reverse ...
    assert [r["delta"] for r in rows] == [d for d in deltas for _ in paper.CONTROLLERS]  # ... and come back in order
    assert [r["controller"] for r in rows[:4]] == list(paper.CONTROLLERS)
    lost = [r for r in rows if r["delta"] == 0.3]
    assert all(
        r["status"] == "failed" and r["error"] == "ConnectionResetError: worker lost" and r["triggers"] is None
        for r in lost
    )
    assert lost[0]["x0"] == serial[4]["x0"]  # a failed row still says which start it was
    kept = [r for r in rows if r["delta"] != 0.3]
    assert untimed(kept) == untimed([r for r in serial if r["delta"] != 0.3])
    for name in paper.CONTROLLERS:
        assert agg[name]["0.3"] == {**dict.fromkeys(sweep.MEANS), "n": 0}
        assert agg[name]["0.0"] == serial_agg[name]["0.0"] and agg[name]["0.6"] == serial_agg[name]["0.6"]
    assert sweep.failed_tasks(rows) == [{"delta": 0.3, "trial": 0, "error": "ConnectionResetError: worker lost"}]
    with open(tmp_path / "sweep.csv", newline="") as fh:
        saved = list(csv.DictReader(fh))
    assert [r["status"] for r in saved] == ["ok"] * 4 + ["failed"] * 4 + ["ok"] * 4
    # an executor and jobs > 1 contradict each other
    with pytest.raises(etmpc.InvalidArgumentError, match="^jobs:"):
        sweep.run_sweep(deltas, kappa=KAPPA, jobs=2, executor=ex)
    with pytest.raises(etmpc.InvalidArgumentError, match="^executor:"):
        sweep.run_sweep(deltas, kappa=KAPPA, executor=object())


def test_a_resumed_sweep_runs_only_the_missing_tasks_and_ends_as_a_full_run(tmp_path):
    from etmpc.experiments import sweep

    full, part = tmp_path / "full", tmp_path / "part"
    args = {"deltas": [0.0, 0.6], "trials": 2, "steps": 20, "kappa": KAPPA, "progress": False}
    rows, agg, _ = sweep.run_sweep(**args, out=full)
    lines = (full / "sweep.csv").read_text().splitlines(keepends=True)
    assert len(lines) == 1 + 16
    # tasks 0 and 2 finished; task 1 half-written (two of four rows, the second cut mid-row); task 3 never started
    part.mkdir()
    (part / "sweep.csv").write_text("".join(lines[:5] + lines[9:13] + lines[5:7]) + lines[7][:40])
    with ReverseExecutor(2) as ex:
        resumed, resumed_agg, _ = sweep.run_sweep(**args, executor=ex, out=part, resume=True)
    assert ex.tasks == [(0.0, 1, 0, 20, KAPPA, 0.5), (0.6, 1, 0, 20, KAPPA, 0.5)]  # (δ, trial, seed, steps, κ, σ)
    assert untimed(resumed) == untimed(rows) and resumed_agg == agg

    def table(path):
        with open(path, newline="") as fh:
            return [{k: v for k, v in r.items() if k != "solve_time_median_ms"} for r in csv.DictReader(fh)]

    assert table(part / "sweep.csv") == table(full / "sweep.csv")
    # resuming a finished sweep runs nothing; a sweep with other parameters is refused, not mixed in
    with ReverseExecutor(0) as ex:
        again, _, _ = sweep.run_sweep(**args, executor=ex, out=part, resume=True)
    assert ex.tasks == [] and again == resumed
    with pytest.raises(etmpc.InvalidArgumentError, match="^resume: .*another run"):
        sweep.run_sweep(**{**args, "deltas": [0.0]}, out=part, resume=True)
    with pytest.raises(etmpc.InvalidArgumentError, match="^resume: needs out"):
        sweep.run_sweep(**args, resume=True)


def test_the_csv_log_drops_a_row_cut_off_mid_write_before_appending(tmp_path):
    from etmpc.experiments._engine import CsvLog

    fields = {"a": int, "status": str, "b": list, "error": str}
    path = tmp_path / "log.csv"
    path.write_bytes(b'a,status,b,error\r\n1,ok,"[0.5, 2.0]",\r\n2,ok,"[1.2')
    log = CsvLog(path, fields, resume=True)
    assert log.previous == [{"a": 1, "status": "ok", "b": [0.5, 2.0], "error": ""}]
    log.append([{"a": 3, "status": "failed", "error": "E: x"}])
    log.close()
    assert path.read_bytes() == b'a,status,b,error\r\n1,ok,"[0.5, 2.0]",\r\n3,failed,,E: x\r\n'
    with pytest.raises(etmpc.InvalidArgumentError, match="^resume: .*columns"):
        CsvLog(path, {**fields, "c": float}, resume=True)
    CsvLog(path, fields, resume=False).close()  # a fresh run starts the file over
    assert path.read_bytes() == b"a,status,b,error\r\n"


# --- the stateful controller ----------------------------------------------------------------------


def paper_controller(name="lssvr_etmpc", steps=25):
    s = paper.Setting(steps=steps)
    consts = paper.constants_for(s).with_kappa(5.7e-5)
    return paper.controller(name, s, consts), s


def test_a_reused_controller_gives_an_identical_run():
    ctrl, s = paper_controller()
    plant = etmpc.Unicycle(dt=s.dt, delta=s.delta)
    first = etmpc.simulate(plant, ctrl, s.x0, s.steps, s.reference)
    again = etmpc.simulate(plant, ctrl, s.x0, s.steps, s.reference)
    np.testing.assert_array_equal(again.states, first.states)
    np.testing.assert_array_equal(again.triggered, first.triggered)
    assert 1 < first.triggered.sum() < s.steps  # an event-triggered run, not a periodic one


def test_stepping_by_hand_equals_simulate():
    ctrl, s = paper_controller()
    plant = etmpc.Unicycle(dt=s.dt, delta=s.delta)
    res = etmpc.simulate(plant, ctrl, s.x0, s.steps, s.reference)
    ctrl.reset(s.reference)
    x = np.array(s.x0, float)
    for _ in range(s.steps):
        u = ctrl.step(x)
        assert ctrl.last_decision.rule in res.trigger_rules
        x = plant.f(x, u)
    ctrl.observe(x)
    by_hand = ctrl.result()
    np.testing.assert_array_equal(by_hand.states, res.states)
    np.testing.assert_array_equal(by_hand.inputs, res.inputs)
    np.testing.assert_array_equal(by_hand.trigger_rules, res.trigger_rules)


def test_the_rules_and_statuses_of_a_run_are_arrays_that_compare_elementwise():
    # As tuples, res.trigger_rules == "eq19" was a silent False where every other field compares
    # elementwise; the arrays must also mask, count, and survive a pickle (Dask, multiprocessing).
    ctrl, s = paper_controller()
    res = etmpc.simulate(etmpc.Unicycle(dt=s.dt, delta=s.delta), ctrl, s.x0, s.steps, s.reference)
    rules, status, solved = res.trigger_rules, res.solve_status, res.triggered
    assert isinstance(rules, np.ndarray) and rules.dtype.kind == "U" and rules.shape == (s.steps,)
    assert isinstance(status, np.ndarray) and status.dtype == object and status.shape == (s.steps,)
    initial = rules == "initial"
    assert initial.dtype == bool and initial.shape == (s.steps,)
    assert initial[0] and initial.sum() == 1
    # No rule name means "no solve" (a step where (19) held is "eq19", as is one where it fired):
    # the status is None exactly where nothing was solved.
    np.testing.assert_array_equal(solved, np.array([st is not None for st in status]))
    np.testing.assert_array_equal(solved, np.not_equal(status, None))
    assert 1 < solved.sum() < s.steps and len(set(rules[~solved].tolist())) >= 2
    names, counts = np.unique(rules[solved], return_counts=True)
    by_hand = {r: sum(1 for q, t in zip(rules.tolist(), solved) if t and q == r) for r in set(rules[solved].tolist())}
    assert dict(zip(names.tolist(), counts.tolist())) == by_hand and by_hand["initial"] == 1
    assert res.summary()["safety_solves"] == by_hand.get("bound_exceeded", 0) + by_hand.get("left_box", 0)
    converged = status == etmpc.Status.CONVERGED
    assert converged.dtype == bool and converged.sum() == solved.sum()  # every solve of this run converged
    values, n = np.unique(status[solved], return_counts=True)
    assert values.tolist() == [etmpc.Status.CONVERGED] and n.tolist() == [solved.sum()]
    again = pickle.loads(pickle.dumps(res))
    np.testing.assert_array_equal(again.trigger_rules, rules)
    assert again.solve_status.dtype == object and again.solve_status.tolist() == status.tolist()
    assert type(again.solve_status[0]) is etmpc.Status
    # A periodic rule decides both ways: its name is in the solves and in the steps between them.
    per = etmpc.simulate(
        etmpc.Unicycle(dt=s.dt), etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger(every=3)), s.x0, 7, REF
    )
    assert (per.trigger_rules == "periodic").tolist() == [False, True, True, True, True, True, True]
    assert per.triggered.tolist() == [True, False, False, True, False, False, True]


def test_closed_loop_cost_is_the_mpcs_own_cost_along_the_run():
    ctrl, s = paper_controller("standard_etmpc")
    res = etmpc.simulate(etmpc.Unicycle(dt=s.dt, delta=s.delta), ctrl, s.x0, s.steps, s.reference)
    e = res.states - np.asarray(s.reference)
    hand = sum(
        e[k] @ (2 * np.eye(3)) @ e[k] + res.inputs[k] @ (0.5 * np.eye(2)) @ res.inputs[k] for k in range(s.steps)
    )
    hand += e[-1] @ np.eye(3) @ e[-1]
    assert res.summary()["closed_loop_cost"] == pytest.approx(hand, rel=1e-12)
    assert res.summary()["tracking_cost"] == pytest.approx(float(np.sum(e**2)), rel=1e-12)
    # centred on another input (a trial compared runs whose u_ref differed): by hand as well
    u0 = np.array([0.3, -0.1])
    shifted = sum((res.inputs[k] - u0) @ (0.5 * np.eye(2)) @ (res.inputs[k] - u0) for k in range(s.steps))
    moved = hand - sum(res.inputs[k] @ (0.5 * np.eye(2)) @ res.inputs[k] for k in range(s.steps)) + shifted
    assert res.closed_loop_cost(u_ref=u0) == pytest.approx(moved, rel=1e-12)
    assert res.closed_loop_cost(u_ref=np.zeros(2)) == pytest.approx(hand, rel=1e-12)
    for bad in ([0.3], [np.nan, 0.0]):
        with pytest.raises(etmpc.InvalidArgumentError, match="^u_ref:"):
            res.closed_loop_cost(u_ref=bad)


def runaway(safety):
    """A double integrator whose plant has an unmodelled unstable drift, under the paper's rule
    with a tiny κ: only the horizon lapse would trigger."""
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    mpc = etmpc.MPC(
        etmpc.LinearSystem(A, B),
        horizon=30,
        Q=np.eye(2),
        R=[[0.1]],
        P=np.eye(2),
        u_min=[-2],
        u_max=[2],
        x_min=[-5, -5],
        x_max=[5, 5],
    )
    consts = etmpc.Constants(
        lf=float(np.linalg.norm(A, 2)), lg=0.0, lv=10.0, lc=10.0, alpha=0.5, w=2.0, horizon=30, kappa=1e-12
    )
    ctrl = etmpc.EventTriggeredMPC(
        mpc, consts.paper_trigger(sigma=0.5, bound=0.01), constants=consts, safety=safety, safety_box=([-2, -2], [2, 2])
    )
    drift = etmpc.LinearSystem(np.array([[1.0, 0.1], [0.1, 1.02]]), B)
    return etmpc.simulate(drift, ctrl, [1.0, 0.0], 30, [0.0, 0.0])


def test_the_safety_rule_forces_solves_on_a_plant_that_runs_away():
    unsafe, safe = runaway(False), runaway(True)
    assert unsafe.triggered.sum() == 1  # the paper's rule never fires again within the horizon
    assert np.abs(unsafe.states).max() > 5  # and the stale plan lets the state run away (6.9)
    rules = {r for r, t in zip(safe.trigger_rules, safe.triggered) if t}
    assert "bound_exceeded" in rules and safe.summary()["safety_solves"] > 0
    assert np.abs(safe.states).max() <= 1.0 + 1e-9 and np.abs(safe.states[-1]).max() < 0.3  # held and brought back
    # The recorded threshold is the one the rule used: every error-forced solve passed it, every
    # step that did not solve stayed within it; with the rule off nothing is recorded.
    # Here every forced solve is the one-step error above the bound in force (0.01 < the drift's).
    sides = dict(zip(("lhs", "rhs"), safe.trigger_sides.T))
    exceeded = np.array([r == "bound_exceeded" for r in safe.trigger_rules])
    assert exceeded.any() and np.all(sides["rhs"][exceeded] == 0.01) and np.all(sides["lhs"][exceeded] > 0.01)
    assert np.all(np.isnan(unsafe.safety_threshold))
    # The default threshold ("margin") is here the "measured" one, recomputed from the recorded
    # one-step errors: their sum since the last solve (plus the 1e-9 rounding floor); the state
    # stays outside the ball where margin leaves it out, and the box margin is the larger.
    m = np.linalg.norm(safe.disturbance - safe.disturbance_predicted, axis=1)
    expected, total = np.full(len(safe.triggered), np.nan), 0.0
    for k in range(1, len(safe.triggered)):
        total = (0.0 if safe.triggered[k - 1] else total) + m[k - 1]
        expected[k] = total + 1e-9 * (1 + np.linalg.norm(safe.states[k]))
    np.testing.assert_allclose(safe.safety_threshold[1:], expected[1:], rtol=1e-12)
    # In the paper's run most steps do not solve: there the error stayed within the threshold.
    s = paper.Setting()
    run = paper.run_one("lssvr_etmpc", s, paper.constants_for(s, kappa=5.709e-5))  # the calibrated κ
    # (The quiet region's steps defer to the trigger's own error check, Lemma 1's radius.)
    kept = ~run.triggered & np.isfinite(run.safety_threshold) & (np.array(run.trigger_rules) != "quiet")
    assert kept.sum() >= 5 and np.all(run.prediction_errors[kept] <= run.safety_threshold[kept])


def test_a_plant_exception_keeps_the_partial_run():
    class Breaks:
        calls = 0

        def f(self, x, u):
            Breaks.calls += 1
            if Breaks.calls == 6:
                raise OSError("sensor lost")
            return etmpc.Unicycle(dt=T).f(x, u)

    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger())
    with pytest.raises(etmpc.SimulationError, match="step 5: OSError: sensor lost") as info:
        etmpc.simulate(Breaks(), ctrl, [0, 0, 0], 10, REF)
    res = info.value.result
    assert isinstance(info.value.__cause__, OSError)
    assert len(res.inputs) == 6 and res.states.shape == (6, 3)


def test_the_lqr_default_stabilises_the_linearisation_and_matches_scipy():
    scipy_linalg = pytest.importorskip("scipy.linalg")
    A, B = np.array([[1.0, 0.1], [0.3, 1.02]]), np.array([[0.005], [0.1]])  # open-loop unstable
    Q, R = np.diag([2.0, 1.0]), np.array([[0.1]])
    h = etmpc.lqr_terminal_controller(etmpc.LinearSystem(A, B), Q, R, [0.0, 0.0])
    P = scipy_linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    np.testing.assert_allclose(h.K, K, rtol=1e-8)
    assert max(abs(np.linalg.eigvals(A))) > 1 > max(abs(np.linalg.eigvals(A - B @ h.K)))
    np.testing.assert_allclose(h([1.0, -1.0]), -K @ [1.0, -1.0])
    clipped = etmpc.lqr_terminal_controller(etmpc.LinearSystem(A, B), Q, R, [0.0, 0.0], u_min=[-0.5], u_max=[0.5])
    assert clipped([10.0, 0.0])[0] == -0.5
    # its terminal radius is the ball where it does not saturate: on its boundary, along K, h
    # reaches the bound; an unbounded input never saturates; a u_ref on its bound leaves none
    r = clipped.terminal_radius
    assert r == pytest.approx(0.5 / np.linalg.norm(K))
    along = K[0] / np.linalg.norm(K[0])
    assert abs(clipped(r * along)[0]) == pytest.approx(0.5) and abs(clipped(1.01 * r * along)[0]) == 0.5
    assert h.terminal_radius == np.inf
    on_bound = etmpc.lqr_terminal_controller(etmpc.LinearSystem(A, B), Q, R, [0.0, 0.0], [0.5], [-0.5], [0.5])
    assert on_bound.terminal_radius == 0.0
    # an uncontrollable unstable mode is reported
    with pytest.raises(etmpc.InvalidArgumentError, match="^system:"):
        etmpc.lqr_terminal_controller(
            etmpc.LinearSystem(np.diag([1.2, 0.5]), np.array([[0.0], [1.0]])), Q, R, [0.0, 0.0]
        )


class _CartWithItsOwnH:
    """A double integrator (a Python system) that carries its own terminal controller."""

    nx, nu, dt = 2, 1, 0.1

    def __init__(self, h=None):
        self.calls, self._h = [], h

    def f(self, x, u):
        return np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]])

    def jacobians(self, x, u):
        return np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [0.1]])

    def terminal_controller(self, reference, u_ref, u_min, u_max):
        self.calls.append((np.array(reference), np.array(u_ref), np.array(u_min), np.array(u_max)))
        if self._h is not None:
            return self._h
        return lambda x: np.clip(-(np.asarray(x) - reference) @ [1.0, 1.5], u_min, u_max)


def test_the_default_terminal_controller_asks_the_system_then_the_registry_then_the_lqr():
    from etmpc.terminal import _DEFAULT_TERMINAL, _Lqr, default_terminal_controller

    # 1. a system's own method, given the reference, u_ref and the input box
    cart = _CartWithItsOwnH()
    h = default_terminal_controller(cart, np.eye(2), [[0.1]], [0.5, 0.0], [0.2], [-1.0], [1.0])
    assert not isinstance(h, _Lqr) and h([0.5, 0.0])[0] == 0.0 and h([10.0, 0.0])[0] == -1.0
    np.testing.assert_array_equal(cart.calls[0][0], [0.5, 0.0])
    assert [c.tolist() for c in cart.calls[0][1:]] == [[0.2], [-1.0], [1.0]]
    with pytest.raises(etmpc.InvalidArgumentError, match="^system: terminal_controller.*returned int"):
        default_terminal_controller(_CartWithItsOwnH(h=3), np.eye(2), [[0.1]], [0.0, 0.0], [0.0], [-1.0], [1.0])
    # ... and the controller takes it at each reset
    mpc = etmpc.MPC(cart, horizon=5, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
    ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=3), safety=False)
    ctrl.reset([0.5, 0.0])
    assert len(cart.calls) == 2 and ctrl._run.h(np.array([0.5, 0.0]))[0] == 0.0
    # 2. the compiled unicycle, which cannot carry the method: its registry entry, with the box
    assert etmpc.Unicycle in _DEFAULT_TERMINAL and not hasattr(etmpc.Unicycle(dt=T), "terminal_controller")
    h = default_terminal_controller(etmpc.Unicycle(dt=T), np.eye(3), np.eye(2), REF, [0.0, 0.0], [-1, -1], [1.5, 0.5])
    np.testing.assert_array_equal(
        h(np.zeros(3)), etmpc.unicycle_terminal_controller(REF, v_max=1.5, w_max=0.5)(np.zeros(3))
    )
    # 3. any other system: the LQR, centred on u_ref; a not stabilisable one falls back to u_ref
    lin = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
    h = default_terminal_controller(lin, np.eye(2), [[0.1]], [0.0, 0.0], [0.3], [-1.0], [1.0])
    assert isinstance(h, _Lqr) and h.u_ref.tolist() == [0.3]
    stuck = etmpc.LinearSystem(np.diag([1.2, 0.5]), np.array([[0.0], [1.0]]))
    with pytest.warns(RuntimeWarning, match="falls back to u_ref"):
        h = default_terminal_controller(stuck, np.eye(2), [[0.1]], [0.0, 0.0], [0.25], [-1.0], [1.0])
    assert h(np.array([3.0, 3.0])).tolist() == [0.25]


def test_the_sampled_lipschitz_constant_bounds_every_observed_slope_and_is_below_the_global_bound():
    rng = np.random.default_rng(3)
    Z = rng.uniform(-2, 2, size=(150, 3))  # z = (x1, x2, u)
    D = np.column_stack([np.sin(Z[:, 0]) * Z[:, 2], 0.5 * np.cos(Z[:, 1])])
    g = etmpc.LSSVR(gamma=0.5, c=1e3).fit(Z, D)
    lg = etmpc.bounds.sampled_lipschitz(g, Z)
    for i in range(0, 150, 7):
        for j in range(1, 150, 11):
            if i != j:
                swapped = np.r_[Z[j, :2], Z[i, 2]]
                slope = np.linalg.norm(g.predict_one(Z[i]) - g.predict_one(swapped)) / np.linalg.norm(
                    Z[i, :2] - Z[j, :2]
                )
                assert slope <= lg * (1 + 1e-12)
    assert all(np.linalg.norm(g.jacobian(z)[:, :2], 2) <= lg * (1 + 1e-12) for z in Z)
    assert lg < g.lipschitz_bound()
    c = etmpc.Constants.compute(
        etmpc.LinearSystem(np.eye(2), np.ones((2, 1))),
        Q=np.eye(2),
        R=[[1.0]],
        P=np.eye(2),
        x_min=[-2, -2],
        x_max=[2, 2],
        u_min=[-2],
        u_max=[2],
        reference=[0, 0],
        horizon=5,
        compensator=g,
        lg="sampled",
        lg_samples=Z,
    )
    assert c.lg == pytest.approx(lg) and c.sources["lg"] == "sampled"
    with pytest.raises(etmpc.InvalidArgumentError, match="^lg:"):
        etmpc.Constants.compute(
            etmpc.LinearSystem(np.eye(2), np.ones((2, 1))),
            Q=np.eye(2),
            R=[[1.0]],
            P=np.eye(2),
            x_min=[-2, -2],
            x_max=[2, 2],
            u_min=[-2],
            u_max=[2],
            reference=[0, 0],
            horizon=5,
            lg="sampled",
        )


def test_calibrate_kappa_reaches_its_target_on_another_system():
    # a double integrator whose plant has an unmodelled, state-dependent force
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])

    def plant(x, u):
        return A @ x + B @ u + np.array([0.0, 0.05 * np.sin(2 * x[0])])

    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=20, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-2], u_max=[2])

    def make(kappa):
        consts = etmpc.Constants(
            lf=float(np.linalg.norm(A, 2)), lg=0.0, lv=10.0, lc=10.0, alpha=0.5, w=2.0, horizon=20, kappa=kappa
        )
        return etmpc.EventTriggeredMPC(
            mpc, consts.measured_error_trigger(sigma=0.5, bound=0.002), constants=consts, safety=False
        )

    def count(kappa):
        return etmpc.simulate(plant, make(kappa), [3.0, 0.0], 30, [0.0, 0.0]).triggered.sum()

    # the count is step-like here (2, 10 or 30 triggers) and grows with κ
    assert count(1e-4) == 2 and count(0.05) == 10 and count(1.0) == 30
    for target in (10, 1 / 3):
        kappa = etmpc.calibrate_kappa(make, plant, [3.0, 0.0], 30, [0.0, 0.0], target=target)
        assert count(kappa) == 10, (target, kappa)
    with pytest.raises(etmpc.InvalidArgumentError, match="^target:"):
        etmpc.calibrate_kappa(make, plant, [3.0, 0.0], 30, [0.0, 0.0], target=1.5)


@pytest.mark.parametrize("n, m", [(2, 1), (4, 2)])
def test_plots_work_for_any_number_of_states_and_inputs(tmp_path, n, m):
    rng = np.random.default_rng(n)
    A = np.eye(n) + 0.1 * np.diag(np.ones(n - 1), 1)
    B = 0.1 * rng.normal(size=(n, m))
    mpc = etmpc.MPC(
        etmpc.LinearSystem(A, B), horizon=10, Q=np.eye(n), R=0.1 * np.eye(m), P=np.eye(n), u_min=[-1] * m, u_max=[1] * m
    )

    def plant(x, u):
        return A @ x + B @ u + 0.01 * np.sin(x)

    learner = etmpc.OnlineLSSVR(window=30, gamma=0.5, c=1e3)
    results = []
    for ctrl in (
        etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), name="periodic"),
        etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=3), learner=learner, name="learned"),
    ):
        results.append(etmpc.simulate(plant, ctrl, np.ones(n), 12, np.zeros(n)))
    for r in results:
        fig = r.plot()
        _check_drawn(fig, r)
        r.plot(tmp_path / f"{r.name}.png")  # the same figure, written: 9 in wide at 110 dpi
        assert png_size(tmp_path / f"{r.name}.png")[0] == 990
    fig = etmpc.plot.compare(results)
    for j, r in enumerate(results):
        for i in range(n):  # each run's states, and its cumulative solves in the last panel
            assert has_line(fig.axes[i], r.time, r.states[:, i])
        assert has_line(fig.axes[-1], r.time[:-1], np.cumsum(r.triggered))
        legend = fig.axes[0].get_legend().get_texts()[j].get_text()
        assert legend.startswith(f"{r.name}: {int(r.triggered.sum())} solves")
    # a dict's keys label its runs (a researcher's {"learned": res, ...} showed the runs' names)
    fig = etmpc.plot.compare({"A": results[0], "B": results[1]})
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts[0].startswith("A: ") and texts[1].startswith(f"B: {int(results[1].triggered.sum())} solves")
    etmpc.plot.compare(results, tmp_path / "compare.png")
    assert png_size(tmp_path / "compare.png") == (990, 220 * (n + m + 1))
    fig = results[1].plot()
    assert len(fig.axes) == 6  # the learned run has the disturbance panel
    # A LinearSystem has no sample time: the axes count steps; the unicycle's show time.
    assert results[0].dt is None and {a.get_xlabel() for a in fig.axes} == {"step k"}
    timed = etmpc.simulate(
        etmpc.Unicycle(dt=0.2), etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger()), [0, 0, 0], 3, REF
    )
    assert timed.dt == 0.2 and timed.time[-1] == pytest.approx(0.6)
    assert {a.get_xlabel() for a in timed.plot().axes} == {"t (dt = 0.2)"}
    with pytest.raises(etmpc.InvalidArgumentError, match="^state_names:"):
        results[0].plot(tmp_path / "bad.png", state_names=["only one"] * (n + 1))


def _check_drawn(fig, r):
    """plot_result's panels draw the run's own arrays: states, inputs, the rules' two sides, the
    prediction error against the bound and, after learning, the disturbance."""
    n, m = r.states.shape[1], r.inputs.shape[1]
    rows = len(fig.axes) - (5 if np.any(r.disturbance_predicted != 0) else 4)
    ax = fig.axes
    for i in range(n):
        assert has_line(ax[i if rows > 1 else 0], r.time, r.states[:, i])
    for i in range(m):
        assert has_line(ax[rows], r.time[:-1], r.inputs[:, i])
    sides = r.trigger_sides
    for gid, col in (("lhs", 0), ("rhs", 1)):
        x, y = by_gid(ax[rows + 2], gid)
        np.testing.assert_array_equal(x, r.time[:-1])
        np.testing.assert_array_equal(y, sides[:, col])  # every side, ≤ 0 ones too (symlog)
    assert np.isfinite(by_gid(ax[rows + 2], "lhs")[1]).sum() == np.sum(np.isfinite(sides[:, 0]))
    assert ax[rows + 2].get_yscale() == "symlog"
    x, y = by_gid(ax[rows + 3], "error")
    np.testing.assert_array_equal(y, np.where(r.prediction_errors > 0, r.prediction_errors, np.nan))
    assert "multi-step" in ax[rows + 3].get_title() and "one-step bound" in ax[rows + 3].get_title()
    if np.any(np.isfinite(r.eps)):
        np.testing.assert_array_equal(by_gid(ax[rows + 3], "bound")[1], r.eps)
    if len(ax) > rows + 4:
        for i in range(n):
            assert has_line(ax[rows + 4], r.time[:-1], r.disturbance[:, i])
            assert has_line(ax[rows + 4], r.time[:-1], r.disturbance_predicted[:, i])


def test_the_time_axis_says_what_it_counts_the_sample_time_or_the_step():
    import matplotlib.pyplot as plt

    def run(system):
        ctrl = etmpc.EventTriggeredMPC(
            etmpc.MPC(system, horizon=5, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1]),
            etmpc.PeriodicTrigger(every=2),
        )
        return etmpc.simulate(system, ctrl, [1.0, 0.0], 6, [0.0, 0.0])

    A, B = np.array([[1.0, 0.05], [0.0, 1.0]]), np.array([0.00125, 0.05])
    steps = run(etmpc.LinearSystem(A, B))  # no sample time: the axis counts steps

    class Sampled:  # the same system with dt = 0.05 (a Python system carries its dt)
        dt = 0.05
        inner = etmpc.LinearSystem(A, B)

        def f(self, x, u):
            return self.inner.f(x, u)

        def jacobians(self, x, u):
            return self.inner.jacobians(x, u)

    timed = run(Sampled())
    assert steps.dt is None and timed.dt == 0.05
    np.testing.assert_allclose(timed.time, 0.05 * steps.time)
    for res, label in ((timed, "t (dt = 0.05)"), (steps, "step k")):
        fig = res.plot()
        assert {a.get_xlabel() for a in fig.axes} == {label}  # every panel of the result figure
        assert etmpc.plot.compare([res, res]).axes[-1].get_xlabel() == label  # the shared axis of compare
        fig, ax = plt.subplots()
        etmpc.plot.triggers(ax, res)  # and an axis-level function drawn into one's own figure
        assert ax.get_xlabel() == label
        plt.close("all")
    # overlaid runs of different sample times: no one dt labels their axis
    assert etmpc.plot.compare([timed, steps]).axes[-1].get_xlabel() == "t (each run's own dt)"
    plt.close("all")


def test_every_panel_has_a_y_label_and_the_time_unit_when_given():
    # A researcher's figures went to a paper without y labels; a trial's x axis read "t (dt = 5)".
    s = paper.Setting(steps=12)
    res = paper.run_one("lssvr_etmpc", s, paper.constants_for(s, kappa=5.709e-5))
    fig = res.plot(input_names=["v", "omega"], time_unit="s")
    labels = [a.get_ylabel() for a in fig.axes]
    assert labels == ["state", "input", "solve", "rule side (symlog)", "‖x − x̂‖", "d, g"]
    assert {a.get_xlabel() for a in fig.axes} == {"t [s] (dt = 0.2 s)"}
    assert etmpc.plot.compare([res], time_unit="s").axes[-1].get_xlabel() == "t [s] (dt = 0.2 s)"
    # one state per panel: each panel names its state
    many = etmpc.plot.plot_result(
        dataclasses.replace(res, states=res.states * [1, 100, 1]), state_names=["x", "y", "z"]
    )
    assert [a.get_ylabel() for a in many.axes[:3]] == ["x", "y", "z"]
    # more than MAX_STATES_PER_PANEL states of one scale: a panel each too (a trial's quadrotor)
    tiled = {k: np.tile(getattr(res, k), 2) for k in ("states", "reference", "disturbance", "disturbance_predicted")}
    six = dataclasses.replace(res, **tiled)
    assert len(etmpc.plot.plot_result(six).axes) == 6 + 5
    # legends beside their panels, covering no data
    for a in fig.axes:
        fig.canvas.draw()
        box, frame = a.get_legend().get_window_extent(), a.get_window_extent()
        assert box.x0 >= frame.x1, a.get_title()
    # a safety threshold of 0 (no place on the log scale) is marked along the panel's bottom
    assert "threshold:zero" not in [ln.get_gid() for ln in fig.axes[4].get_lines()]  # none in this run
    threshold = res.safety_threshold.copy()
    threshold[[2, 5]] = 0.0
    x, _ = by_gid(dataclasses.replace(res, safety_threshold=threshold).plot().axes[4], "threshold:zero")
    np.testing.assert_array_equal(x, res.time[[2, 5]])
    # the symlog panel labels a few ticks, not one per decade on both sides of 0
    sides = res.trigger_sides.copy()
    have = np.flatnonzero(np.isfinite(sides[:, 0]))
    sides[have[0], 0], sides[have[1], 0] = -1e3, 1e-12
    ax = dataclasses.replace(res, trigger_sides=sides).plot().axes[3]
    lo, hi = ax.get_ylim()
    shown = [t for t in ax.get_yticks() if lo <= t <= hi]
    assert 3 <= len(shown) <= etmpc.plot.MAX_SYMLOG_TICKS and 0.0 in shown
    import matplotlib.pyplot as plt

    plt.close("all")


def test_the_result_plot_draws_the_rule_sides_of_a_paper_trigger():
    # A run whose rules have sides: the panel draws them, left and right, at every step with one.
    s = paper.Setting(steps=12)
    consts = paper.constants_for(s, kappa=5.709e-5)
    res = paper.run_one("lssvr_etmpc", s, consts)
    assert np.sum(res.trigger_sides[:, 0] > 0) >= 5  # the negative control: there are sides to draw
    _check_drawn(res.plot(), res)


def test_the_rule_sides_panel_draws_negative_left_sides_visibly():
    # (21)'s left side goes negative where L_Z_j·growth_j falls with j (the quadruple tank's, down to
    # −0.28): drawn below the linear band around 0 with their own marker, not dropped as on a log axis
    s = paper.Setting(steps=12)
    res = paper.run_one("lssvr_etmpc", s, paper.constants_for(s, kappa=5.709e-5))
    sides = res.trigger_sides.copy()
    have = np.flatnonzero(np.isfinite(sides[:, 0]))
    assert have.size >= 3  # the negative control: there are sides to draw
    sides[have[:2], 0] = [-0.28, -0.0059]
    fig = dataclasses.replace(res, trigger_sides=sides).plot()
    rows = len(fig.axes) - 5
    ax = fig.axes[rows + 2]
    np.testing.assert_array_equal(by_gid(ax, "lhs")[1], sides[:, 0])
    x, y = by_gid(ax, "lhs:negative")
    np.testing.assert_array_equal(y, [-0.28, -0.0059])
    np.testing.assert_array_equal(x, res.time[have[:2]])
    assert ax.get_yscale() == "symlog" and ax.get_ylim()[0] < -0.28
    assert any("left side < 0" in t.get_text() for t in ax.get_legend().get_texts())
    # the transform puts them below 0 and above nothing: their pixels lie under the zero line's
    to_px = ax.transData.transform
    assert all(to_px((xi, yi))[1] < to_px((xi, 0.0))[1] for xi, yi in zip(x, y))
    assert "lhs:negative" not in [ln.get_gid() for ln in res.plot().axes[rows + 2].get_lines()]


def test_the_paper_figure_takes_any_subset_of_its_runs(tmp_path):
    s = paper.Setting(steps=8)
    consts = paper.constants_for(s)
    runs = {"periodic_mpc": paper.run_one("periodic_mpc", s, consts)}
    paper.figure(runs, tmp_path / "fig.png", s)
    assert png_size(tmp_path / "fig.png") == (1650, 880)
    r = runs["periodic_mpc"]
    fig = paper.figure(runs)  # (a) the path, (d) the inputs of the one run given
    assert has_line(fig.axes[0], r.states[:, 0], r.states[:, 1])
    assert has_line(fig.axes[3], r.time[:-1], r.inputs[:, 0]) and has_line(fig.axes[3], r.time[:-1], r.inputs[:, 1])


def test_tradeoff_runs_on_a_small_grid_and_writes_its_files(tmp_path, capsys):
    out = tmp_path / "t"
    assert (
        main(["tradeoff", "--kappas", "1e-6,1", "--sigmas", "0.5", "--steps", "12", "--out", str(out), "--json"]) == 0
    )
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((out / "tradeoff.json").read_text())
    assert png_size(out / "tradeoff.png") == (880, 550)  # 8 × 5 in at 110 dpi
    for data in (printed, saved):
        rows = data["controllers"]["standard_etmpc"]
        assert {r["kappa"] for r in rows} == {1e-6, 1.0} and set(data["controllers"]) == {
            "standard_etmpc",
            "lssvr_etmpc",
        }
        assert all(set(r) == {"kappa", "sigma", "triggers", "closed_loop_cost", "tracking_cost"} for r in rows)
    by_kappa = {r["kappa"]: r["triggers"] for r in saved["controllers"]["standard_etmpc"]}
    assert by_kappa[1.0] == 12 and by_kappa[1e-6] < 12  # every step at κ = 1, few solves at 1e-6
    # the front keeps only rows no other row beats in both solves and cost
    from etmpc.experiments.tradeoff import front

    rows = [
        {"triggers": 3, "closed_loop_cost": 10.0},
        {"triggers": 5, "closed_loop_cost": 12.0},
        {"triggers": 6, "closed_loop_cost": 8.0},
    ]
    assert [r["triggers"] for r in front(rows)] == [3, 6]


def test_a_lost_tradeoff_task_is_listed_as_failed_and_left_out_of_its_front(tmp_path):
    from etmpc.experiments import tradeoff

    with ReverseExecutor(4, lose={2}) as ex:
        result = tradeoff.run_tradeoff([1e-6, 1.0], [0.5], steps=12, progress=False, executor=ex, out=tmp_path)
    assert ex.order == [3, 2, 1, 0]
    assert result["failed"] == [
        {"controller": "lssvr_etmpc", "kappa": 1e-6, "sigma": 0.5, "error": "ConnectionResetError: worker lost"}
    ]
    assert [r["kappa"] for r in result["controllers"]["standard_etmpc"]] == [1e-6, 1.0]
    assert [r["kappa"] for r in result["controllers"]["lssvr_etmpc"]] == [1.0]
    assert [r["kappa"] for r in result["fronts"]["lssvr_etmpc"]] == [1.0]
    serial = tradeoff.run_tradeoff([1e-6, 1.0], [0.5], steps=12, progress=False)
    assert result["controllers"]["standard_etmpc"] == serial["controllers"]["standard_etmpc"]
    with open(tmp_path / "tradeoff.csv", newline="") as fh:
        assert [r["status"] for r in csv.DictReader(fh)] == ["ok", "ok", "failed", "ok"]


def test_an_unwritable_out_folder_is_reported_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["tradeoff", "--out", str(blocker / "below"), "--steps", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0]


def test_the_three_triggers_implement_the_protocol_and_a_custom_rule_works():
    c = etmpc.Constants(lf=1.1, lg=0.0, lv=1.0, lc=1.0, alpha=0.5, w=2.0, horizon=10)
    for trig in (etmpc.PeriodicTrigger(), c.paper_trigger(0.5, 0.1), c.measured_error_trigger(0.5)):
        assert isinstance(trig, etmpc.Trigger)

    class EveryOther:
        """A rule of one's own: solve at every second step."""

        def reset(self):
            self.k = 0

        def solved(self, x_err):
            pass

        def check(self, x_err, e):
            self.k += 1
            return etmpc.SafetyDecision("every_other", 0.0, 0.0, self.k, solve=self.k % 2 == 1)

    res = etmpc.simulate(
        etmpc.Unicycle(dt=T), etmpc.EventTriggeredMPC(nominal_mpc(), EveryOther(), safety=False), [0, 0, 0], 6, REF
    )
    assert res.triggered.tolist() == [True, False, True, False, True, False]
    with pytest.raises(etmpc.InvalidArgumentError, match="^trigger: .*missing reset"):
        etmpc.EventTriggeredMPC(nominal_mpc(), object())


@pytest.mark.parametrize("command", ["paper", "demo", "sweep", "tradeoff"])
def test_every_command_checks_its_out_folder_first(tmp_path, capsys, command):
    blocker = tmp_path / "file"
    blocker.write_text("")
    for out in (blocker, blocker / "below"):
        assert main([command, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"etmpc {command}: error: --out:")


def test_defects_found_by_a_new_user_stay_fixed():
    c = etmpc.Constants(lf=1.1, lg=0.0, lv=1.0, lc=1.0, alpha=0.5, w=2.0, horizon=10, kappa=1e-9)
    plant = etmpc.Unicycle(dt=T, delta=0.4)
    # a trigger without a disturbance bound (0) does not make the safety rule fire on every error
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), c.measured_error_trigger(sigma=0.5))
    res = etmpc.simulate(plant, ctrl, [0, 0, 0], 20, REF)
    assert res.summary()["safety_solves"] == 0 and res.triggered.sum() < 20
    # step(x) acts on the newest measurement, never silently on another one
    ctrl.reset(REF)
    ctrl.observe([0, 0, 0])
    with pytest.raises(etmpc.InvalidArgumentError, match="^x: differs"):
        ctrl.step([1, 1, 0])
    # no result before a step; a partial run's cost has no terminal term
    ctrl.reset(REF)
    with pytest.raises(etmpc.InvalidArgumentError, match="^result:"):
        ctrl.result()
    x = np.zeros(3)
    for _ in range(3):
        x = plant.f(x, ctrl.step(x))
    partial = ctrl.result()
    e = partial.states - np.asarray(REF)
    assert partial.closed_loop_cost() == pytest.approx(
        sum(e[k] @ (2 * np.eye(3)) @ e[k] + partial.inputs[k] @ (0.5 * np.eye(2)) @ partial.inputs[k] for k in range(3))
    )
    # bad arguments are named
    for kwargs, arg in [
        ({"safety_box": ([np.nan, -1, -1], [1, 1, 1])}, "safety_box"),
        ({"learner": etmpc.OnlineLSSVR(window=20), "pretrain": (np.zeros((5, 5)), np.zeros((5, 1)))}, "pretrain"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=f"^{arg}:"):
            etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger(), **kwargs)
    with pytest.raises(etmpc.InvalidArgumentError, match="^iters:"):
        etmpc.calibrate_kappa(lambda k: ctrl, plant, [0, 0, 0], 5, REF, target=2, iters=0)


def test_a_non_finite_state_or_reference_is_named_by_its_entry_and_constants_refuse_an_outside_reference():
    # a new user's NaN in x0 read "x0: needs 4 finite entries, got (4,)": the shape was right
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger())
    plant = etmpc.Unicycle(dt=T)
    with pytest.raises(etmpc.InvalidArgumentError, match=r"^x0: needs 3 finite entries, entry 1 is nan$"):
        etmpc.simulate(plant, ctrl, [0.0, np.nan, 0.0], 3, REF)
    with pytest.raises(etmpc.InvalidArgumentError, match=r"^reference: needs 3 finite entries, entry 2 is inf$"):
        etmpc.simulate(plant, ctrl, [0.0, 0.0, 0.0], 3, [5.0, 8.0, np.inf])
    assert etmpc.simulate(plant, ctrl, [0.0, 0.0, 0.0], 3, REF).triggered.all()  # usable afterwards
    # constants around an r* outside their box had a negative box distance, refused later by a
    # trigger's kappa_rel, an argument the user never gave
    sys = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
    box = dict(Q=np.eye(2), R=[[0.1]], P=np.eye(2), x_min=[-0.5, -1], x_max=[0.5, 1], u_min=[-1], u_max=[1], horizon=5)
    with pytest.raises(
        etmpc.InvalidArgumentError, match=r"^reference: entry 0 = 0.8 lies outside the box .*\[-0.5, 0.5\]"
    ):
        etmpc.Constants.compute(sys, reference=[0.8, 0.0], **box)
    assert etmpc.Constants.compute(sys, reference=[0.5, 0.0], **box).box_distance == 0.0  # on the face: allowed


def test_a_non_finite_pretraining_value_is_named_by_its_array_row_and_column():
    Z, D = np.zeros((6, 5)), np.zeros((6, 3))
    for arr, name in ((Z, "Z"), (D, "D")):
        arr[3, 1] = np.nan
        with pytest.raises(etmpc.InvalidArgumentError) as err:
            etmpc.EventTriggeredMPC(
                nominal_mpc(), etmpc.PeriodicTrigger(), learner=etmpc.OnlineLSSVR(window=300), pretrain=(Z, D)
            )
        assert str(err.value) == f"pretrain: {name}: contains a non-finite value (NaN) at row 3, column 1"
        arr[3, 1] = 0.0


def test_a_system_without_a_stabilising_linearisation_falls_back_to_zero_inputs_with_a_warning():
    # a double integrator whose input does not reach the unstable mode at the reference
    sys = etmpc.LinearSystem(np.diag([1.2, 0.5]), np.array([[0.0], [1.0]]))
    mpc = etmpc.MPC(sys, horizon=5, Q=np.eye(2), R=[[1.0]], P=np.eye(2), u_min=[-1], u_max=[1])
    ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=10))
    with pytest.warns(RuntimeWarning, match="not stabilisable"):
        res = etmpc.simulate(sys, ctrl, [0.1, 0.0], 8, [0.0, 0.0])
    np.testing.assert_array_equal(res.inputs[5:], 0.0)  # the plan ran out after 5 steps: h = 0


def test_calibrate_kappa_warns_where_the_count_jumps_past_the_target():
    # A controller that solves at every step above κ = 1e-10 and only when its plan lapses below:
    # no κ gives 8 solves in 20 steps, and the caller must hear so, with both sides of the jump.
    sys = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
    mpc = etmpc.MPC(sys, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])

    def make(kappa):
        every = 1 if kappa > 1e-10 else 25
        return etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=every), safety=False)

    with pytest.warns(UserWarning, match=r"closest trigger count to the target 8 is \d+ .*jumps from \d+ .* to 20"):
        kappa, count = etmpc.calibrate_kappa(make, sys, [1.0, 0.0], 20, [0, 0], target=8, iters=12, full_output=True)
    assert count != 8 and count == etmpc.simulate(sys, make(kappa), [1.0, 0.0], 20, [0, 0]).triggered.sum()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a reachable target: no warning
        etmpc.calibrate_kappa(make, sys, [1.0, 0.0], 20, [0, 0], target=20, iters=12)


class _Pendulum:
    """θ, ω of a damped pendulum (Euler, dt = 0.05) with an actuator gain."""

    nx, nu, dt = 2, 1, 0.05

    def __init__(self, gain=1.0):
        self.gain = gain

    def f(self, x, u):
        return np.array(
            [x[0] + self.dt * x[1], x[1] + self.dt * (-9.81 * np.sin(x[0]) - 0.1 * x[1] + self.gain * u[0])]
        )

    def jacobians(self, x, u):
        A = np.array([[1.0, self.dt], [-self.dt * 9.81 * np.cos(x[0]), 1 - 0.1 * self.dt]])
        return A, np.array([[0.0], [self.dt * self.gain]])


def _actuator_mismatch_data(model, plant, n=300):
    rng = np.random.default_rng(0)
    Z = np.column_stack([rng.uniform(0, 1, n), rng.uniform(-2, 2, n), rng.uniform(-10, 10, n)])
    D = np.array([plant.f(z[:2], z[2:]) - model.f(z[:2], z[2:]) for z in Z])
    return Z, D


def test_equilibrium_input_holds_the_model_and_the_learned_model_at_the_reference():
    model, plant = _Pendulum(), _Pendulum(gain=0.8)
    u = etmpc.equilibrium_input(model, [0.5, 0.0], u_min=[-10], u_max=[10])
    assert u == pytest.approx([9.81 * np.sin(0.5)], rel=1e-9)
    # With g fitted to the actuator mismatch: the plant's own equilibrium, 1.25× the nominal one.
    Z, D = _actuator_mismatch_data(model, plant)
    g = etmpc.LSSVR(gamma=0.5, c=1e4).fit(Z / [1, 2, 10], D)

    class Scaled:  # g in the units it was fitted in
        n_samples_ = 1

        def predict_one(self, z):
            return g.predict_one(np.asarray(z) / [1, 2, 10])

        def jacobian(self, z):
            return g.jacobian(np.asarray(z) / [1, 2, 10]) / [1, 2, 10]

    learned = etmpc.equilibrium_input(model, [0.5, 0.0], Scaled(), u_min=[-10], u_max=[10])
    assert learned == pytest.approx([9.81 * np.sin(0.5) / 0.8], rel=1e-3)
    # No input holds a double integrator's position with a velocity; none in the box holds θ = 1.4.
    with pytest.raises(etmpc.InvalidArgumentError, match="reference: no input in the box holds"):
        etmpc.equilibrium_input(etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1]), [0.0, 1.0])
    with pytest.raises(etmpc.errors.NoEquilibriumError, match="reference: no input") as raised:
        etmpc.equilibrium_input(model, [1.4, 0.0], u_min=[-5], u_max=[5])
    # the closest input is the largest torque, and its residual is the model's own at it
    assert isinstance(raised.value, etmpc.InvalidArgumentError)
    import pickle  # a worker process's error reaches its caller whole

    copy = pickle.loads(pickle.dumps(raised.value))
    assert str(copy) == str(raised.value) and copy.residual == raised.value.residual
    np.testing.assert_array_equal(copy.closest_input, raised.value.closest_input)
    np.testing.assert_allclose(raised.value.closest_input, [5.0], rtol=1e-9)
    r = np.array([1.4, 0.0])
    assert raised.value.residual == pytest.approx(np.linalg.norm(model.f(r, [5.0]) - r), rel=1e-9)
    with pytest.raises(etmpc.InvalidArgumentError, match="u0"):
        etmpc.equilibrium_input(model, [0.5, 0.0], u0=[1.0, 2.0])


def test_a_learned_model_holds_a_steady_state_of_the_plant_to_its_own_accuracy():
    # The plant's steady state is held by f + g only up to g's error (here noise of 1e-4 in the
    # data): the search's own 1e-6 · (1 + ‖r*‖) refused it; the threshold adds g's LOO error.
    model, plant = _Pendulum(), _Pendulum(gain=0.8)
    Z, D = _actuator_mismatch_data(model, plant, n=200)
    D = D + 1e-4 * np.random.default_rng(1).standard_normal(D.shape)
    g = etmpc.OnlineLSSVR(window=200, gamma=0.5, c=1e4, input_scale=[1, 2, 10])
    g.extend(Z, D)
    ref = [0.5, 0.0]
    u, res, r = etmpc.terminal._equilibrium_search(model, ref, g, [-10], [10], None, 1e-10)
    loo = float(np.max(np.linalg.norm(g.loo_residuals(), axis=1)))
    assert 1e-6 * (1 + np.linalg.norm(r)) < np.linalg.norm(res) < loo  # what the old threshold refused
    threshold = etmpc.terminal.equilibrium_threshold(ref, g)
    assert threshold == pytest.approx(1e-6 * (1 + 0.5) + loo, rel=1e-12)
    held = etmpc.equilibrium_input(model, ref, g, u_min=[-10], u_max=[10])
    assert held == pytest.approx([9.81 * np.sin(0.5) / 0.8], rel=1e-3)
    # The negative controls: a reference nothing holds (turning at 1 rad/s) is refused with the
    # learned model too, and the error names the closest input as a fixed u_ref to pass instead.
    with pytest.raises(etmpc.InvalidArgumentError, match=r"^reference: no input .* pass a fixed u_ref=\[") as err:
        etmpc.equilibrium_input(model, [0.3, 1.0], g, u_min=[-10], u_max=[10])
    assert "accepted up to" in str(err.value)
    assert etmpc.terminal.equilibrium_threshold(ref) == pytest.approx(1.5e-6)  # no compensator: the search's own


def test_a_least_squares_equilibrium_is_found_in_few_evaluations_and_is_scipys(monkeypatch):
    # A learned model with noise holds no input exactly: Gauss–Newton then converges only linearly,
    # and a trial's quadrotor spent 45 model evaluations per search creeping in the seventh digit.
    from scipy.optimize import least_squares

    model, plant = _Pendulum(), _Pendulum(gain=0.8)
    Z, D = _actuator_mismatch_data(model, plant, n=200)
    g = etmpc.OnlineLSSVR(window=200, gamma=0.5, c=1e4, input_scale=[1, 2, 10])
    g.extend(Z, D + 1e-4 * np.random.default_rng(1).standard_normal(D.shape))
    calls = []

    class Counted(_Pendulum):
        def f(self, x, u):
            calls.append(1)
            return super().f(x, u)

    ref = np.array([0.5, 0.3])  # a turning pendulum: no input holds it, a least-squares one exists

    def search():
        calls.clear()
        u, res, _ = etmpc.terminal._equilibrium_search(Counted(), ref, g, [-10], [10], [0.0], 1e-10, restarts=False)
        return u, res, len(calls)

    u, res, evaluations = search()

    def residual(v):
        return model.f(ref, v) + g.predict_one(np.r_[ref, v]) - ref

    oracle = least_squares(residual, [0.0], bounds=([-10], [10]), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert u == pytest.approx(oracle.x, rel=1e-6)
    assert np.linalg.norm(res) <= np.linalg.norm(oracle.fun) * (1 + 1e-9)
    assert evaluations <= 6
    # the negative control: without the stop on a negligible predicted gain it keeps creeping
    monkeypatch.setattr(etmpc.terminal, "STATIONARY_GAIN", 0.0)
    assert search()[2] > evaluations


def test_the_learners_accuracy_is_recomputed_every_few_updates_not_at_every_recentring(monkeypatch):
    # A window's leave-one-out residuals cost O(W³): at every solve they took half of a trial
    # quadrotor's step with u_ref="equilibrium".
    from etmpc.terminal import EQUILIBRIUM_ACCURACY_REFRESH

    model, plant = _Pendulum(), _Pendulum(gain=0.8)
    r = np.array([0.5, 0.3])  # held by no input: every re-centring needs the accuracy

    def run():
        mpc = etmpc.MPC(model, horizon=10, Q=np.diag([10.0, 1.0]), R=[[0.1]], P=np.diag([100.0, 10.0]),
                        u_min=[-10], u_max=[10], x_min=[-3, -10], x_max=[3, 10])  # fmt: skip
        learner = etmpc.OnlineLSSVR(window=100, gamma=0.5, c=1e4, input_scale=[1, 2, 10])
        ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=1), learner=learner,
                                       pretrain=_actuator_mismatch_data(model, plant, n=100))  # fmt: skip
        counted = []
        loo = learner.loo_residuals

        def counting():
            counted.append(loo())
            return counted[-1]

        learner.loo_residuals = counting
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            etmpc.simulate(plant, ctrl, [0.0, 0.0], 60, r, u_ref="equilibrium")
        cached = ctrl._data.accuracy_cache
        assert cached[0] is learner and 0 <= learner.n_updates_ - cached[1] < EQUILIBRIUM_ACCURACY_REFRESH
        return counted, cached

    counted, cached = run()
    assert 1 <= len(counted) <= 60 // EQUILIBRIUM_ACCURACY_REFRESH + 2
    # what it keeps is the largest norm of the residuals it last computed
    assert cached[2] == float(np.max(np.linalg.norm(counted[-1], axis=1))) > 0
    # the negative control: refreshed at every update it is recomputed at nearly every step
    monkeypatch.setattr(etmpc._learning, "EQUILIBRIUM_ACCURACY_REFRESH", 1)
    assert len(run()[0]) >= 50


def test_a_learned_equilibrium_input_tracks_a_held_set_point_without_offset():
    # θ* = 0.5 needs a holding torque, and the plant's actuator is 20 % weaker than the model's.
    # With u_ref = 0 the cost pulls the torque to zero (offset 0.26 rad); centred on the model's
    # equilibrium the weaker plant sags (0.08 rad); centred on the equilibrium of f + g, with g
    # learning the mismatch, the plant is held at θ*.
    model, plant = _Pendulum(), _Pendulum(gain=0.8)
    r = np.array([0.5, 0.0])

    def run(u_ref, learn):
        mpc = etmpc.MPC(model, horizon=20, Q=np.diag([10.0, 1.0]), R=[[0.1]], P=np.diag([100.0, 10.0]),
                        u_min=[-10], u_max=[10], x_min=[-3, -10], x_max=[3, 10])  # fmt: skip
        kw = {}
        if learn:
            learner = etmpc.OnlineLSSVR(window=300, gamma=0.5, c=1e4, input_scale=[1, 2, 10])
            kw = {"learner": learner, "pretrain": _actuator_mismatch_data(model, plant)}
        ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=1), **kw)
        return etmpc.simulate(plant, ctrl, [0.0, 0.0], 100, r, u_ref=u_ref)

    zeros, nominal, learned = run(None, False), run("equilibrium", False), run("equilibrium", True)
    offset = lambda res: abs(res.states[-1, 0] - r[0])  # noqa: E731
    assert offset(zeros) > 0.2 and offset(nominal) > 0.05
    assert offset(learned) < 1e-3
    assert learned.u_ref[-1] == pytest.approx([9.81 * np.sin(0.5) / 0.8], rel=1e-3)
    np.testing.assert_allclose(nominal.u_ref, 9.81 * np.sin(0.5))
    np.testing.assert_array_equal(zeros.u_ref, 0.0)
    # The closed-loop cost is the MPC's own, centred on the run's input reference.
    e, du = learned.states - r, learned.inputs - learned.u_ref
    manual = sum(e[k] @ learned.Q @ e[k] + du[k] @ learned.R @ du[k] for k in range(100)) + e[100] @ learned.P @ e[100]
    assert learned.closed_loop_cost() == pytest.approx(manual, rel=1e-12)


@pytest.mark.parametrize(
    "u_ref, match",
    [
        ([1.0, 2.0], "u_ref: needs 1"),
        ([20.0], "outside the input box"),
        ("equilibrum", "u_ref: must be"),
        ([np.nan], "u_ref"),
    ],
)
def test_a_bad_input_reference_is_rejected_at_reset(u_ref, match):
    mpc = etmpc.MPC(_Pendulum(), horizon=5, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-10], u_max=[10])
    ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=1))
    with pytest.raises(etmpc.InvalidArgumentError, match=match):
        ctrl.reset([0.5, 0.0], u_ref=u_ref)


def test_without_a_learner_the_controller_predicts_with_the_mpcs_own_compensator():
    # An MPC made with a fixed compensator g: the controller's plans and its recorded
    # predictions of d use that g (they used to drop it and predict with f alone).
    model, plant = _Pendulum(), _Pendulum(gain=0.8)
    Z, D = _actuator_mismatch_data(model, plant)
    g = etmpc.LSSVR(gamma=0.5, c=1e4).fit(Z, D)
    box = dict(u_min=[-10], u_max=[10], x_min=[-3, -10], x_max=[3, 10])
    mpc = etmpc.MPC(model, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), compensator=g, **box)
    res = etmpc.simulate(plant, etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger()), [0.0, 0.0], 5, [0.5, 0.0])
    z = np.column_stack([res.states[:-1], res.inputs])
    np.testing.assert_allclose(res.disturbance_predicted, g.predict(z), rtol=1e-12, atol=1e-15)
    assert np.abs(res.disturbance_predicted).max() > 1e-3
    assert res.inputs[0] == pytest.approx(mpc.solve([0.0, 0.0], [0.5, 0.0]).inputs[0], rel=1e-12)
    nominal = etmpc.MPC(model, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)
    assert abs(res.inputs[0, 0] - nominal.solve([0.0, 0.0], [0.5, 0.0]).inputs[0, 0]) > 1e-3


def test_calibrate_kappa_says_which_way_to_widen_a_range_that_misses_the_target():
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([0.005, 0.1])
    model, plant = etmpc.LinearSystem(A, B), etmpc.LinearSystem(A, 1.5 * B)
    box = dict(u_min=[-1], u_max=[1], x_min=[-5, -5], x_max=[5, 5])
    mpc = etmpc.MPC(model, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)
    base = etmpc.Constants.compute(model, Q=np.eye(2), R=[[0.1]], P=np.eye(2), reference=[0, 0], horizon=10, **box)

    def make(k):
        c = base.with_kappa(k)
        return etmpc.EventTriggeredMPC(mpc, c.paper_trigger(sigma=0.5, bound=0.5), constants=c)

    with pytest.warns(UserWarning, match="widen log10_range downwards"):
        etmpc.calibrate_kappa(
            make, plant, [1.0, 0.0], steps=20, reference=[0, 0], target=5, iters=4, log10_range=(0, 5)
        )


def test_states_of_very_different_magnitudes_get_a_panel_each_and_the_names_reach_every_panel():
    A, B = np.diag([0.9, 0.9]), np.array([[0.1], [10.0]])
    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=5, Q=np.diag([1.0, 1e-4]), R=[[0.1]], P=np.eye(2))
    learner = etmpc.OnlineLSSVR(window=10, gamma=0.5, c=1e3)
    ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), learner=learner)
    res = etmpc.simulate(lambda x, u: A @ x + B @ u + 0.01, ctrl, [1.0, 100.0], 8, [0.0, 0.0])
    fig = res.plot(state_names=["conc", "temp"])
    titles = [ax.get_title() for ax in fig.axes]
    # conc and temp apart, inputs, solves, rule sides, error, disturbance
    assert len(fig.axes) == 2 + 5, titles
    labels = [t.get_text() for t in fig.axes[-1].get_legend().get_texts()]
    assert "true d(conc)" in labels and "predicted d(temp)" in labels
    B2 = np.array([[0.1], [0.2]])
    mpc2 = etmpc.MPC(etmpc.LinearSystem(A, B2), horizon=5, Q=np.eye(2), R=[[0.1]], P=np.eye(2))
    ctrl2 = etmpc.EventTriggeredMPC(mpc2, etmpc.PeriodicTrigger())
    similar = etmpc.simulate(lambda x, u: A @ x + B2 @ u, ctrl2, [1.0, 2.0], 8, [0, 0])
    assert len(similar.plot().axes) == 1 + 4  # the states together, inputs, solves, sides, error


def test_the_safety_threshold_follows_its_option_and_a_vacuous_one_is_warned_about():
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=30, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-2], u_max=[2])

    def consts(lf):
        return etmpc.Constants(lf=lf, lg=0.0, lv=10.0, lc=10.0, alpha=0.5, w=2.0, horizon=30, kappa=1e-12)

    trig = consts(5.0).paper_trigger(sigma=0.5, bound=0.01)
    with pytest.warns(RuntimeWarning, match="safety_threshold: radius j of \\(12\\) is .*cannot fire"):
        etmpc.EventTriggeredMPC(mpc, trig, constants=consts(5.0), safety_threshold="radii")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a modest L_f̂ (1.005), or another rule: no warning
        etmpc.EventTriggeredMPC(mpc, trig, constants=consts(1.0), safety_threshold="radii")
        assert etmpc.EventTriggeredMPC(mpc, trig, constants=consts(5.0)).safety_threshold == "margin"
        assert etmpc.EventTriggeredMPC(mpc, trig).safety_threshold == "measured"  # margin needs L_f̂
        linear = etmpc.EventTriggeredMPC(mpc, trig, constants=consts(5.0), safety_threshold="linear")
    drift = etmpc.LinearSystem(np.array([[1.0, 0.1], [0.1, 1.02]]), B)
    res = etmpc.simulate(drift, linear, [1.0, 0.0], 10, [0.0, 0.0])
    j, since = np.zeros(len(res.triggered)), 0  # the steps since the last solve, recounted
    for k, solved in enumerate(res.triggered):
        j[k] = since
        since = 1 if solved else since + 1
    shown = np.isfinite(res.safety_threshold)
    np.testing.assert_allclose(res.safety_threshold[shown], j[shown] * 0.01)
    for kw, match in [
        ({"safety_threshold": "cubic"}, "safety_threshold: must be"),
        ({"safety_threshold": "radii"}, "needs constants"),
        ({"safety_threshold": "margin"}, "'margin' needs constants"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=match):
            etmpc.EventTriggeredMPC(mpc, trig, **kw)


def test_a_multistart_first_solve_starts_the_run_in_the_better_basin():
    # From (−5, 2, −1) the cold first plan is a worse local minimum (cost 3723.7); with
    # first_solve="multistart" the run applies the best of the starting points' plans (3502.4)
    # until its next solve.
    x0 = [-5.0, 2.0, -1.0]

    paper_mpc = paper.mpc  # the paper's horizon, N = 20

    runs = {}
    for first in ("cold", "multistart"):
        ctrl = etmpc.EventTriggeredMPC(paper_mpc(), etmpc.PeriodicTrigger(every=5), first_solve=first)
        runs[first] = etmpc.simulate(etmpc.Unicycle(dt=T), ctrl, x0, 20, REF)
    cold, best = paper_mpc().solve(x0, REF), paper_mpc().solve_multistart(x0, REF)
    assert best.cost < 0.95 * cold.cost
    np.testing.assert_array_equal(runs["multistart"].inputs[:5], best.inputs[:5])
    np.testing.assert_array_equal(runs["cold"].inputs[:5], cold.inputs[:5])
    assert np.abs(best.inputs[:5] - cold.inputs[:5]).max() > 0.1
    with pytest.raises(etmpc.InvalidArgumentError, match="first_solve"):
        etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger(), first_solve="best")


def test_a_pretrained_fixed_size_learner_holds_its_own_equilibrium_to_its_data_error():
    """A FixedSizeLSSVR keeps no samples, so it has no leave-one-out residuals to widen the
    equilibrium threshold: pre-trained on a plant that needs 1.25× the model's holding input,
    ``u_ref="equilibrium"`` was refused at reset (its Nyström fit misses f + g = r* by more than
    1e-6). Its residuals on the pre-training now widen it, as they set its initial ε; a drift no
    input can cancel is still refused."""
    model, plant = _Pendulum(), _Pendulum(gain=0.8)
    box = dict(u_min=[-10], u_max=[10], x_min=[-3, -10], x_max=[3, 10])
    mpc = etmpc.MPC(model, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)
    Z, D = _actuator_mismatch_data(model, plant, n=200)
    D = D + 1e-4 * np.random.default_rng(1).standard_normal(D.shape)  # measured: θ's row is noise

    def controller(D):
        learner = etmpc.FixedSizeLSSVR(prototypes=40, gamma=0.5, c=1e4, input_scale=[1, 2, 10])
        return etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), learner=learner, pretrain=(Z, D))

    ctrl = controller(D)
    fitted = etmpc.FixedSizeLSSVR(prototypes=40, gamma=0.5, c=1e4, input_scale=[1, 2, 10]).fit(Z, D)
    r = [0.5, 0.0]
    with pytest.raises(etmpc.InvalidArgumentError, match="no input"):  # no input cancels θ's noise fit
        etmpc.equilibrium_input(model, r, fitted, u_min=[-10], u_max=[10])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # and no least-squares warning either
        res = etmpc.simulate(plant.f, ctrl, [0.0, 0.0], 200, r, u_ref="equilibrium")
    assert res.u_ref[-1][0] == pytest.approx(9.81 * np.sin(0.5) / 0.8, rel=2e-3)  # the plant's own
    assert np.linalg.norm(res.states[-1] - r) < 5e-3
    # the accuracy is added as given, and checked
    assert etmpc.terminal.equilibrium_threshold(r, fitted, accuracy=0.25) == pytest.approx(1e-6 * 1.5 + 0.25)
    with pytest.raises(etmpc.InvalidArgumentError, match="accuracy"):
        etmpc.terminal.equilibrium_threshold(r, fitted, accuracy=-1.0)
    # a drift of θ that no input cancels is far above the data error: the least-squares input,
    # with a warning (it was refused at reset, which stopped a researcher's long run where a
    # window had learned at another set point); of f alone it is still refused
    drifting = D + [0.01, 0.0]
    ctrl = controller(drifting)
    with pytest.warns(RuntimeWarning, match=r"^u_ref: the learned model f \+ g holds no input at r\*"):
        ctrl.reset(r, u_ref="equilibrium")
    closest, *_ = etmpc.terminal._equilibrium_search(model, r, ctrl.learner, [-10], [10], None, 1e-10)
    np.testing.assert_allclose(ctrl._run.u_ref, closest, rtol=1e-12)
    far = [2.9, 0.0]  # 9.81 sin 2.9 = 2.35 is held; the box [-10, 10] holds f; a box of ±1 does not
    weak = etmpc.MPC(model, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1],
                     x_min=[-3, -10], x_max=[3, 10])  # fmt: skip
    with pytest.raises(etmpc.InvalidArgumentError, match="^reference: no input"):
        etmpc.EventTriggeredMPC(weak, etmpc.PeriodicTrigger()).reset(far, u_ref="equilibrium")


def test_faults_found_by_probing_the_new_closed_loop_options_stay_fixed():
    model = _Pendulum()
    box = dict(u_min=[-10], u_max=[10], x_min=[-3, -10], x_max=[3, 10])
    mpc = etmpc.MPC(model, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)

    # equilibrium_input: a loose tol is honoured; a start where B = 0 is left for other starts;
    # a system without nu takes m from the box.
    class Flat:
        nx = nu = 1

        def f(self, x, u):
            return np.array([0.5 * x[0] + np.tanh(u[0])])

        def jacobians(self, x, u):
            return np.array([[0.5]]), np.array([[1 - np.tanh(u[0]) ** 2]])

    assert etmpc.equilibrium_input(Flat(), [1.0], tol=1e-3) == pytest.approx([np.arctanh(0.5)], abs=1e-2)

    class Cubic:
        nx = nu = 1

        def f(self, x, u):
            return np.array([0.5 * x[0] + u[0] ** 3])

        def jacobians(self, x, u):
            return np.array([[0.5]]), np.array([[3 * u[0] ** 2]])

    assert etmpc.equilibrium_input(Cubic(), [1.0], u_min=[-2], u_max=[2]) == pytest.approx([0.5 ** (1 / 3)])

    class NoNu:
        def f(self, x, u):
            return model.f(x, u)

        def jacobians(self, x, u):
            return model.jacobians(x, u)

    assert etmpc.equilibrium_input(NoNu(), [0.5, 0.0], u_min=[-10], u_max=[10]) == pytest.approx([9.81 * np.sin(0.5)])
    for kw, match in [({"tol": True}, "tol"), ({"u_min": [np.nan]}, "u_min"), ({"reference": "ab"}, "reference")]:
        args = {"reference": [0.5, 0.0], **kw}
        with pytest.raises(etmpc.InvalidArgumentError, match=match):
            etmpc.equilibrium_input(model, **args)

    # A learned model that holds no input (a drift of θ that no input reaches) warns and goes on,
    # whether it learned that online or its pre-training knew it at reset (the least-squares
    # input, u = 5.87); one that misses only by its own error (noise in that row) is an
    # equilibrium, and says nothing.
    rng = np.random.default_rng(0)
    weak = _Pendulum(gain=0.8)

    def drifting(drift):
        return lambda x, u: weak.f(x, u) + [drift, 0] + 1e-4 * rng.standard_normal(2)

    def learned(plant, pretrain):
        Z, _ = _actuator_mismatch_data(model, weak, n=100)
        D = np.array([plant(z[:2], z[2:]) - model.f(z[:2], z[2:]) for z in Z])
        learner = etmpc.OnlineLSSVR(window=120, gamma=0.5, c=1e4, input_scale=[1, 2, 10])
        return etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), learner=learner,
                                       pretrain=(Z, D) if pretrain else None)  # fmt: skip

    for drift, pretrain, warns in ((0.01, False, True), (0.0, True, False)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = etmpc.simulate(drifting(drift), learned(drifting(drift), pretrain), [0.0, 0.0], 15, [0.5, 0.0],
                                 u_ref="equilibrium")  # fmt: skip
        said = [str(w.message) for w in caught if "holds no input at r*" in str(w.message)]
        assert len(said) == (1 if warns else 0), said
        assert len(res.inputs) == 15 and np.all(np.isfinite(res.u_ref))
    ctrl = learned(drifting(0.01), True)
    with pytest.warns(RuntimeWarning, match="holds no input at r"):
        ctrl.reset([0.5, 0.0], u_ref="equilibrium")
    assert 5.87 <= ctrl._run.u_ref[0] < 5.88  # the input the refusal had named

    # A failed reset leaves the run in force as it was (it had dropped it: a failed call changes
    # nothing); a failing first step is a SimulationError (an EtmpcError) with no partial result
    # and the cause attached.
    ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger())
    first = etmpc.simulate(model, ctrl, [0.0, 0.0], 3, [0.2, 0.0])
    with pytest.raises(etmpc.InvalidArgumentError):
        ctrl.reset([0.3, 1.0], u_ref="equilibrium")  # no input holds a pendulum turning at 1 rad/s
    np.testing.assert_array_equal(ctrl.result().states, first.states)

    class Breaks(_Pendulum):
        def f(self, x, u):
            raise ZeroDivisionError("model broken")

    broken = etmpc.MPC(Breaks(), horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)
    with pytest.raises(etmpc.SimulationError, match="step 0: ZeroDivisionError") as info:
        etmpc.simulate(model, etmpc.EventTriggeredMPC(broken, etmpc.PeriodicTrigger()), [0.0, 0.0], 3, [0.2, 0.0])
    assert info.value.result is None and isinstance(info.value.__cause__, ZeroDivisionError)
    assert isinstance(info.value, etmpc.EtmpcError)

    # Constants for another horizon are refused when the controller is made.
    c5 = etmpc.Constants(lf=1.01, lg=0.0, lv=10.0, lc=10.0, alpha=0.5, w=2.0, horizon=5, kappa=1e-12)
    with pytest.raises(etmpc.InvalidArgumentError, match="constants: computed for horizon 5"):
        etmpc.EventTriggeredMPC(mpc, c5.paper_trigger(sigma=0.5, bound=0.01), constants=c5)
    # and so is their trigger alone (a new user's N = 10 trigger on an N = 30 MPC lapsed at step 10)
    with pytest.raises(etmpc.InvalidArgumentError, match="trigger: made for horizon 5 .*, the MPC's is 10"):
        etmpc.EventTriggeredMPC(mpc, c5.paper_trigger(sigma=0.5, bound=0.01))
    # a trigger class instead of an instance is named as such (it failed in simulate, unbound reset)
    with pytest.raises(
        etmpc.InvalidArgumentError, match=r"trigger: got the class PeriodicTrigger.*PeriodicTrigger\(\)"
    ):
        etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger)
    with pytest.raises(etmpc.InvalidArgumentError, match="log10_range"):
        etmpc.calibrate_kappa(lambda k: ctrl, model, [0.0, 0.0], 5, [0.2, 0.0], target=2, log10_range=(-np.inf, 0))


def test_a_plot_that_fails_leaves_no_figure_open(tmp_path):
    import matplotlib.pyplot as plt

    res = etmpc.simulate(
        etmpc.Unicycle(dt=T), etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger()), [0, 0, 0], 3, REF
    )
    plt.close("all")
    for kw, error in [
        ({"path": tmp_path / "a.png", "input_names": ["v"]}, etmpc.InvalidArgumentError),
        ({"path": tmp_path / "missing" / "a.png"}, FileNotFoundError),
        ({"path": tmp_path / "a.badsuffix"}, ValueError),
    ]:
        with pytest.raises(error):
            res.plot(**kw)
    with pytest.raises(etmpc.InvalidArgumentError, match="^state_names:"):
        etmpc.plot.compare([res], tmp_path / "c.png", state_names=["x"])
    assert plt.get_fignums() == []


def test_references_and_start_states_are_checked_with_their_names():
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger())
    for call, match in [
        (lambda: ctrl.reset([True, False, True]), "^reference: must be numbers"),
        (lambda: ctrl.reset("ab"), "^reference: must be numbers, got strings"),
        (lambda: etmpc.simulate(etmpc.Unicycle(dt=T), ctrl, [np.nan, 0, 0], 3, REF), "^x0: needs 3 finite"),
        (
            lambda: etmpc.lqr_terminal_controller(
                etmpc.LinearSystem(np.eye(2), np.eye(2)), np.eye(2), np.eye(2), [0, 0, 0]
            ),
            "^reference: needs 2",
        ),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=match):
            call()


def drifting_rate():
    """A damped double integrator whose plant drifts 0.02 on the rate (holding input −0.2), its
    MPC (N = 10), and 60 pre-training inputs z = (x, u) for a learner told the drift is 0."""
    A, B = np.array([[1.0, 0.1], [0.0, 0.9]]), np.array([[0.0], [0.1]])
    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1],
                    u_max=[1], x_min=[-3, -3], x_max=[3, 3])  # fmt: skip

    def plant(x, u):
        return A @ x + B @ u + np.array([0.0, 0.02])

    return mpc, plant, np.random.default_rng(0).uniform([-2, -2, -1], [2, 2, 1], size=(60, 3))


def test_a_spent_plan_recentres_the_learned_equilibrium_while_the_trigger_stays_quiet():
    """A researcher's arm held an offset for ~970 steps after its last solve: u_ref="equilibrium"
    was the learner's equilibrium at that solve, and h kept it while the learner learned the
    plant's. Here a trigger that solves once and a learner pre-trained on a drift of 0, against
    the plant's 0.02 on the rate (holding input −0.2): once the plan is spent, every N steps u_ref
    and h follow the learner to the plant's holding input and the offset vanishes; with the
    refresh switched off (the negative control) u_ref stays 0 and x₁ settles 0.075 off r*."""
    from types import SimpleNamespace

    mpc, plant, Z = drifting_rate()

    class Once:
        def reset(self):
            self.k = 0

        def solved(self, x_err):
            pass

        def check(self, x_err, e):
            first, self.k = self.k == 0, self.k + 1
            return SimpleNamespace(solve=first, rule="initial" if first else "held", lhs=np.nan, rhs=np.nan, j=0)

    def run(refresh):
        learner = etmpc.OnlineLSSVR(window=200, gamma=0.5, c=1e4)
        ctrl = etmpc.EventTriggeredMPC(mpc, Once(), learner=learner, pretrain=(Z, np.zeros((60, 2))), safety=False)
        if not refresh:
            ctrl._refresh_learned_equilibrium = lambda run: None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", etmpc.errors.EtmpcWarning)
            return etmpc.simulate(plant, ctrl, [1.5, 0.0], 80, [1.0, 0.0], u_ref="equilibrium"), learner

    res, learner = run(True)
    assert res.triggered.sum() == 1
    u = res.u_ref[:, 0]
    assert np.all(u[:10] == 0.0)  # the plan's N = 10 steps: the pre-training's equilibrium
    assert (np.flatnonzero(np.diff(u)) + 1).tolist() == [10, 20, 30, 40, 50, 60, 70]  # every N steps, h in use
    # each u_ref is the learner's equilibrium (f + g holds r* with it), and ends at the plant's
    assert abs(u[-1] + 0.2) < 2e-3 and abs(res.states[-1, 0] - 1.0) < 3e-3
    off, _ = run(False)
    assert np.all(off.u_ref == 0.0) and abs(off.states[-1, 0] - 1.0) > 0.05


def test_a_schedule_of_set_points_keeps_what_the_learner_learned_when_asked():
    """A researcher ran five set points as consecutive runs and had to subclass the learner, as
    every reset started it again from the pre-training. keep_learned=True keeps its data across
    runs (its update count goes on; the first run, empty, still gets the pre-training); the
    default restarts it, the negative control."""
    mpc, plant, Z = drifting_rate()
    learner = etmpc.OnlineLSSVR(window=500, gamma=0.5, c=1e4)
    ctrl = etmpc.EventTriggeredMPC(
        mpc, etmpc.PeriodicTrigger(every=5), learner=learner, pretrain=(Z, np.zeros((60, 2)))
    )
    x, seen = np.array([1.5, 0.0]), []
    for r in ([1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]):
        res = etmpc.simulate(plant, ctrl, x, 30, r, u_ref="equilibrium", keep_learned=True)
        x = res.states[-1]
        seen.append(learner.n_samples_)
    assert seen == [90, 120, 150]  # 60 pre-training samples, then 30 transitions per run
    # back at the first set point the learner knows most of the plant's holding input (−0.2)
    # from the start; started again from the pre-training (the default) it knows none
    assert res.u_ref[0, 0] < -0.15
    again = etmpc.simulate(plant, ctrl, x, 30, [1.0, 0.0], u_ref="equilibrium")
    assert learner.n_samples_ == 90 and again.u_ref[0, 0] == pytest.approx(0.0, abs=1e-6)
    # one controller per set point sharing the learner (what the docs show for constants per
    # reference): a new user's pre-training was added again by each controller built
    for r in ([-1.0, 0.0], [1.0, 0.0]):
        shared = etmpc.EventTriggeredMPC(
            mpc, etmpc.PeriodicTrigger(every=5), learner=learner, pretrain=(Z, np.zeros((60, 2)))
        )
        etmpc.simulate(plant, shared, x, 30, r, u_ref="equilibrium", keep_learned=True)
    assert learner.n_samples_ == 150


def test_a_saved_run_loads_bit_for_bit_and_a_file_that_is_not_one_is_named(tmp_path):
    """A researcher could only pickle a 5000-step run. SimulationResult.save/load: a learned run
    (statuses, NaN solve times, ε, the safety threshold, u_ref, constants) round-trips through
    strict JSON; its summary and plot are those of the original."""
    import json

    ctrl, s = paper_controller(steps=12)
    res = etmpc.simulate(etmpc.Unicycle(dt=s.dt, delta=s.delta), ctrl, s.x0, s.steps, s.reference)
    path = tmp_path / "run.json"
    res.save(path)
    json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    again = etmpc.SimulationResult.load(path)
    for f in dataclasses.fields(res):
        a, b = getattr(res, f.name), getattr(again, f.name)
        if isinstance(a, np.ndarray) and a.dtype != object:
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (
                f.name
            )
        elif f.name == "constants":
            assert b == json.loads(json.dumps(a)), f.name
        else:
            assert list(a) == list(b) if f.name == "solve_status" else a == b, f.name
    assert np.isnan(again.solve_times).any() and isinstance(again.solve_status[0], etmpc.Status)
    assert again.summary() == res.summary()
    assert again.plot() is not None
    (tmp_path / "other.json").write_text('{"format": "etmpc.LSSVR"}')
    with pytest.raises(etmpc.errors.ModelFormatError, match="is not a saved etmpc SimulationResult"):
        etmpc.SimulationResult.load(tmp_path / "other.json")
    doc = json.loads(path.read_text())
    del doc["states"]
    (tmp_path / "cut.json").write_text(json.dumps(doc))
    with pytest.raises(etmpc.errors.ModelFormatError, match="the field 'states' is missing"):
        etmpc.SimulationResult.load(tmp_path / "cut.json")
    # an edited file is refused by the field it broke (found by probing: some loaded and failed
    # later in summary() or plot(), some raised OverflowError)
    edits = {
        "states": lambda d: d["states"].update(dtype="<U3"),
        "inputs": lambda d: d["inputs"].update(shape=[3, 2], data=d["inputs"]["data"][:6]),
        "eps": lambda d: d["eps"].update(data=[10**400] * len(d["eps"]["data"])),
        "solve_iterations": lambda d: d["solve_iterations"].update(data=[1.5] * len(d["solve_iterations"]["data"])),
        "qp_failures": lambda d: d.update(qp_failures="many"),
        "dt": lambda d: d.update(dt="0.1"),
        "solve_status": lambda d: d.update(solve_status=d["solve_status"][:1]),
    }
    for name, edit in edits.items():
        doc = json.loads(path.read_text())
        edit(doc)
        (tmp_path / "edit.json").write_text(json.dumps(doc))
        with pytest.raises(etmpc.errors.ModelFormatError, match=f"'{name}'"):
            etmpc.SimulationResult.load(tmp_path / "edit.json")
    # constants with an infinite box and numpy scalars still give strict JSON, and come back
    wide = dataclasses.replace(res, constants={**res.constants, "x_min": [-math.inf, -2.0], "horizon": np.int64(12)})
    wide.save(path)
    json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    back = etmpc.SimulationResult.load(path).constants
    assert back["x_min"] == [-math.inf, -2.0] and back["horizon"] == 12


def test_faults_found_by_probing_the_set_point_and_saving_apis_stay_fixed():
    """helper-21's probe of this session's APIs: each fault, and the behaviour that replaced it."""
    A, B = np.array([[0.9, 0.1], [0.0, 0.9]]), np.array([[0.0], [0.1]])
    sys = etmpc.LinearSystem(A, B)
    mpc = etmpc.MPC(sys, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
    # a learner without data predicts with f alone: its unholdable equilibrium warns (it raised)
    ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=5), learner=etmpc.OnlineLSSVR())
    with pytest.warns(RuntimeWarning, match="holds no input at r"):
        res = etmpc.simulate(sys, ctrl, [0.0, 0.0], 15, [2.0, 2.0], u_ref="equilibrium")
    assert len(res.inputs) == 15 and ctrl.learner.n_samples_ == 15
    # ... once per run, not again at the first solve
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        etmpc.simulate(sys, ctrl, [0.0, 0.0], 6, [2.0, 2.0], u_ref="equilibrium", keep_learned=True)
    assert len([w for w in caught if "holds no input" in str(w.message)]) == 1
    # keep_learned is a bool ("no" had kept the data, an array raised a raw ValueError), checked
    # before anything changes
    before = ctrl.learner.n_samples_
    for bad in ("no", 0.5, None, np.array([True, False])):
        with pytest.raises(etmpc.InvalidArgumentError, match="keep_learned: must be True or False"):
            ctrl.reset([1.0, 0.0], keep_learned=bad)
        assert ctrl.learner.n_samples_ == before and ctrl.last_decision is not None
    # f alone that holds no input is refused before the run in force is dropped
    plain = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger())
    etmpc.simulate(sys, plain, [0.0, 0.0], 3, [0.0, 0.0])
    with pytest.raises(etmpc.InvalidArgumentError, match="^reference: no input"):
        plain.reset([2.0, 2.0], u_ref="equilibrium")
    assert plain.last_decision is not None and len(plain.result().inputs) == 3

    # a trigger's float horizon is compared too
    class Lapsing:
        horizon = 20.0

        def reset(self):
            pass

        def solved(self, x_err):
            pass

        def check(self, x_err, e):
            return etmpc.PeriodicTrigger().check(x_err, e)

    with pytest.raises(etmpc.InvalidArgumentError, match="trigger: made for horizon 20.0"):
        etmpc.EventTriggeredMPC(mpc, Lapsing())
    # junk weights in constants are named, not an AttributeError from inside
    c = etmpc.Constants.compute(sys, Q=np.eye(2), R=[[0.1]], P=np.eye(2), x_min=[-3, -3], x_max=[3, 3], u_min=[-1],
                                u_max=[1], reference=[0, 0], horizon=10)  # fmt: skip
    # and Constants.compute names a wrong weight (a wrong Q was reported under P's name) and a
    # horizon that is not an integer (2.5 had become 2)
    box = dict(x_min=[-3, -3], x_max=[3, 3], u_min=[-1], u_max=[1], reference=[0, 0])
    for bad, match in ((dict(Q=np.eye(3)), r"^Q: must be 2×2"), (dict(R=np.eye(2)), r"^R: must be 1×1"),
                       (dict(horizon=2.5), r"^horizon: must be an integer")):  # fmt: skip
        with pytest.raises(etmpc.InvalidArgumentError, match=match):
            etmpc.Constants.compute(sys, **{"Q": np.eye(2), "R": [[0.1]], "P": np.eye(2), "horizon": 10, **box, **bad})
    with pytest.raises(etmpc.InvalidArgumentError, match="^reference: must be numbers, got booleans"):
        etmpc.Constants.compute(
            sys, Q=np.eye(2), R=[[0.1]], P=np.eye(2), horizon=10, **{**box, "reference": [True, False]}
        )
    # constants built directly with array boxes (a raw "truth value is ambiguous" before)
    direct = etmpc.Constants(lf=1.1, lg=0.0, lv=1.0, lc=1.0, alpha=0.1, w=2.0, horizon=10,
                             x_min=np.array([-2.0, -2.0]), x_max=np.array([2.0, 2.0]))  # fmt: skip
    lo, _ = etmpc.EventTriggeredMPC(mpc, direct.paper_trigger(0.5, 0.01), constants=direct).safety_box
    assert lo.tolist() == [-2.0, -2.0]
    with pytest.raises(etmpc.InvalidArgumentError, match="^log10_range: must be two numbers"):  # "12" was (1, 2)
        etmpc.calibrate_kappa(lambda k: plain, sys, [1.0, 0.0], 5, [0, 0], target=2, log10_range="12")
    for junk in ("abc", {"X": [[1.0]]}, {"Q": [[1.0, 0.0], [0.0, "a"]]}):
        with pytest.raises(etmpc.InvalidArgumentError, match="^constants: weights"):
            etmpc.EventTriggeredMPC(mpc, c.paper_trigger(0.5, 0.01), constants=dataclasses.replace(c, weights=junk))
    # compare: a mapping of any kind, results only, and a key starting with "_" still in the legend
    from types import MappingProxyType

    fig = etmpc.plot.compare(MappingProxyType({"_a": res, "b": res}))
    assert [t.get_text()[:3] for t in fig.axes[0].get_legend().get_texts()] == [" _a", "b: "]
    for bad in ({"a": 5}, [res, None], "abc"):
        with pytest.raises(etmpc.InvalidArgumentError, match="^results: "):
            etmpc.plot.compare(bad)
    assert etmpc.plot.compare(res) is not None  # one result
    # calibrate_kappa: a trial whose plant goes non-finite counts as lost instead of aborting
    calls = {"n": 0}

    def diverging(x, u):
        calls["n"] += 1
        return np.array([np.nan, 0.0]) if calls["n"] % 7 == 6 else sys.f(x, u)

    with pytest.warns(etmpc.errors.CalibrationWarning, match="every trial run ended outside"):
        etmpc.calibrate_kappa(lambda k: etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=2), safety=False),
                              diverging, [1.0, 0.0], 20, [0, 0], target=5, iters=3)  # fmt: skip


def test_a_failed_solve_is_said_once_per_run_and_counted():
    # A new user's CSTR counted 23–168 failed solves per segment, seen only in summary().
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    tight = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=3, Q=np.eye(2), R=[[0.1]], P=np.eye(2),
                      u_min=[-0.1], u_max=[0.1], terminal_alpha=1e-6)  # fmt: skip
    ctrl = etmpc.EventTriggeredMPC(tight, etmpc.PeriodicTrigger(every=1))
    for _ in range(2):  # and again in the next run
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = etmpc.simulate(etmpc.LinearSystem(A, B), ctrl, [2.0, 0.0], 6, [0, 0])
        failed = [s for s in res.solve_status if s is not None and not s.success]
        said = [w for w in caught if "the MPC's solve ended with status" in str(w.message)]
        assert len(failed) == res.summary()["qp_failures"] >= 2 and len(said) == 1
        assert f"status '{failed[0].value}'" in str(said[0].message) and said[0].filename == __file__
    # stepped directly, not through simulate, the warning still names the caller's line
    ctrl.reset([0, 0])
    x = np.array([2.0, 0.0])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(4):
            x = A @ x + B[:, 0] * ctrl.step(x)[0]
    (said,) = [w for w in caught if "the MPC's solve ended with status" in str(w.message)]
    assert said.filename == __file__
    # the negative control: a reachable goal, no failure and no word
    easy = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = etmpc.simulate(
            etmpc.LinearSystem(A, B), etmpc.EventTriggeredMPC(easy, etmpc.PeriodicTrigger()), [1.0, 0.0], 6, [0, 0]
        )
    assert res.summary()["qp_failures"] == 0 and not [w for w in caught if "solve ended" in str(w.message)]


def test_a_window_that_has_forgotten_a_region_says_so_when_the_loop_returns_there():
    """A new user's CSTR: a 300-sample window that had learned at one set point predicted 10–100×
    worse than no compensator at the next, where the loop then oscillated, without a word. A
    full window at rest holds one point; the next set point lies far outside it. The negative
    controls: a window that still holds its pre-training, and a FixedSizeLSSVR (no window)."""
    from etmpc.controller import WINDOW_COVERAGE_FLOOR

    mpc, plant, Z = drifting_rate()

    def schedule(learner):
        ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=5), learner=learner,
                                       pretrain=(Z, np.zeros((60, 2))))  # fmt: skip
        said, x = [], np.array([1.0, 0.0])
        for r in ([1.0, 0.0], [-1.5, 0.0]):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                res = etmpc.simulate(plant, ctrl, x, 60, r, keep_learned=True)
            said += [w for w in caught if "lies far outside the range of the learner's window" in str(w.message)]
            x = res.states[-1]
        return said, res

    said, res = schedule(etmpc.OnlineLSSVR(window=20, gamma=0.5, c=1e4))
    assert len(said) == 1 and said[0].filename == __file__
    # recomputed from what it names: z[i] beyond the window's range by more than its extent
    import re

    found = re.search(r"z\[(\d)\] = (\S+) lies far outside the range of the learner's window \[(\S+), (\S+)\]",
                      str(said[0].message))  # fmt: skip
    i, (z, lo, hi) = int(found.group(1)), (float(v) for v in found.groups()[1:])
    extent = max(hi - lo, WINDOW_COVERAGE_FLOOR * (Z[:, i].max() - Z[:, i].min()))
    assert z < lo - extent or z > hi + extent
    for learner in (etmpc.OnlineLSSVR(window=200, gamma=0.5, c=1e4), etmpc.FixedSizeLSSVR(prototypes=30, c=1e4)):
        assert schedule(learner)[0] == []
