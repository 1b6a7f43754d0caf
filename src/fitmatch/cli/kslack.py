"""``fitmatch kslack``: K-slack outlier removal from the command line.

``fitmatch kslack homography MATCHES --eps 2 --k 10%``, ``fitmatch kslack line DATA`` and
``fitmatch kslack sfm DATASET`` (in :mod:`fitmatch.cli.kslack_sfm`, loaded when it runs).
MATCHES is a match file or a data-set name (:func:`fitmatch.io.read_matches`). The JSON
document (``"result"``: the :class:`~fitmatch.algorithms.kslack.KSlackResult`) goes to stdout
or ``--out``, ``--plot`` writes a PNG, a progress display runs on stderr (not with ``--quiet``).
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

import click
import numpy as np

from fitmatch.cli.common import (FitmatchGroup, Reporter, check_outputs, document, emit, fail, parse_k,
                                 read_matches, require_homography_matches, standard_options)

__all__ = ["kslack", "run_with_progress", "result_json"]

_SEED_HELP = "Recorded in the JSON (K-slack itself makes no random choice)."


def run_with_progress(problem, k, backend, quiet: bool, **kwargs):
    """:func:`fitmatch.kslack` with a rich progress display on stderr (none when ``quiet``)."""
    import fitmatch

    rep = Reporter(quiet)
    n = problem.n_data
    with rep.progress("K-slack") as bar:
        def cb(rec, alive):
            bar(n - int(alive.sum()), n, f"LP {rec.index + 1}: objective {rec.objective:.4g}, removed "
                                        f"{len(rec.removed)}, {int(alive.sum())} left ({rec.backend}, "
                                        f"{rec.seconds:.2f} s)")

        return fitmatch.kslack(problem, k=k, backend=backend, progress=None if quiet else cb, **kwargs)


def result_json(res, extra=None):
    """The summary keys of the K-slack documents (indices rather than masks)."""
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


_BACKENDS = ["auto", "highs-simplex", "highs-ipm", "clarabel"]


def _options(f):
    f = standard_options(seed_help=_SEED_HELP)(f)
    f = click.option("--backend", type=click.Choice(_BACKENDS), default="auto", show_default=True,
                     help="LP solver.")(f)
    f = click.option("--k", "k_text", default="10%", show_default=True,
                     help="K: an int, a fraction, N%, or 'all' (the L1 method).")(f)
    return click.option("--eps", type=float, required=True, help="Tolerance (pixels for a homography).")(f)


class _KSlackGroup(FitmatchGroup):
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
    """K-slack outlier removal: one LP per round until the data fit within eps (Yu et al., CVPR 2011)."""


@kslack.command()
@click.argument("matches")
@_options
def homography(matches, eps, k_text, backend, out, plot, quiet, seed):
    """Homography from MATCHES (a match file or a data set such as adelaide:barrsmith); H maps image 1 to 2.

    \b
    fitmatch kslack homography matches.txt --eps 2 --k 10% --out result.json --plot inliers.png
    """
    import fitmatch

    check_outputs(out, plot)
    k = parse_k(k_text)
    m = read_matches(matches)
    require_homography_matches(m)
    res = run_with_progress(fitmatch.Homography(m.src, m.dst, eps), k, backend, quiet)
    if plot:
        from fitmatch.features import load_gray
        from fitmatch.plotting.kslack import match_plot

        images = {}
        if m.image_1 is not None and m.image_2 is not None:
            images = {"image_a": load_gray(m.image_1), "image_b": load_gray(m.image_2)}
        match_plot(m.src, m.dst, res.inliers, plot, title=f"K-slack: kept {res.inliers.sum()} of {len(m)}",
                   **images)
        Reporter(quiet).say(f"wrote {plot}")
    extra = {"problem": "homography", "eps": eps}
    if m.labels is not None:
        extra["labels"] = m.label_counts()
        extra["kept_per_label"] = {int(v): int((res.inliers & (m.labels == v)).sum()) for v in np.unique(m.labels)}
    emit(document("kslack homography", {"matches": matches, "n_matches": len(m)},
                  {"eps": eps, "k": k_text, "backend": backend, "seed": seed}, res, **result_json(res, extra)),
         out, quiet)


@kslack.command()
@click.argument("data")
@_options
def line(data, eps, k_text, backend, out, plot, quiet, seed):
    """Linear fit y ~ X w from DATA (text: columns x1 .. xd y; one x column gets an intercept)."""
    import fitmatch
    from fitmatch.errors import InputError

    check_outputs(out, plot)
    k = parse_k(k_text)
    path = Path(data)
    what = f"DATA {data!r}"
    if not path.is_file():
        fail(f"{what}: does not exist")
    try:
        m = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=2)
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{what}: not a numeric table ({type(exc).__name__})") from None
    if m.shape[1] < 2 or m.shape[0] == 0:
        fail(f"{what}: need at least 2 columns (x .. y) and one row, got shape {m.shape}")
    x = m[:, 0] if m.shape[1] == 2 else m[:, :-1]
    if plot and m.shape[1] != 2:
        fail("--plot needs a single x column")
    res = run_with_progress(fitmatch.LineFit(x, m[:, -1], eps), k, backend, quiet)
    if plot:
        from fitmatch.plotting.kslack import line_panels

        line_panels(m[:, 0], m[:, 1], [(f"K={res.k}", res.model, np.flatnonzero(~res.inliers), res)], plot, eps=eps)
        Reporter(quiet).say(f"wrote {plot}")
    emit(document("kslack line", {"data": data, "n_data": len(m)},
                  {"eps": eps, "k": k_text, "backend": backend, "seed": seed}, res,
                  **result_json(res, {"problem": "line", "eps": eps})), out, quiet)
