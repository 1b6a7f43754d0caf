"""``fitmatch bench GRID.toml``: run an experiment grid (see docs/bench.md)."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("bench")
@click.argument("grid", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out", type=click.Path(file_okay=False), default=None,
              help="Results folder (default: bench-results/<grid name>).")
@click.option("--scheduler", default=None,
              help="'inprocess', or a Dask scheduler address tcp://HOST:PORT (default: a local Dask cluster; "
                   "in-process for a single task).")
@click.option("--workers", "n_workers", type=int, default=None, help="Local cluster worker processes (default: CPUs).")
@click.option("--fresh", is_flag=True, help="Discard earlier results in --out instead of resuming.")
@click.option("--no-retry-failed", is_flag=True, help="On resume, do not rerun tasks that failed before.")
@click.option("--data-root", type=click.Path(file_okay=False), default=None,
              help="FITMATCH_DATA for the workers (default: their own).")
@click.option("--max-tasks", type=int, default=None, help="Run at most this many pending tasks.")
@click.option("--list", "list_only", is_flag=True, help="Print the expanded tasks and exit.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def bench(grid, out, scheduler, n_workers, fresh, no_retry_failed, data_root, max_tasks, list_only, no_progress):
    """Run every task of GRID (dataset x method x parameters x seeds); resumable."""
    from fitmatch.bench.grid import expand, load_grid
    from fitmatch.bench.runner import run_grid
    from fitmatch.errors import InputError

    try:
        g = load_grid(grid)
        if list_only:
            from fitmatch.bench.tasks import get_task

            for t in expand(g):
                miss = get_task(t.method).missing()
                flag = f"  [pending: needs fitmatch.{', fitmatch.'.join(miss)}]" if miss else ""
                click.echo(f"{t.task_id}  {t.method:22s} {t.dataset_name():28s} seed={t.seed} {t.params}{flag}")
            return
        out = out or str(Path("bench-results") / g.name)
        s = run_grid(g, out, scheduler=scheduler, n_workers=n_workers, resume=not fresh,
                     retry_failed=not no_retry_failed, progress=not no_progress, data_root=data_root,
                     max_tasks=max_tasks)
    except InputError as exc:
        raise click.UsageError(str(exc)) from exc
    click.echo(f"{g.name}: {s.n_tasks} tasks, {s.n_ok} ran ok, {s.n_failed} failed, {s.n_skipped} already done "
               f"[{s.executor}, {s.wall_s:.1f} s] -> {out}"
               + (f"; {s.n_pending} pending (algorithm not in this checkout)" if s.n_pending else ""))
    for tid, err in s.failed[:10]:
        click.echo(f"  failed {tid}: {err}", err=True)
    if s.n_failed:
        raise SystemExit(1)
