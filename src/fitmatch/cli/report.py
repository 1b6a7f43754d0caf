"""``fitmatch report RESULTS --out DIR``: the HTML report of benchmark results (see the batch-runs tutorial)."""

from __future__ import annotations

import click


@click.command("report")
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--out", "out", type=click.Path(file_okay=False), default="fitmatch-report", show_default=True,
              help="Folder for index.html and its PNGs.")
@click.option("--quiet", "-q", "quiet", is_flag=True, help="No message on stderr.")
def report(results, out, quiet):
    """Write one HTML page (+ PNGs) of every results folder in or under RESULTS."""
    from fitmatch.bench.report import build_report
    from fitmatch.cli.bench import check_bench_dependencies

    check_bench_dependencies("inprocess")
    page = build_report(list(results), out)
    if not quiet:
        click.echo(f"wrote {page}", err=True)
