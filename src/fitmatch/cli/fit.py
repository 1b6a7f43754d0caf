"""``fitmatch fit``: multi-model fitting of pre-matched points."""

from __future__ import annotations

import click

from fitmatch.cli.common import read_matches, write_json

# shown in --help without importing the algorithm (kept equal to pearl's defaults by a test)
HELP_DEFAULTS = {"threshold": 20.0, "label_cost": 200.0, "smoothness": 1.0, "n_proposals": 500}
HELP_DEFAULTS_F = {"threshold": 3.0, "label_cost": 40.0, "smoothness": 1.0, "n_proposals": 500}


@click.group()
def fit():
    """Fit several models to matches (PEARL: propose, expand, re-estimate labels)."""


@fit.command("homographies")
@click.argument("matches", type=click.Path(dir_okay=False))
@click.option("--threshold", type=float, default=None, show_default=str(HELP_DEFAULTS["threshold"]),
              help="T: outlier cost in symmetric-transfer-error pixels.")
@click.option("--label-cost", type=float, default=None, show_default=str(HELP_DEFAULTS["label_cost"]),
              help="beta: cost per model used.")
@click.option("--smoothness", type=float, default=None, show_default=str(HELP_DEFAULTS["smoothness"]),
              help="lambda: Potts weight per Delaunay edge.")
@click.option("--proposals", "n_proposals", type=int, default=None, show_default=str(HELP_DEFAULTS["n_proposals"]),
              help="Number of random minimal-sample proposals.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--json", "json_out", type=str, default=None, is_flag=False, flag_value="-",
              help="Write the result as JSON to this file ('-' or no value: stdout).")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Write a PNG of the matches coloured by model.")
def homographies(matches, threshold, label_cost, smoothness, n_proposals, seed, json_out, plot):
    """Fit homographies to MATCHES (columns x1 y1 x2 y2 ...; .txt/.csv or .npz) with PEARL.

    Example: fitmatch fit homographies matches.txt --threshold 20 --label-cost 200 --json out.json
    """
    _fit("homography", matches, threshold, label_cost, smoothness, n_proposals, seed, json_out, plot)


def _options(defaults, unit):
    def wrap(f):
        for opt in reversed([
                click.argument("matches", type=click.Path(dir_okay=False)),
                click.option("--threshold", type=float, default=None, show_default=str(defaults["threshold"]),
                             help=f"T: outlier cost in {unit} pixels."),
                click.option("--label-cost", type=float, default=None, show_default=str(defaults["label_cost"]),
                             help="beta: cost per model used."),
                click.option("--smoothness", type=float, default=None, show_default=str(defaults["smoothness"]),
                             help="lambda: Potts weight per Delaunay edge."),
                click.option("--proposals", "n_proposals", type=int, default=None,
                             show_default=str(defaults["n_proposals"]), help="Number of random minimal-sample proposals."),
                click.option("--seed", type=int, default=0, show_default=True),
                click.option("--json", "json_out", type=str, default=None, is_flag=False, flag_value="-",
                             help="Write the result as JSON to this file ('-' or no value: stdout)."),
                click.option("--plot", type=click.Path(dir_okay=False), default=None,
                             help="Write a PNG of the matches coloured by model.")]):
            f = opt(f)
        return f
    return wrap


@fit.command("fundamentals")
@_options(HELP_DEFAULTS_F, "Sampson-distance")
def fundamentals(matches, threshold, label_cost, smoothness, n_proposals, seed, json_out, plot):
    """Fit fundamental matrices (two-view motions, dst^T F src = 0) to MATCHES (columns x1 y1 x2 y2 ...;
    .txt/.csv or .npz) with PEARL.

    Example: fitmatch fit fundamentals matches.txt --json out.json
    """
    _fit("fundamental", matches, threshold, label_cost, smoothness, n_proposals, seed, json_out, plot)


def _fit(model, matches, threshold, label_cost, smoothness, n_proposals, seed, json_out, plot):
    from fitmatch.algorithms import pearl as P
    from fitmatch.errors import InputError
    from fitmatch.models import get_model

    M = get_model(model)
    src, dst = read_matches(matches)
    kw = dict(threshold=M.threshold if threshold is None else threshold,
              label_cost=M.label_cost if label_cost is None else label_cost,
              smoothness=M.smoothness if smoothness is None else smoothness,
              n_proposals=M.n_proposals if n_proposals is None else n_proposals, seed=seed)
    try:
        res = P.pearl(src, dst, model=model, **kw)
    except InputError as exc:
        raise click.UsageError(str(exc)) from exc
    what = "homographies" if model == "homography" else "fundamental matrices"
    sym = "H" if model == "homography" else "F"
    counts = [int((res.labels == k).sum()) for k in range(len(res.models))]
    if json_out is None:
        click.echo(f"{len(src)} matches -> {len(res.models)} {what}, "
                   f"{int((res.labels < 0).sum())} outliers; energy {res.energy:.3f} "
                   f"(data {res.data:.3f}, smooth {res.smooth:.3f}, label {res.label:.3f}), "
                   f"{res.n_iterations} iterations")
        for k, (H, c) in enumerate(zip(res.models, counts)):
            click.echo(f"  model {k}: {c} matches, {sym} = {[[round(v, 6) for v in row] for row in H.tolist()]}")
    else:
        write_json({"model": model, "parameters": kw, "n_matches": len(src), "models": res.models,
                    "labels": res.labels, "inliers_per_model": counts, "energy": res.energy,
                    "energy_parts": {"data": res.data, "smooth": res.smooth, "label": res.label},
                    "energy_trace": res.energy_trace, "steps": res.steps, "times": res.times,
                    "n_iterations": res.n_iterations}, json_out)
    if plot:
        from fitmatch.plotting.multimodel import plot_labels

        plot_labels(src, dst, res.labels, plot, title=f"{len(res.models)} {what}")
        click.echo(f"wrote {plot}", err=True)
