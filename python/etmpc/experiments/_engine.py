"""Independent tasks run in this process, on a local process pool, on any
:class:`concurrent.futures.Executor` or on a Dask cluster, and their rows logged to a CSV file
as they finish (what :mod:`etmpc.experiments.sweep` and :mod:`etmpc.experiments.tradeoff` share)."""

from __future__ import annotations

import concurrent.futures
import csv
import io
import json
import os
import sys
from pathlib import Path
from typing import TextIO

from ..errors import InvalidArgumentError

#: Re-runs of a task that raised on a Dask worker before it is recorded as failed. A worker that
#: disappears mid-task is handled apart from this: the scheduler re-runs its tasks elsewhere up
#: to ``distributed.scheduler.allowed-failures`` times (3 by default), then raises KilledWorker.
DASK_RETRIES = 2


def describe(exc: BaseException) -> str:
    """One line for the CSV's error column (an embedded newline would make a truncated row ambiguous)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def is_dask_client(executor) -> bool:
    """Whether ``executor`` is a ``distributed.Client`` (without importing dask when unused)."""
    mod = sys.modules.get("distributed")
    return mod is not None and isinstance(executor, mod.Client)


def check_engine(executor, jobs: int) -> None:
    """Raises :class:`InvalidArgumentError` for an unusable ``executor``/``jobs`` pair."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InvalidArgumentError(f"jobs: must be an integer >= 1, got {jobs!r}")
    if executor is None:
        return
    if not (isinstance(executor, concurrent.futures.Executor) or is_dask_client(executor)):
        raise InvalidArgumentError(
            f"executor: needs a concurrent.futures.Executor or a dask distributed.Client, got {type(executor).__name__}"
        )
    if jobs > 1:
        raise InvalidArgumentError(
            f"jobs: must be 1 with an executor (the executor decides how many tasks run at once), got {jobs}"
        )


def run_tasks(
    fn,
    tasks,
    *,
    executor=None,
    jobs: int = 1,
    progress: bool = False,
    desc: str | None = None,
    already_done: int = 0,
    on_done=None,
) -> list:
    """Runs ``fn(task)`` for every task and returns ``[(value, error), ...]`` in task order.

    Parameters
    ----------
    fn : callable
        A module-level function (workers import it by name); it gets one task.
    tasks : sequence
        The tasks' parameters (plain numbers and strings: nothing else is sent to workers).
    executor : concurrent.futures.Executor or distributed.Client, optional
        Where the tasks run. ``None``: in this process for ``jobs == 1``, else a local pool of
        ``jobs`` local worker processes. A ``distributed.Client`` gets ``retries=DASK_RETRIES``.
    jobs : int
        Processes of the local pool (only without ``executor``).
    progress : bool
        A tqdm bar over finished tasks.
    desc : str, optional
        The bar's label.
    already_done : int
        Tasks finished before (a resumed run): the bar starts there.
    on_done : callable, optional
        ``on_done(index, value, error)`` as each task finishes, in the order they finish.

    Returns
    -------
    list of (object, str or None)
        Per task: its value and ``None``, or ``None`` and :func:`describe` of what it raised.
        A task that raises does not stop the others.
    """
    check_engine(executor, jobs)
    tasks = list(tasks)
    out: list = [None] * len(tasks)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks) + already_done, initial=already_done, desc=desc)

    def done(i, value, error):
        out[i] = (value, error)
        if on_done is not None:
            on_done(i, value, error)
        if bar is not None:
            bar.update(1)

    try:
        if not tasks:
            pass
        elif executor is None and jobs == 1:
            for i, task in enumerate(tasks):
                try:
                    value = fn(task)
                except Exception as exc:  # noqa: BLE001 (recorded as a failed row; KeyboardInterrupt still stops the run)
                    done(i, None, describe(exc))
                else:
                    done(i, value, None)
        elif is_dask_client(executor):
            _run_dask(executor, fn, tasks, done)
        elif executor is None:
            # The platform's default start method: a forked child builds its own thread pool.
            pool = concurrent.futures.ProcessPoolExecutor(max_workers=jobs)
            finished = False
            try:
                _run_futures(pool, fn, tasks, done)
                finished = True
            finally:
                pool.shutdown(wait=finished, cancel_futures=True)
        else:
            _run_futures(executor, fn, tasks, done)
    finally:
        if bar is not None:
            bar.close()
    return out


def _run_futures(executor, fn, tasks, done) -> None:
    futures = {executor.submit(fn, task): i for i, task in enumerate(tasks)}
    try:
        for fut in concurrent.futures.as_completed(futures):
            try:
                value = fut.result()
            except Exception as exc:  # noqa: BLE001 (a failed row; includes BrokenProcessPool and CancelledError)
                done(futures[fut], None, describe(exc))
            else:
                done(futures[fut], value, None)
    finally:
        for fut in futures:
            fut.cancel()  # no-op for finished ones; drops the queue after an interrupt


def _run_dask(client, fn, tasks, done) -> None:
    from distributed import as_completed

    futures = client.map(fn, tasks, retries=DASK_RETRIES, pure=False)
    index = {fut.key: i for i, fut in enumerate(futures)}
    try:
        for fut in as_completed(futures):
            try:
                value = fut.result()
            except Exception as exc:  # noqa: BLE001 (a failed row: the task's error after the retries, KilledWorker, cancelled)
                done(index[fut.key], None, describe(exc))
            else:
                done(index[fut.key], value, None)
            fut.release()
    finally:
        pending = [fut for fut in futures if not fut.done()]
        if pending:
            client.cancel(pending)


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return value


def _parse(text: str, kind):
    if kind is str:
        return text
    if text == "":
        return None
    if kind is list:
        return json.loads(text)
    return kind(text)


MAX_LOG_BYTES = 1 << 30
"""The largest CSV log ``--resume`` reads (a sweep's rows take a few hundred bytes each)."""


class CsvLog:
    """A CSV file that rows are appended to as their tasks finish, flushed per task, so that an
    interrupted run keeps what finished.

    Parameters
    ----------
    path : path-like
        The CSV file; its folder must exist.
    fields : dict
        Column name → type (``int``, ``float``, ``str`` or ``list``, stored as JSON) in column order.
    resume : bool
        Keep the rows already in ``path`` (:attr:`previous`) and append after them; without it, or
        without a file, the file starts afresh with the header.
    """

    def __init__(self, path, fields: dict, resume: bool):
        self.path = Path(path)
        self.fields = dict(fields)
        recovered = self._recover() if resume and self.path.exists() else None
        self.previous: list[dict] = recovered[0] if recovered is not None else []
        # A row cut off mid-write is dropped at the first append (a resume refused before that,
        # e.g. for rows of another run, leaves the file as it was).
        self._keep: int | None = recovered[1] if recovered is not None else None
        if recovered is None:
            if self.path.exists() and not self.path.is_file():  # a FIFO would block the open
                raise InvalidArgumentError(f"out: cannot write {self.path} (it exists and is not a regular file)")
            try:
                with open(self.path, "w", newline="", encoding="utf-8") as fh:
                    csv.writer(fh).writerow(self.fields)
            except OSError as exc:
                raise InvalidArgumentError(f"out: cannot write {self.path} ({exc.strerror or exc})") from None
        self._fh: TextIO | None = None  # opened at the first append, so that a refused resume leaves nothing open

    def _unreadable(self, why: str) -> InvalidArgumentError:
        return InvalidArgumentError(
            f"resume: {self.path} is unreadable ({why}); repair or remove it, or run without resume "
            "or into another folder (the file is left as it was)"
        )

    def _recover(self):
        """``(rows, length)``: the rows of the file and the length of its complete lines, or None
        for an empty file. Reads only: anything it cannot use raises before the file is touched."""
        try:
            # a FIFO would block and a device (a link to /dev/zero) never end: regular files only
            if not self.path.is_file():
                raise self._unreadable("not a regular file")
            if self.path.stat().st_size > MAX_LOG_BYTES:
                raise self._unreadable(f"larger than {MAX_LOG_BYTES} bytes, not a log this program wrote")
            data = self.path.read_bytes()
        except OSError as exc:
            raise self._unreadable(exc.strerror or str(exc)) from None
        if not data.endswith(b"\n"):
            data = data[: data.rfind(b"\n") + 1]  # a row cut off mid-write is dropped: its task runs again
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise self._unreadable(f"not UTF-8 text: byte {exc.start} is {data[exc.start : exc.start + 1]!r}") from None
        reader = csv.reader(io.StringIO(text, newline=""))
        try:
            rows = list(reader)
        except csv.Error as exc:  # a field over csv.field_size_limit(), a NUL byte, ...
            raise self._unreadable(f"line {reader.line_num}: {exc}") from None
        if not rows:
            return None
        if rows[0] != list(self.fields):
            raise InvalidArgumentError(
                f"resume: {self.path} has the columns {','.join(rows[0])}, not this version's {','.join(self.fields)}; "
                "run without resume or into another folder"
            )
        parsed = []
        for line, cells in enumerate(rows[1:], start=2):
            if len(cells) != len(self.fields):
                continue  # damaged: its task runs again
            finished = dict(zip(self.fields, cells)).get("status") == "ok"
            try:
                row = {k: _parse(c, kind) for c, (k, kind) in zip(cells, self.fields.items())}
            except (ValueError, RecursionError) as exc:
                if finished:  # a finished task's record is damaged: not what a run wrote
                    raise self._unreadable(f"line {line}: {type(exc).__name__}: {exc}") from None
                continue  # damaged: its task runs again
            if finished:
                # a finished task's row has every value (only a failed row has empty outcomes);
                # kept with a hole, the aggregates would fail after the file had been rewritten
                empty = [k for k, kind in self.fields.items() if kind is not str and row[k] is None]
                if empty:
                    raise self._unreadable(f"line {line}: the finished task's row has no {', '.join(empty)}")
                negative = [k for k, kind in self.fields.items() if kind is int and row[k] < 0]
                if negative:  # every integer column is a count, a step or a seed
                    raise self._unreadable(f"line {line}: the finished task's row has a negative {', '.join(negative)}")
            parsed.append(row)
        return parsed, len(data)

    def append(self, rows) -> None:
        """Writes one task's rows and flushes them to the file."""
        if self._fh is None:
            if self._keep is not None:
                os.truncate(self.path, self._keep)
                self._keep = None
            self._fh = open(self.path, "a", newline="", encoding="utf-8")  # noqa: SIM115 (open across appends)
            self._writer = csv.DictWriter(self._fh, fieldnames=list(self.fields))
        assert self._fh is not None
        self._writer.writerows({k: _cell(r.get(k)) for k in self.fields} for r in rows)
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def run_logged(
    fn, tasks, key, rows_of, *, csv_path, fields, resume, rows_per_task, row_order=None, controllers=None, **engine
) -> list[dict]:
    """Runs the tasks with :func:`run_tasks` and returns their rows in task order.

    With ``csv_path`` each finished task's rows (``rows_of(task, value, error)``) are appended
    to that CSV as they come, ``resume`` skips the tasks whose ``rows_per_task`` rows are already
    there (restored rows ordered by ``row_order``), and the file ends as a full run's. ``engine``
    holds :func:`run_tasks`' keyword arguments (executor, jobs, progress, desc)."""
    log, done = None, {}
    if csv_path is not None:
        csv_path = Path(csv_path)
        csv_path.parent.mkdir(parents=True, exist_ok=True)
        log = CsvLog(csv_path, fields, resume)
        done = finished_tasks(log.previous, [key(t) for t in tasks], key, rows_per_task, str(log.path), controllers)
    todo = [i for i, t in enumerate(tasks) if key(t) not in done]
    fresh: dict = {}

    def on_done(j, value, error):
        fresh[todo[j]] = rows = rows_of(tasks[todo[j]], value, error)
        if log is not None:
            log.append(rows)

    try:
        run_tasks(fn, [tasks[i] for i in todo], already_done=len(tasks) - len(todo), on_done=on_done, **engine)
    finally:
        if log is not None:
            log.close()
    rows: list[dict] = []
    for i, task in enumerate(tasks):
        rows.extend(fresh[i] if i in fresh else sorted(done[key(task)], key=row_order or (lambda r: 0)))
    if log is not None:
        write_csv(log.path, fields, rows)
    return rows


def write_csv(path, fields, rows) -> None:
    """Writes ``rows`` to ``path`` at once (through a temporary file, so a reader never sees half of it)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(fields))
        w.writeheader()
        w.writerows({k: _cell(r.get(k)) for k in fields} for r in rows)
    os.replace(tmp, path)


def finished_tasks(previous, keys, key_of, rows_per_task: int, source: str, controllers=None) -> dict:
    """The tasks a resumed run can skip: ``{key: rows}`` for each key of ``keys`` with
    ``rows_per_task`` rows of status "ok" among ``previous`` (failed tasks run again).

    Raises :class:`InvalidArgumentError` for a row of a task not in ``keys`` (another run's file
    ``source``: merging it would mix two experiments)."""
    wanted = set(keys)
    by_key: dict = {}
    for row in previous:
        key = key_of(row)
        if key not in wanted:
            raise InvalidArgumentError(
                f"resume: {source} holds a row of another run (task {key}); resume with the same parameters, "
                "or run without resume or into another folder"
            )
        if controllers is not None and row.get("controller") not in controllers:
            raise InvalidArgumentError(
                f"resume: {source} is unreadable (a row of the controller {row.get('controller')!r}, which this "
                f"run does not have: {', '.join(controllers)}); run without resume or into another folder"
            )
        if row["status"] == "ok":
            by_key.setdefault(key, {})[row.get("controller")] = row
    return {k: list(v.values()) for k, v in by_key.items() if len(v) == rows_per_task}
