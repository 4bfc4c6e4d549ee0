"""The closed loop, the paper experiment and its command line."""

import json
import math

import numpy as np
import pytest

import etmpc
from etmpc import paper
from etmpc.cli import main

T = 0.2
REF = [5.0, 8.0, math.pi]


def nominal_mpc(**kw):
    return etmpc.MPC(etmpc.Unicycle(dt=T), horizon=10, Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3),
                     u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf], x_max=[10, 10, np.inf], **kw)


def test_periodic_loop_solves_every_step_and_records_a_consistent_history():
    ctrl = etmpc.EventTriggeredMPC(nominal_mpc(), etmpc.PeriodicTrigger())
    res = etmpc.simulate(etmpc.Unicycle(dt=T, delta=0.4), ctrl, [0, 0, 0], 15, REF)
    assert res.triggered.all() and res.states.shape == (16, 3) and res.inputs.shape == (15, 2)
    plant = etmpc.Unicycle(dt=T, delta=0.4)
    for k in range(15):
        np.testing.assert_allclose(res.states[k + 1], plant.f(res.states[k], res.inputs[k]), atol=1e-14)
        np.testing.assert_allclose(res.disturbance[k], res.states[k + 1] - etmpc.Unicycle(dt=T).f(res.states[k], res.inputs[k]), atol=1e-14)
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
    assert (tmp_path / "figure1.png").stat().st_size > 20_000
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

    with pytest.raises(etmpc.InvalidArgumentError, match="^plant:"):
        etmpc.simulate(NanPlant(), ctrl, [0, 0, 0], 3, REF)


def test_sweep_writes_csv_json_figure_and_parallel_equals_serial(tmp_path):
    from etmpc import sweep

    kappa = 5.7e-5
    rows1, agg1, _ = sweep.run_sweep([0.0, 0.6], trials=1, steps=25, jobs=1, kappa=kappa, progress=False)
    rows2, agg2, _ = sweep.run_sweep([0.0, 0.6], trials=1, steps=25, jobs=2, kappa=kappa, progress=False)
    assert agg1 == agg2 and len(rows1) == 2 * len(paper.CONTROLLERS)
    sweep.write(rows1, agg1, kappa, tmp_path)
    lines = (tmp_path / "sweep.csv").read_text().splitlines()
    assert lines[0].startswith("delta,trial,controller") and len(lines) == 1 + len(rows1)
    assert json.loads((tmp_path / "sweep.json").read_text())["kappa"] == kappa
    assert (tmp_path / "sweep.png").stat().st_size > 10_000
    # without a disturbance the periodic controllers still solve every step
    assert agg1["periodic_mpc"]["0.0"]["triggers"] == 25
    with pytest.raises(etmpc.InvalidArgumentError, match="^deltas:"):
        sweep.run_sweep([], kappa=kappa)
