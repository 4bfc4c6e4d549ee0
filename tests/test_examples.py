"""The example scripts run end to end with short settings (CI runs them here)."""

import importlib.util
import json
from pathlib import Path

import pytest
from fixtures import png_size

pytest.importorskip("casadi")
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["pendulum", "cartpole"])
def test_example_runs_and_the_learned_controller_solves_less_at_a_similar_cost(tmp_path, name):
    summary = load(name).main(["--steps", "25", "--out", str(tmp_path)])
    # plot.compare of 3 runs: one panel per state and input and the solves, 9 in wide at 110 dpi
    n = {"pendulum": 2, "cartpole": 4}[name]
    assert png_size(tmp_path / f"{name}.png") == (990, 220 * (n + 2))
    assert json.loads((tmp_path / "summary.json").read_text())["runs"].keys() == summary["runs"].keys()
    runs = summary["runs"]
    assert runs["lssvr_etmpc"]["triggers"] < runs["periodic_mpc"]["triggers"] == 25
    # learning compensates the mismatch: within 40 % of the periodic controller's cost
    assert runs["lssvr_etmpc"]["closed_loop_cost"] <= 1.4 * runs["periodic_mpc"]["closed_loop_cost"]
