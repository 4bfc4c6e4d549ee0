"""Hostile input to the command line (issue 22): a --scheduler that is not a Dask scheduler, and
--resume on a damaged CSV. Each is a one-line usage error (exit 2) in bounded time, and a file
that cannot be resumed is left as it was."""

import csv
import socket
import threading
import time

import pytest

from etmpc import cli
from etmpc.cli import main

pytest.importorskip("distributed")


class _Server:
    """A local TCP server that accepts connections and then says nothing (``reply=None``) or
    answers whatever it gets with ``reply``."""

    def __init__(self, reply=None):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.reply, self.conns = reply, []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @property
    def address(self):
        return f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.reply is not None:
                try:
                    conn.recv(65536)
                    conn.sendall(self.reply)
                except OSError:
                    pass

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


def _closed_port():
    with socket.create_server(("127.0.0.1", 0)) as s:
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


HTTP = b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nContent-Length: 11\r\n\r\nBad Request" * 8


@pytest.mark.parametrize("kind", ["silent", "http", "closed"])
def test_a_scheduler_address_that_is_not_a_dask_scheduler_fails_in_bounded_time(tmp_path, capsys, monkeypatch, kind):
    monkeypatch.setattr(cli, "CONNECT_TIMEOUT", 1.0)
    server = None if kind == "closed" else _Server(HTTP if kind == "http" else None)
    address = _closed_port() if server is None else server.address
    argv = ["sweep", "--scheduler", address, "--kappa", "5.7e-5", "--trials", "1", "--steps", "2"]
    start = time.monotonic()
    try:
        assert main([*argv, "--deltas", "0", "--out", str(tmp_path)]) == 2
    finally:
        if server is not None:
            server.close()
    took = time.monotonic() - start
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        f"etmpc sweep: error: --scheduler: cannot connect to a Dask scheduler at '{address}' ("
    ), err
    assert "EiB" not in err[0] and "allocate" not in err[0]
    # hung forever (silent), misled with "Unable to allocate 3.07 EiB" (http), waited 30 s (closed)
    assert took < (4.0 if kind == "silent" else 2.0), took
    reason = {"silent": "no answer within 1 s", "http": "not in Dask's protocol", "closed": "Connection refused"}
    assert reason[kind] in err[0]
    assert not any(t.name == "etmpc-scheduler-probe" for t in threading.enumerate())
    assert not (tmp_path / "sweep.csv").exists()  # nothing ran


def test_the_connect_timeout_is_one_named_constant():
    assert cli.CONNECT_TIMEOUT == 10.0


# --- --resume on a damaged CSV ----------------------------------------------------------------------

SWEEP = ["sweep", "--deltas", "0", "--trials", "1", "--steps", "3", "--kappa", "5.7e-5"]


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    """The bytes of a finished sweep.csv (four ok rows)."""
    out = tmp_path_factory.mktemp("full")
    assert main([*SWEEP, "--out", str(out), "--json"]) == 0
    return (out / "sweep.csv").read_bytes()


def _damage(data: bytes, kind: str) -> bytes:
    lines = data.splitlines(keepends=True)
    if kind == "binary":
        return lines[0] + lines[1] + bytes(range(128, 256)) + b"\n" + b"".join(lines[2:])
    if kind == "empty_cell":  # an ok row without its triggers
        header = next(csv.reader([lines[0].decode()]))
        cells = next(csv.reader([lines[1].decode()]))
        assert cells[header.index("status")] == "ok"
        cells[header.index("triggers")] = ""
        return lines[0] + ",".join(f'"{c}"' if "," in c else c for c in cells).encode() + b"\r\n" + b"".join(lines[2:])
    if kind == "huge_field":  # over csv.field_size_limit() (128 kB)
        return data + b'0.0,0,periodic_mpc,failed,,,,,,,"' + b"x" * 200_000 + b'",,,,,,,,,,E\r\n'
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["binary", "empty_cell", "huge_field", "directory"])
def test_resume_on_a_damaged_csv_is_a_usage_error_that_leaves_the_file_as_it_was(
    tmp_path, capsys, finished_sweep, kind
):
    path = tmp_path / "sweep.csv"
    if kind == "directory":
        path.mkdir()
        (path / "inside").write_text("kept")
    else:
        path.write_bytes(_damage(finished_sweep, kind))
    before = sorted(p.name for p in tmp_path.iterdir())
    data = None if kind == "directory" else path.read_bytes()
    assert main([*SWEEP, "--out", str(tmp_path), "--resume"]) == 2  # exit 1 with a traceback before
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"etmpc sweep: error: resume: {path} is unreadable ("), err
    if kind == "directory":
        assert path.is_dir() and (path / "inside").read_text() == "kept"
    else:
        assert path.read_bytes() == data  # byte for byte (the empty cell's file was rewritten before)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no sweep.json, no figure


def test_a_refused_resume_does_not_even_drop_a_row_cut_off_mid_write(tmp_path, capsys, finished_sweep):
    # the cut-off row is dropped only when the run goes on; a refused resume leaves all of it
    lines = finished_sweep.splitlines(keepends=True)
    damaged = lines[0] + lines[1].replace(b",ok,", b",ok,x", 1) + lines[2] + lines[3][:30]
    path = tmp_path / "sweep.csv"
    path.write_bytes(damaged)
    assert main([*SWEEP, "--out", str(tmp_path), "--resume"]) == 2
    assert "is unreadable (line 2:" in capsys.readouterr().err
    assert path.read_bytes() == damaged
    # rows of another run are refused without touching the file either
    path.write_bytes(finished_sweep + lines[1][:20])
    assert main([*SWEEP[:2], "0.5", *SWEEP[3:], "--out", str(tmp_path), "--resume"]) == 2
    assert "another run" in capsys.readouterr().err
    assert path.read_bytes() == finished_sweep + lines[1][:20]
    # the same run resumes: nothing to do, and the cut-off row is gone
    assert main([*SWEEP, "--out", str(tmp_path), "--resume", "--json"]) == 0
    capsys.readouterr()
    assert path.read_bytes().count(b"\n") == finished_sweep.count(b"\n")


def test_a_sweep_csv_that_is_a_folder_is_named_without_resume_too(tmp_path, capsys):
    (tmp_path / "sweep.csv").mkdir()
    assert main([*SWEEP, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"etmpc sweep: error: out: cannot write {tmp_path / 'sweep.csv'} (")


def test_resume_and_a_fresh_run_refuse_a_fifo_and_a_device_instead_of_blocking(tmp_path, capsys):
    import os

    fifo = tmp_path / "fifo"
    fifo.mkdir()
    os.mkfifo(fifo / "sweep.csv")
    dev = tmp_path / "dev"
    dev.mkdir()
    (dev / "sweep.csv").symlink_to("/dev/zero")
    for folder, resume in [(fifo, True), (fifo, False), (dev, True)]:
        args = [*SWEEP, "--out", str(folder)] + (["--resume"] if resume else [])
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert ("is unreadable (not a regular file)" if resume else "is not a regular file") in err, err
