"""Sweeps and trade-offs on a Dask cluster: the rows equal the in-process run's, a raising task
is a failed row, and the command line connects by address or scheduler file."""

import csv
import json
import math

import pytest

import etmpc
from etmpc.cli import main
from etmpc.experiments import paper, sweep, tradeoff
from etmpc.experiments._engine import run_tasks

distributed = pytest.importorskip("distributed")

KAPPA = 5.7e-5


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def client(cluster):
    with distributed.Client(cluster) as c:
        yield c


def untimed(rows):
    """The rows without solve_time_median_ms, a measured wall time (every other field is exact)."""
    return [{k: v for k, v in r.items() if k != "solve_time_median_ms"} for r in rows]


def table(path):
    with open(path, newline="") as fh:
        return untimed(csv.DictReader(fh))


def test_the_workers_run_this_etmpc(client):
    # otherwise the comparisons below could pass against another installed copy
    here = etmpc.__file__.rsplit("/", 1)[0]
    assert set(client.run(lambda: __import__("etmpc").__file__.rsplit("/", 1)[0]).values()) == {here}


def test_a_dask_sweep_gives_the_in_process_rows(client, tmp_path):
    args = {"deltas": [0.0, 0.6], "trials": 1, "steps": 20, "kappa": KAPPA, "progress": False}
    local, local_agg, _ = sweep.run_sweep(**args, out=tmp_path / "local")
    remote, remote_agg, _ = sweep.run_sweep(**args, executor=client, out=tmp_path / "dask")
    assert len(remote) == 2 * len(paper.CONTROLLERS) and {r["status"] for r in remote} == {"ok"}
    assert untimed(remote) == untimed(local) and remote_agg == local_agg
    assert table(tmp_path / "dask" / "sweep.csv") == table(tmp_path / "local" / "sweep.csv")


def test_a_dask_tradeoff_gives_the_in_process_rows(client, tmp_path):
    args = {"kappas": [1e-6, 1.0], "sigmas": [0.3, 0.8], "steps": 20, "progress": False}
    local = tradeoff.run_tradeoff(**args, out=tmp_path / "local")
    remote = tradeoff.run_tradeoff(**args, executor=client, out=tmp_path / "dask")
    assert all(len(rows) == 4 for rows in remote["controllers"].values()) and remote["failed"] == []
    assert remote == local
    with (
        open(tmp_path / "dask" / "tradeoff.csv", newline="") as a,
        open(tmp_path / "local" / "tradeoff.csv", newline="") as b,
    ):
        assert a.read() == b.read()


def test_a_raising_task_is_a_failed_row_and_the_others_finish(client, tmp_path):
    outcomes = [(2.0, None), (None, "ValueError: math domain error"), (3.0, None)]
    assert run_tasks(math.sqrt, [4.0, -1.0, 9.0], executor=client) == outcomes
    assert run_tasks(math.sqrt, [4.0, -1.0, 9.0]) == outcomes  # in this process
    assert run_tasks(math.sqrt, [4.0, -1.0, 9.0], executor=client.get_executor(retries=0)) == outcomes
    # δ = 1e300 is a valid argument whose task raises on the worker (L_f̂^19 overflows)
    rows, agg, _ = sweep.run_sweep(
        [0.0, 1e300], trials=1, steps=20, kappa=KAPPA, progress=False, executor=client, out=tmp_path
    )
    assert [r["status"] for r in rows] == ["ok"] * 4 + ["failed"] * 4
    assert all(r["error"].startswith("InvalidArgumentError: lfhat:") for r in rows[4:])
    ok, _, _ = sweep.run_sweep([0.0], trials=1, steps=20, kappa=KAPPA, progress=False)
    assert untimed(rows[:4]) == untimed(ok)
    assert all(agg[name]["1e+300"]["n"] == 0 for name in paper.CONTROLLERS)


def test_the_cli_runs_on_a_cluster_by_address_and_by_scheduler_file(cluster, tmp_path, capsys):
    argv = ["sweep", "--deltas", "0,0.6", "--trials", "1", "--steps", "20", "--kappa", str(KAPPA), "--json"]
    assert main([*argv, "--out", str(tmp_path / "local")]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*argv, "--out", str(tmp_path / "dask"), "--scheduler", cluster.scheduler_address]) == 0
    assert json.loads(capsys.readouterr().out) == local
    assert table(tmp_path / "dask" / "sweep.csv") == table(tmp_path / "local" / "sweep.csv")
    # what `dask scheduler --scheduler-file` writes, as far as a client reads it
    (tmp_path / "scheduler.json").write_text(json.dumps({"type": "Scheduler", "address": cluster.scheduler_address}))
    grid = ["tradeoff", "--kappas", "1e-6,1", "--sigmas", "0.5", "--steps", "12", "--json"]
    assert main([*grid, "--out", str(tmp_path / "t-local")]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*grid, "--out", str(tmp_path / "t-dask"), "--scheduler", str(tmp_path / "scheduler.json")]) == 0
    assert json.loads(capsys.readouterr().out) == local
    # a missing scheduler file is named, before any work
    assert main([*grid, "--out", str(tmp_path / "t"), "--scheduler", str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("etmpc tradeoff: error: --scheduler: no scheduler file")
    (tmp_path / "other.json").write_text("{}")
    assert main([*grid, "--out", str(tmp_path / "t"), "--scheduler", str(tmp_path / "other.json")]) == 2
    assert "is not a scheduler file" in capsys.readouterr().err
