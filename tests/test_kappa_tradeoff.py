"""etmpc.kappa_tradeoff and `etmpc tradeoff --system`: the trade-off over κ for any system."""

import json
import os
import sys
import textwrap

import numpy as np
import pytest

import etmpc
from etmpc.cli import main

BOX = dict(x_min=[-2, -2], x_max=[2, 2], u_min=[-1], u_max=[1])
MODEL = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
PLANT = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.006, 0.12])
MPC = etmpc.MPC(MODEL, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **BOX)
BASE = etmpc.Constants.compute(MODEL, Q=np.eye(2), R=[[0.1]], P=np.eye(2), reference=[0, 0], horizon=10, **BOX)
STARTS = [[1.0, 0.0], [-1.0, 0.5]]
KAPPAS = [1e-9, 1e-5, 1e-2, 1.0]


def make(kappa):
    c = BASE.with_kappa(kappa)
    return {
        "nominal": etmpc.EventTriggeredMPC(MPC, c.paper_trigger(0.5, 0.01), constants=c),
        "periodic": etmpc.EventTriggeredMPC(MPC, etmpc.PeriodicTrigger(every=2)),
    }


def test_the_points_are_the_means_of_the_runs_and_the_front_is_undominated():
    t = etmpc.kappa_tradeoff(PLANT, make, KAPPAS, STARTS, 25, [0, 0])
    assert t.failed == [] and set(t.points) == {"nominal", "periodic"}
    for name in t.points:
        for kappa, point in zip(KAPPAS, t.points[name]):
            runs = [etmpc.simulate(PLANT, make(kappa)[name], x0, 25, [0, 0]) for x0 in STARTS]
            assert point["kappa"] == kappa
            assert point["triggers"] == np.mean([r.triggered.sum() for r in runs])
            assert point["closed_loop_cost"] == pytest.approx(np.mean([r.closed_loop_cost() for r in runs]), rel=1e-12)
        # the front: no point beats one of its points in both solves and cost, and it is sorted
        front = t.fronts[name]
        for f in front:
            assert not any(
                p["triggers"] <= f["triggers"] and p["closed_loop_cost"] < f["closed_loop_cost"] for p in t.points[name]
            )
        assert [f["triggers"] for f in front] == sorted(f["triggers"] for f in front)
    # the periodic controller ignores κ: one point on its front
    assert len(t.fronts["periodic"]) == 1
    best = t.best_with_at_most(1e9)
    assert best["nominal"] == min(p["closed_loop_cost"] for p in t.points["nominal"])
    assert t.best_with_at_most(0) == {"nominal": np.inf, "periodic": np.inf}


def test_a_run_that_raises_is_listed_and_its_point_is_nan():
    def plant(x, u):
        if abs(x[0]) < 0.5:
            raise ArithmeticError("sensor")
        return PLANT.f(x, u)

    t = etmpc.kappa_tradeoff(plant, lambda k: make(k)["nominal"], [1e-9], [[1.0, 0.0]], 30, [0, 0])
    (fail,) = t.failed
    assert fail["kappa"] == 1e-9 and "sensor" in fail["error"] and fail["x0"] == [1.0, 0.0]
    assert np.isnan(t.points["standard_etmpc"][0]["closed_loop_cost"]) and t.fronts["standard_etmpc"] == []


def test_each_controller_runs_with_its_own_u_ref_when_given_by_name():
    u_refs = {"nominal": [0.0], "periodic": [0.2]}
    t = etmpc.kappa_tradeoff(PLANT, make, [1e-5], STARTS[:1], 15, [0, 0], u_ref=u_refs)
    for name, u_ref in u_refs.items():
        run = etmpc.simulate(PLANT, make(1e-5)[name], STARTS[0], 15, [0, 0], u_ref=u_ref)
        assert t.points[name][0]["closed_loop_cost"] == pytest.approx(run.closed_loop_cost(), rel=1e-12)
    # the periodic controller's cost does change with its u_ref (the test has teeth)
    same = etmpc.kappa_tradeoff(PLANT, make, [1e-5], STARTS[:1], 15, [0, 0], u_ref=[0.0])
    assert same.points["periodic"][0]["closed_loop_cost"] != t.points["periodic"][0]["closed_loop_cost"]
    with pytest.raises(
        etmpc.InvalidArgumentError, match="^u_ref: names 'learned', which .* \\(it returns 'nominal', 'periodic'\\)"
    ):
        etmpc.kappa_tradeoff(PLANT, make, [1e-5], STARTS[:1], 5, [0, 0], u_ref={"learned": "equilibrium"})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kappas": []}, "^kappas:"),
        ({"kappas": [0.0]}, "^kappas:"),
        ({"kappas": "x"}, "^kappas:"),
        ({"x0s": [[np.nan, 0]]}, "^x0s:"),
        ({"steps": 0}, "^steps:"),
        ({"make_controllers": 3}, "^make_controllers:"),
        ({"make_controllers": lambda k: MPC}, "^make_controllers: must return"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    args = dict(plant=PLANT, make_controllers=make, kappas=KAPPAS, x0s=STARTS, steps=10, reference=[0, 0])
    with pytest.raises(etmpc.InvalidArgumentError, match=match):
        etmpc.kappa_tradeoff(**{**args, **kwargs})


def test_the_plot_draws_each_front(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    t = etmpc.kappa_tradeoff(PLANT, make, KAPPAS, STARTS, 25, [0, 0])
    fig = t.plot()
    (ax,) = fig.axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    for name, front in t.fronts.items():
        xs, ys = lines[f"{name} (front)"].get_data()
        np.testing.assert_array_equal(xs, [p["triggers"] for p in front])
        np.testing.assert_array_equal(ys, [p["closed_loop_cost"] for p in front])
        # a front of one point (the periodic controller's) is drawn as a marker
        assert (lines[f"{name} (front)"].get_marker() == "o") == (len(front) == 1)
    # every point carries its κ
    labels = sorted(t.get_text() for t in ax.texts)
    assert labels == sorted(f"{p['kappa']:.0e}" for pts in t.points.values() for p in pts)
    t.plot(tmp_path / "t.png")
    assert (tmp_path / "t.png").stat().st_size > 0


SETUP = textwrap.dedent(
    """
    import numpy as np, etmpc
    def setup():
        model = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
        box = dict(x_min=[-2, -2], x_max=[2, 2], u_min=[-1], u_max=[1])
        mpc = etmpc.MPC(model, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **box)
        base = etmpc.Constants.compute(model, Q=np.eye(2), R=[[0.1]], P=np.eye(2), reference=[0, 0], horizon=10, **box)
        def make(kappa):
            return {"nominal": etmpc.EventTriggeredMPC(mpc, base.with_kappa(kappa).paper_trigger(0.5, 0.01))}
        plant = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [0.006, 0.12])
        return dict(plant=plant, make_controllers=make, x0s=[[1.0, 0.0]], reference=[0, 0], kappas=[1e-9, 1.0])
    def broken():
        return {"plant": None}
    """
)


def test_the_cli_runs_a_users_system_and_names_a_bad_one(tmp_path, capsys):
    module = tmp_path / "mysys.py"
    module.write_text(SETUP)
    out = tmp_path / "out"
    assert main(["tradeoff", "--system", f"{module}:setup", "--steps", "20", "--out", str(out), "--json"]) == 0
    doc = json.loads((out / "tradeoff.json").read_text())
    direct = etmpc.kappa_tradeoff(PLANT, lambda k: {"nominal": make(k)["nominal"]}, [1e-9, 1.0], [[1, 0]], 20, [0, 0])
    assert [p["triggers"] for p in doc["points"]["nominal"]] == [p["triggers"] for p in direct.points["nominal"]]
    assert (out / "tradeoff.png").stat().st_size > 0
    capsys.readouterr()
    for spec, match in [
        (f"{module}:broken", "must return a dict with make_controllers, x0s, reference"),
        (f"{module}:missing", "has no function 'missing'"),
        ("no_such_module_here:setup", "cannot import"),
        ("nocolon", "expected MODULE:FUNCTION"),
    ]:
        assert main(["tradeoff", "--system", spec, "--out", str(out)]) == 2
        assert match in capsys.readouterr().err
    assert main(["tradeoff", "--system", f"{module}:setup", "--jobs", "2", "--out", str(out)]) == 2


def test_the_cli_imports_a_users_file_beside_its_helpers_and_a_module_from_the_working_directory(
    tmp_path, monkeypatch, capsys
):
    # the set-up imports a module next to it, as tanks_setup.py imports tanks.py
    folder = tmp_path / "user"
    folder.mkdir()
    (folder / "etmpc_test_helper_a.py").write_text(SETUP)
    (folder / "etmpc_test_setup_a.py").write_text("from etmpc_test_helper_a import setup\n")
    for name in ("etmpc_test_helper_a", "etmpc_test_setup_a"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    # the `etmpc` script does not have the working directory on sys.path (`python -m pytest` does)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", str(tmp_path)) and p != os.getcwd()])
    before = list(sys.path)
    out = tmp_path / "out"
    spec = f"{folder / 'etmpc_test_setup_a.py'}:setup"
    assert main(["tradeoff", "--system", spec, "--steps", "5", "--out", str(out), "--json"]) == 0
    assert sys.path == before
    # MODULE:FUNCTION run from the module's folder, as `python -m` would find it
    monkeypatch.delitem(sys.modules, "etmpc_test_helper_a")
    monkeypatch.chdir(folder)
    assert main(["tradeoff", "--system", "etmpc_test_setup_a:setup", "--steps", "5", "--out", str(out), "--json"]) == 0
    assert sys.path == before
    capsys.readouterr()
