"""``fitmatch kslack``: K-slack outlier removal from the command line.

``fitmatch kslack homography MATCHES --eps 2 --k 10%`` and ``fitmatch kslack line DATA``;
JSON (inlier indices, model, per-round log) to stdout or ``--out``, ``--plot`` for a PNG,
a progress display on stderr while the rounds run. An ``sfm`` subcommand is added when
``fitmatch.cli.kslack_sfm`` exists.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

import click
import numpy as np

from fitmatch.cli.common import read_matches, write_json


def parse_k(text: str):
    """``"10%"`` -> 0.1, ``"0.1"`` -> 0.1, ``"25"`` -> 25, ``"all"`` -> "all".

    Examples
    --------
    >>> parse_k("10%"), parse_k("25"), parse_k("0.2"), parse_k("all")
    (0.1, 25, 0.2, 'all')
    """
    t = str(text).strip().lower()
    try:
        if t in ("all", "n"):
            return "all"
        if t.endswith("%"):
            return float(t[:-1]) / 100.0
        if t.isdigit():
            return int(t)
        return float(t)
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected an int, a fraction, a percentage or 'all'",
                                 param_hint="--k") from None


def run_with_progress(problem, k, backend, quiet: bool):
    """kslack() with a rich progress display on stderr."""
    import fitmatch
    from fitmatch.errors import FitmatchError

    if quiet:
        try:
            return fitmatch.kslack(problem, k=k, backend=backend)
        except FitmatchError as exc:
            raise click.ClickException(str(exc)) from exc
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    n = problem.n_data
    with Progress(TextColumn("[bold]K-slack"), BarColumn(), TextColumn("{task.description}"),
                  TimeElapsedColumn(), console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task("round 0", total=n)

        def cb(rec, alive):
            bar.update(task, completed=n - int(alive.sum()),
                       description=f"LP {rec.index + 1}: objective {rec.objective:.4g}, removed {len(rec.removed)}, "
                                   f"{int(alive.sum())} left ({rec.backend}, {rec.seconds:.2f} s)")

        try:
            return fitmatch.kslack(problem, k=k, backend=backend, progress=cb)
        except FitmatchError as exc:
            raise click.ClickException(str(exc)) from exc


def result_json(res, extra=None):
    """The JSON document the CLI writes."""
    out = dict(
        n_data=int(res.inliers.size), k=int(res.k), n_lps=int(res.n_lps),
        inliers=np.flatnonzero(res.inliers), removed=np.flatnonzero(~res.inliers),
        model=np.asarray(res.model), max_inlier_residual=res.max_inlier_residual, seconds=res.seconds,
        rounds=[dict(index=r.index, n_data=r.n_data, k=r.k, objective=r.objective, removed=r.removed,
                     dependent=r.dependent, seconds=r.seconds, iterations=r.iterations, backend=r.backend,
                     warm=r.warm) for r in res.rounds],
    )
    out.update(extra or {})
    return out


_common = [
    click.option("--eps", type=float, required=True, help="Tolerance (pixels for homography)."),
    click.option("--k", "k_text", default="10%", show_default=True, help="K: int, fraction, N%, or 'all'."),
    click.option("--backend", type=click.Choice(["auto", "highs-simplex", "highs-ipm", "clarabel"]),
                 default="auto", show_default=True),
    click.option("--out", default=None, help="JSON output file (default stdout)."),
    click.option("--plot", default=None, type=click.Path(dir_okay=False), help="Write a PNG here."),
    click.option("--quiet", is_flag=True, help="No progress display."),
]


def _options(f):
    for opt in reversed(_common):
        f = opt(f)
    return f


class _KSlackGroup(click.Group):
    def list_commands(self, ctx):
        names = super().list_commands(ctx)
        if importlib.util.find_spec("fitmatch.cli.kslack_sfm") is not None:
            names = sorted(set(names) | {"sfm"})
        return names

    def get_command(self, ctx, name):
        cmd = super().get_command(ctx, name)
        if cmd is None and name == "sfm" and importlib.util.find_spec("fitmatch.cli.kslack_sfm") is not None:
            cmd = getattr(importlib.import_module("fitmatch.cli.kslack_sfm"), "sfm")
        return cmd


@click.group(cls=_KSlackGroup)
def kslack():
    """K-slack outlier removal (Yu et al. 2011): one LP per round until the data fit within eps."""


@kslack.command()
@click.argument("matches", type=click.Path(dir_okay=False))
@_options
def homography(matches, eps, k_text, backend, out, plot, quiet):
    """Homography from MATCHES (text or .npz, columns x1 y1 x2 y2); H maps image 1 to image 2."""
    import fitmatch
    from fitmatch.errors import InputError

    src, dst = read_matches(matches)
    try:
        prob = fitmatch.Homography(src, dst, eps)
    except InputError as exc:
        raise click.BadParameter(str(exc)) from exc
    res = run_with_progress(prob, parse_k(k_text), backend, quiet)
    if plot:
        from fitmatch.plotting.kslack import match_plot

        match_plot(src, dst, res.inliers, plot, title=f"K-slack: kept {res.inliers.sum()} of {len(src)}")
    write_json(result_json(res, {"problem": "homography", "eps": eps}), out)


@kslack.command()
@click.argument("data", type=click.Path(dir_okay=False))
@_options
def line(data, eps, k_text, backend, out, plot, quiet):
    """Linear fit y ~ X w from DATA (text: columns x1 .. xd y; one x column gets an intercept)."""
    import fitmatch
    from fitmatch.errors import InputError

    path = Path(data)
    if not path.is_file():
        raise click.BadParameter(f"{data!r} does not exist", param_hint="DATA")
    try:
        m = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=2)
    except ValueError as exc:
        raise click.BadParameter(f"{data}: not a numeric table ({exc})", param_hint="DATA") from exc
    if m.shape[1] < 2:
        raise click.BadParameter(f"{data}: need at least 2 columns (x .. y), got {m.shape[1]}", param_hint="DATA")
    x = m[:, 0] if m.shape[1] == 2 else m[:, :-1]
    try:
        prob = fitmatch.LineFit(x, m[:, -1], eps)
    except InputError as exc:
        raise click.BadParameter(str(exc)) from exc
    res = run_with_progress(prob, parse_k(k_text), backend, quiet)
    if plot:
        if m.shape[1] != 2:
            raise click.BadParameter("--plot needs a single x column", param_hint="--plot")
        from fitmatch.plotting.kslack import line_panels

        line_panels(m[:, 0], m[:, 1], [(f"K={res.k}", res.model, np.flatnonzero(~res.inliers), res)], plot, eps=eps)
    write_json(result_json(res, {"problem": "line", "eps": eps}), out)
