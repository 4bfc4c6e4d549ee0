"""The command line: the demo writes its figure and summary, and usage errors exit with 2."""

import csv
import json
import subprocess
import sys

import pytest
from fixtures import png_size

from etmpc.cli import main


def test_demo_writes_figure_and_summary(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--samples", "150", "--window", "60", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert printed == {
        **saved,
        "fit_seconds": printed["fit_seconds"],
        "predict_one_microseconds": printed["predict_one_microseconds"],
    }
    assert png_size(tmp_path / "compensator.png") == (1560, 456)  # 13 × 3.8 in at 120 dpi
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


# --- sweep and tradeoff: engines, failures, resume --------------------------------------------------


@pytest.mark.parametrize("command", ["sweep", "tradeoff"])
def test_scheduler_and_jobs_together_are_a_usage_error(tmp_path, capsys, command):
    assert main([command, "--scheduler", "tcp://127.0.0.1:8786", "--jobs", "2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"etmpc {command}: error: --scheduler:") and "--jobs 2" in err[0]


def test_scheduler_without_dask_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # what `import distributed` meets without dask
    assert main(["sweep", "--scheduler", "tcp://127.0.0.1:8786", "--kappa", "5.7e-5", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and err[0].startswith("etmpc sweep: error: --scheduler:")
        and "pip install 'etmpc[dask]'" in err[0]
    )


def test_a_failing_task_is_a_failed_row_and_the_sweep_exits_with_1(tmp_path, capsys):
    # δ = 1e300 is a valid argument whose task raises (its Lipschitz bound L_f̂^19 overflows)
    argv = [
        "sweep",
        "--deltas",
        "0,1e300",
        "--trials",
        "1",
        "--steps",
        "5",
        "--kappa",
        "5.7e-5",
        "--out",
        str(tmp_path),
        "--json",
    ]
    assert main(argv) == 1
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("1 task(s) failed") and "lfhat" in err[0]
    printed = json.loads(captured.out)
    assert printed["failed"] == json.loads((tmp_path / "sweep.json").read_text())["failed"]
    assert [(f["delta"], f["trial"]) for f in printed["failed"]] == [(1e300, 0)]
    per = printed["mean_by_delta"]["periodic_mpc"]
    assert per["1e+300"]["n"] == 0 and per["1e+300"]["triggers"] is None
    assert per["0.0"] == {**per["0.0"], "n": 1, "triggers": 5.0}  # the good task is unaffected
    with open(tmp_path / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["ok"] * 4 + ["failed"] * 4
    assert all(r["error"].startswith("InvalidArgumentError: lfhat:") and r["triggers"] == "" for r in rows[4:])


def test_tradeoff_resume_keeps_the_finished_rows_and_runs_the_rest(tmp_path, capsys):
    full, part = tmp_path / "full", tmp_path / "part"
    grid = ["tradeoff", "--kappas", "1e-6,1", "--sigmas", "0.5", "--steps", "12"]
    assert main([*grid, "--out", str(full), "--json"]) == 0
    capsys.readouterr()

    def table(path):
        with open(path, newline="") as fh:
            return list(csv.DictReader(fh))

    rows = table(full / "tradeoff.csv")
    assert [(r["controller"], r["kappa"]) for r in rows] == [
        ("standard_etmpc", "1e-06"),
        ("standard_etmpc", "1.0"),
        ("lssvr_etmpc", "1e-06"),
        ("lssvr_etmpc", "1.0"),
    ]
    # tasks 0 and 3 finished before the interruption; task 0's cost is marked, so a re-run would show
    kept = [{**rows[0], "tracking_cost": "12345.5"}, rows[3]]
    part.mkdir()
    with open(part / "tradeoff.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(kept)
    assert main([*grid, "--out", str(part), "--resume"]) == 0
    err = capsys.readouterr().err
    assert "2/4" in err and "4/4" in err and "0/4" not in err  # the bar starts at the two kept tasks
    assert table(part / "tradeoff.csv") == [kept[0], *rows[1:]]
    saved = json.loads((part / "tradeoff.json").read_text())
    assert saved["controllers"]["standard_etmpc"][0]["tracking_cost"] == 12345.5
    # --resume on another grid is refused rather than mixed in
    assert main([*grid[:2], "1e-6", *grid[3:], "--out", str(part), "--resume"]) == 2
    assert "another run" in capsys.readouterr().err
