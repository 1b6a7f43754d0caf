"""``fitmatch bench GRID.toml``: run an experiment grid (see the batch-runs tutorial)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import click

from fitmatch.cli.common import fail

#: what `fitmatch bench` needs beyond the core install (the `dask` extra of pyproject.toml)
INSTALL_HINT = "pip install 'fitmatch[dask]'"


def check_bench_dependencies(scheduler=None) -> None:
    """Fail with one line naming the extra when pandas is missing (the results table needs it, also
    with ``--scheduler inprocess``); a missing Dask is reported by the runner when a cluster is needed."""
    if importlib.util.find_spec("pandas") is None:
        fail(f"fitmatch bench needs pandas for its results table, which is not installed: {INSTALL_HINT} "
             f"(Dask distributed and pandas)")


@click.command("bench")
@click.argument("grids", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out", type=click.Path(file_okay=False), default=None,
              help="Results folder of a single GRID (default: bench-results/<grid name>); with several "
                   "GRIDs, the parent folder: results go to OUT/<grid name>.")
@click.option("--scheduler", default=None,
              help="'inprocess', or a Dask scheduler address tcp://HOST:PORT (default: a local Dask cluster; "
                   "in-process for a single task).")
@click.option("--workers", "n_workers", type=int, default=None, help="Local cluster worker processes (default: CPUs).")
@click.option("--fresh", is_flag=True, help="Discard earlier results in --out instead of resuming.")
@click.option("--no-retry-failed", is_flag=True, help="On resume, do not rerun tasks that failed before.")
@click.option("--data-root", type=click.Path(file_okay=False), default=None,
              help="FITMATCH_DATA for the workers (default: their own).")
@click.option("--max-tasks", type=int, default=None, help="Run at most this many of the tasks not yet done.")
@click.option("--seeds", "max_seeds", type=int, default=None,
              help="Only the first N seeds of every experiment (a quick run; the full run resumes from it).")
@click.option("--select", default=None,
              help="Run only the tasks whose '<label> <method> <dataset> <param>=<value> ...' contains "
                   "this text (e.g. 'T=2.0').")
@click.option("--list", "list_only", is_flag=True, help="Print the expanded tasks and exit.")
@click.option("--quiet", "-q", "quiet", is_flag=True, help="No progress bar.")
@click.option("--no-progress", is_flag=True, hidden=True, help="Same as --quiet.")
def bench(grids, out, scheduler, n_workers, fresh, no_retry_failed, data_root, max_tasks, max_seeds, select,
          list_only, quiet, no_progress):
    """Run every task of each GRID (dataset x method x parameters x seeds); resumable.

    Needs the dask extra (pip install 'fitmatch[dask]'). Seeds come from each GRID; --out is a folder.
    """
    from fitmatch.bench.grid import load_grid

    no_progress = no_progress or quiet
    if not list_only:
        check_bench_dependencies(scheduler)
    loaded = [load_grid(g) for g in grids]
    failed = 0
    for g in loaded:
        if len(loaded) == 1 and out:
            dest = out
        else:
            dest = str(Path(out or "bench-results") / g.name)
        failed += _one(g, dest, scheduler, n_workers, fresh, no_retry_failed, data_root, max_tasks, max_seeds,
                       select, list_only, no_progress)
    if failed:
        raise SystemExit(1)


def _one(g, out, scheduler, n_workers, fresh, no_retry_failed, data_root, max_tasks, max_seeds, select, list_only,
         no_progress) -> int:
    from fitmatch.bench.grid import expand
    from fitmatch.bench.runner import run_grid

    if list_only:
        from fitmatch.bench.tasks import get_task

        for t in expand(g, max_seeds):
            miss = get_task(t.method).missing()
            flag = f"  [pending: needs fitmatch.{', fitmatch.'.join(miss)}]" if miss else ""
            click.echo(f"{t.task_id}  {t.method:22s} {t.dataset_name():28s} seed={t.seed} {t.params}{flag}")
        return 0
    s = run_grid(g, out, scheduler=scheduler, n_workers=n_workers, resume=not fresh,
                 retry_failed=not no_retry_failed, progress=not no_progress, data_root=data_root,
                 max_tasks=max_tasks, max_seeds=max_seeds, select=select)
    click.echo(f"{g.name}: {s.n_tasks} tasks, {s.n_ok} ran ok, {s.n_failed} failed, {s.n_skipped} already done "
               f"[{s.executor}, {s.wall_s:.1f} s] -> {out}"
               + (f"; {s.n_pending} pending (algorithm not in this checkout)" if s.n_pending else ""))
    for tid, err in s.failed[:10]:
        click.echo(f"  failed {tid}: {err}", err=True)
    return s.n_failed
