"""The command line: the demo writes its figure and summary, and usage errors exit with 2."""

import json
import subprocess
import sys

import pytest

from etmpc.cli import main


def test_demo_writes_figure_and_summary(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--samples", "150", "--window", "60", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert printed == {**saved, "fit_seconds": printed["fit_seconds"], "predict_one_microseconds": printed["predict_one_microseconds"]}
    assert (tmp_path / "compensator.png").stat().st_size > 10_000
    # a working compensator explains most of the disturbance on fresh points
    assert saved["test_rmse"] < 0.25 * saved["disturbance_max_abs"]
    assert saved["sampled_max_jacobian_norm"] <= saved["lipschitz_bound"]


def test_demo_is_deterministic(tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    main(["demo", "--out", str(a), "--samples", "80", "--window", "30"])
    main(["demo", "--out", str(b), "--samples", "80", "--window", "30"])
    ja, jb = (json.loads((p / "summary.json").read_text()) for p in (a, b))
    for key in ("fit_seconds", "predict_one_microseconds"):
        ja.pop(key), jb.pop(key)
    assert ja == jb


@pytest.mark.parametrize("argv", [["demo", "--samples", "0"], ["demo", "--window", "1"], ["nosuchcommand"], []])
def test_usage_errors_exit_with_2(argv):
    proc = subprocess.run([sys.executable, "-m", "etmpc.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "error" in proc.stderr
