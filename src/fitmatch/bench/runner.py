"""Run a grid through a ``concurrent.futures``-shaped executor; resumable and fault tolerant.

Results of a grid live in one folder:

``tasks.jsonl``
    The durable log: one JSON record per finished task, appended (and flushed) as soon as it
    arrives. A rerun reads it and skips every task whose ``task_id`` already has an ``ok``
    record (failed tasks are retried unless ``retry_failed=False``).
``results.csv``
    The tidy table, one row per task (latest record of each ``task_id``): ``task_id``,
    ``experiment``, ``label``, ``method``, ``dataset`` (+ ``dataset.<arg>`` columns), ``seed``,
    ``param.<name>`` columns, ``status``, ``error``, ``wall_s``, ``cpu_s``, ``host``, ``pid``,
    ``code_version`` and one column per metric.
``metadata.json``
    Grid name, source and text, code version (``git describe``), machine, executor, times,
    counts, and the grid's ``[report]`` table.

Executors: one task (or ``scheduler="inprocess"``) runs in this process; otherwise a local
``distributed.LocalCluster`` (``n_workers`` processes, one thread each) is started, or the
Dask scheduler at ``scheduler="tcp://HOST:PORT"`` is used; any ``concurrent.futures.Executor``
may be passed as ``executor``.

Examples
--------
>>> import tempfile
>>> from fitmatch.bench.grid import parse_grid
>>> g = parse_grid('''
... [grid]
... name = "doc"
... seeds = 3
... [[experiment]]
... method = "debug.sleep"
... datasets = ["none"]
... ''')
>>> out = tempfile.mkdtemp()
>>> s = run_grid(g, out, scheduler="inprocess", progress=False)
>>> s.n_ok, s.n_skipped
(3, 0)
>>> run_grid(g, out, scheduler="inprocess", progress=False).n_skipped
3
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from fitmatch.bench.grid import Grid, Task, expand, load_grid
from fitmatch.bench.tasks import get_task, run_task
from fitmatch.errors import InputError

LOG = "tasks.jsonl"
TABLE = "results.csv"
META = "metadata.json"


class InProcessExecutor(cf.Executor):
    """A ``concurrent.futures.Executor`` that runs each call at ``submit`` time, here."""

    def submit(self, fn, /, *args, **kwargs):
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # pragma: no cover - run_task does not raise
            fut.set_exception(exc)
        return fut


@dataclass
class RunSummary:
    """What :func:`run_grid` did: counts, the results folder, the executor used, wall time.

    ``n_tasks`` counts the runnable tasks; ``n_pending`` the tasks of pending methods (their
    algorithm is not in this checkout), which are listed in ``metadata.json`` but not run."""

    out_dir: Path
    n_tasks: int
    n_ok: int = 0
    n_failed: int = 0
    n_skipped: int = 0
    n_pending: int = 0
    executor: str = ""
    wall_s: float = 0.0
    failed: list = field(default_factory=list)


def code_version() -> str:
    """``git describe --always --dirty --tags`` of the checkout holding this package, or the
    package version when not in a git checkout."""
    import fitmatch

    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=here,
                             capture_output=True, text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return f"{fitmatch.__version__}+git.{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return fitmatch.__version__


def machine() -> dict:
    return {"host": platform.node(), "platform": platform.platform(), "python": sys.version.split()[0],
            "cpu_count": os.cpu_count()}


def load_records(out_dir) -> dict[str, dict]:
    """Latest record per ``task_id`` from ``tasks.jsonl`` (an ``ok`` record is never replaced
    by a later failure of the same task). Empty dict when there is none."""
    path = Path(out_dir) / LOG
    recs: dict[str, dict] = {}
    if not path.is_file():
        return recs
    with path.open() as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError:  # a line cut short by a crash
                continue
            old = recs.get(r["task_id"])
            if old is not None and old["status"] == "ok" and r["status"] != "ok":
                continue
            recs[r["task_id"]] = r
    return recs


def _on_sigterm_interrupt():
    """In the main thread: make SIGTERM raise KeyboardInterrupt (so that a terminated run shuts
    its local cluster down and writes its table); returns the previous handler, or None."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    return signal.signal(signal.SIGTERM, handler)


def _pending_groups(pending: list[Task], missing: dict) -> list[dict]:
    groups: dict[tuple, dict] = {}
    for t in pending:
        g = groups.setdefault((t.method, t.label, t.dataset_name()), {
            "method": t.method, "label": t.label, "dataset": t.dataset_name(),
            "missing": ["fitmatch." + m for m in missing[t.method]], "n_tasks": 0})
        g["n_tasks"] += 1
    return list(groups.values())


def _execute(spec: dict, data_root: str | None) -> dict:
    return run_task(spec, data_root)


def _make_executor(scheduler, n_workers):
    """(executor, description, closer)."""
    if scheduler == "inprocess":
        return InProcessExecutor(), "in-process", lambda: None
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover
        raise InputError("running a grid on Dask needs the 'distributed' package "
                         "(pip install 'fitmatch[dask]'), or use scheduler='inprocess'") from exc
    if scheduler:
        if not str(scheduler).startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
            raise InputError(f"scheduler must be 'inprocess' or a Dask address like tcp://HOST:PORT, "
                             f"got {scheduler!r}")
        client = Client(scheduler)
        desc = f"dask scheduler {scheduler} ({len(client.scheduler_info()['workers'])} workers)"
        return client.get_executor(pure=False), desc, client.close
    n = n_workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = Client(cluster)

    def close():
        client.close()
        cluster.close()

    return client.get_executor(pure=False), f"dask LocalCluster ({n} worker processes)", close


def _row(task: Task, rec: dict) -> dict:
    row = {"task_id": task.task_id, "experiment": task.experiment, "label": task.label,
           "method": task.method, "dataset": task.dataset_name()}
    for k, v in sorted(task.dataset.items()):
        if k != "name":
            row[f"dataset.{k}"] = v
    row["seed"] = task.seed
    for k, v in sorted(task.params.items()):
        row[f"param.{k}"] = v
    for k in ("status", "error", "wall_s", "cpu_s", "host", "pid", "code_version"):
        row[k] = rec.get(k, "")
    for k, v in rec.get("metrics", {}).items():
        row[k] = v
    return row


def table_frame(out_dir, tasks: list[Task] | None = None):
    """The tidy table (pandas DataFrame) of the records in ``tasks.jsonl``; only ``tasks`` when given.
    Readable while a run is still writing the log."""
    import pandas as pd

    recs = load_records(out_dir)
    if tasks is None:
        tasks = [Task.from_spec(r["spec"], r.get("label", ""), r.get("experiment", 0)) for r in recs.values()]
    rows = [_row(t, recs[t.task_id]) for t in tasks if t.task_id in recs]
    return pd.DataFrame(rows).convert_dtypes()


def write_table(out_dir, tasks: list[Task] | None = None) -> Path:
    """(Re)write ``results.csv`` from ``tasks.jsonl``; only ``tasks`` when given."""
    path = Path(out_dir) / TABLE
    table_frame(out_dir, tasks).to_csv(path, index=False)
    return path


def run_grid(grid, out_dir, *, scheduler: str | None = None, n_workers: int | None = None,
             executor: cf.Executor | None = None, resume: bool = True, retry_failed: bool = True,
             progress: bool = True, data_root: str | None = None, on_record=None,
             max_tasks: int | None = None, max_seeds: int | None = None, select: str | None = None) -> RunSummary:
    """Run every task of ``grid`` (a :class:`~fitmatch.bench.grid.Grid` or a path) into ``out_dir``.

    Parameters
    ----------
    grid : Grid or path
    out_dir : path
        Results folder (created); see the module docstring for its files.
    scheduler : {None, "inprocess", "tcp://HOST:PORT"}
        None: in-process for a single task, else a local Dask cluster.
    n_workers : int, optional
        Worker processes of the local cluster (default: CPU count).
    executor : concurrent.futures.Executor, optional
        Use this executor instead (not shut down here).
    resume : bool, default True
        Skip tasks that already have an ``ok`` record in ``out_dir`` (False: start afresh).
    retry_failed : bool, default True
        On resume, run again the tasks whose last record is a failure.
    progress : bool, default True
        Show a rich progress bar with ETA (on stderr).
    data_root : str, optional
        ``FITMATCH_DATA`` for the workers (default: theirs).
    on_record : callable, optional
        Called with each new record in the driver as it arrives (tests use it).
    max_tasks : int, optional
        Run at most this many of the tasks not yet done.
    max_seeds : int, optional
        Only the first that many seeds of every experiment (see :func:`~fitmatch.bench.grid.expand`).
    select : str, optional
        Run only the tasks whose ``"<label> <method> <dataset> <param>=<value> ..."``
        (:meth:`~fitmatch.bench.grid.Task.select_text`) contains this text, e.g. ``"T=2.0"``
        (the table and metadata still cover the whole grid).

    Returns
    -------
    RunSummary
    """
    if not isinstance(grid, Grid):
        grid = load_grid(grid)
    full = expand(grid)
    missing = {m: get_task(m).missing() for m in {t.method for t in full}}  # fails fast on a typo
    # the table and metadata cover the whole grid; max_seeds / select / max_tasks limit what runs
    table_tasks = [t for t in full if not missing[t.method]]
    all_tasks = expand(grid, max_seeds) if max_seeds is not None else full
    tasks = [t for t in all_tasks if not missing[t.method]]
    pending = [t for t in all_tasks if missing[t.method]]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / LOG
    if not resume and log_path.exists():
        log_path.unlink()
    done = load_records(out_dir)
    todo = [t for t in tasks if t.task_id not in done or (retry_failed and done[t.task_id]["status"] != "ok")]
    summary = RunSummary(out_dir=out_dir, n_tasks=len(tasks), n_skipped=len(tasks) - len(todo),
                         n_pending=len(pending))
    if select:
        todo = [t for t in todo if select in t.select_text()]
    if max_tasks is not None:
        todo = todo[:max_tasks]
    version = code_version()
    started = time.time()
    meta = {"grid": grid.name, "title": grid.meta.get("title", grid.name),
            "description": grid.meta.get("description", ""), "source": grid.source,
            "grid_meta": grid.meta, "report": grid.report, "code_version": version, "machine": machine(),
            "started": started, "n_tasks": len(table_tasks), "max_seeds": max_seeds,
            "pending": _pending_groups(pending, missing),
            "tasks": {t.task_id: {"spec": t.spec(), "label": t.label, "experiment": t.experiment}
                      for t in table_tasks}}
    closer = lambda: None  # noqa: E731
    if not todo:
        desc = "none (nothing to run)"
    elif executor is not None:
        desc = type(executor).__name__
    elif scheduler is None and len(todo) <= 1:
        executor, desc = InProcessExecutor(), "in-process"
    elif todo:
        executor, desc, closer = _make_executor(scheduler, n_workers)
    summary.executor = desc
    meta["executor"] = desc
    if not todo and (out_dir / META).is_file():  # nothing runs: keep where and when the tasks ran
        try:
            old = json.loads((out_dir / META).read_text())
            meta["executor"], meta["started"] = old.get("executor", desc), old.get("started", started)
        except (OSError, json.JSONDecodeError):
            pass
    meta["finished"] = None  # rewritten at the end; a report of a run in progress reads the log
    (out_dir / META).write_text(json.dumps(meta, indent=1, default=str) + "\n")
    write_table(out_dir, table_tasks)
    t0 = time.perf_counter()
    previous = _on_sigterm_interrupt()
    try:
        if todo:
            _drive(executor, todo, log_path, version, data_root, progress, on_record, summary, grid.name)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        closer()
        summary.wall_s = time.perf_counter() - t0
        write_table(out_dir, table_tasks)
        recs = load_records(out_dir)
        meta.update({"finished": time.time(), "wall_s": summary.wall_s,

                     "n_ok": sum(1 for t in table_tasks if recs.get(t.task_id, {}).get("status") == "ok"),
                     "n_failed": sum(1 for t in table_tasks if recs.get(t.task_id, {}).get("status") == "error")})
        (out_dir / META).write_text(json.dumps(meta, indent=1, default=str) + "\n")
    return summary


def _completed(executor, todo, data_root):
    """(future, task) pairs as they complete. In-process: one task at a time, each recorded
    before the next starts; otherwise everything is submitted at once."""
    if isinstance(executor, InProcessExecutor):
        for t in todo:
            yield executor.submit(_execute, t.spec(), data_root), t
        return
    by_future = {executor.submit(_execute, t.spec(), data_root): t for t in todo}
    for fut in cf.as_completed(by_future):
        yield fut, by_future[fut]


def _drive(executor, todo, log_path, version, data_root, progress, on_record, summary, name):
    bar = None
    if progress:
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        bar = Progress(TextColumn(f"[bold]{name}"), BarColumn(), MofNCompleteColumn(),
                       TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
                       TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True))
        bar.start()
        bar_id = bar.add_task(name, total=len(todo), failed=0)
    recorded: set[str] = set()
    try:
        with log_path.open("a") as log:
            for fut, t in _completed(executor, todo, data_root):
                try:
                    rec = fut.result()
                except Exception as exc:  # the executor lost the task (e.g. killed worker too often)
                    rec = {"status": "error", "error": f"{type(exc).__name__}: {exc}", "traceback": "",
                           "metrics": {}, "wall_s": float("nan"), "cpu_s": float("nan"), "host": "", "pid": 0}
                if t.task_id in recorded:  # pragma: no cover - a future resolves once
                    continue
                recorded.add(t.task_id)
                rec.update({"task_id": t.task_id, "spec": t.spec(), "label": t.label,
                            "experiment": t.experiment, "code_version": version})
                log.write(json.dumps(rec, default=str) + "\n")
                log.flush()
                if rec["status"] == "ok":
                    summary.n_ok += 1
                else:
                    summary.n_failed += 1
                    summary.failed.append((t.task_id, rec["error"]))
                if bar is not None:
                    bar.update(bar_id, advance=1, failed=summary.n_failed)
                if on_record is not None:
                    on_record(rec)
    finally:
        if bar is not None:
            bar.stop()
