"""``fitmatch fit``: multi-model fitting of pre-matched points (PEARL): homographies or fundamental matrices."""

from __future__ import annotations

import click

from fitmatch.validation import positive_float, positive_int

from fitmatch.cli.common import (FitmatchGroup, Reporter, check_outputs, document, emit, fail, read_matches,
                                 require_homography_matches, standard_options)

# shown in --help without importing the algorithm (kept equal to the models' defaults by tests)
HELP_DEFAULTS = {"threshold": 20.0, "label_cost": 200.0, "smoothness": 1.0, "n_proposals": 300}
HELP_DEFAULTS_F = {"threshold": 5.0, "label_cost": 40.0, "smoothness": 1.0, "n_proposals": 200}


@click.group(cls=FitmatchGroup)
def fit():
    """Fit several models to matches (PEARL: propose, expand, re-estimate labels)."""


def _options(defaults, unit):
    def wrap(f):
        f = click.option("--json", "json_out", default=None, hidden=True, help="Same as --out.")(f)
        f = standard_options()(f)
        f = click.option("--proposals", "n_proposals", type=int, default=None, show_default=str(defaults["n_proposals"]),
                         help="Number of random minimal-sample proposals (per run).")(f)
        f = click.option("--smoothness", type=float, default=None, show_default=str(defaults["smoothness"]),
                         help="lambda: Potts weight per Delaunay edge.")(f)
        f = click.option("--label-cost", type=float, default=None, show_default=str(defaults["label_cost"]),
                         help="beta: cost per model used.")(f)
        f = click.option("--threshold", type=float, default=None, show_default=str(defaults["threshold"]),
                         help=f"T: outlier cost in {unit} pixels.")(f)
        return click.argument("matches")(f)

    return wrap


@fit.command("homographies")
@_options(HELP_DEFAULTS, "symmetric-transfer-error")
def homographies(matches, threshold, label_cost, smoothness, n_proposals, out, plot, quiet, seed, json_out):
    """Fit homographies to MATCHES (a match file or a data set such as adelaide:barrsmith) with PEARL.

    \b
    fitmatch fit homographies adelaide:barrsmith --out fit.json --plot labels.png
    fitmatch fit homographies matches.txt --threshold 20 --label-cost 200 --smoothness 1
    """
    _fit("homography", "fit homographies", matches, threshold, label_cost, smoothness, n_proposals, out, plot,
         quiet, seed, json_out)


@fit.command("fundamentals")
@_options(HELP_DEFAULTS_F, "Sampson-distance")
def fundamentals(matches, threshold, label_cost, smoothness, n_proposals, out, plot, quiet, seed, json_out):
    """Fit fundamental matrices (two-view motions, dst^T F src = 0, rank 2) to MATCHES (a match file or a
    data set such as adelaidef:breadcube) with PEARL.

    \b
    fitmatch fit fundamentals adelaidef:breadcube --out fit.json --plot motions.png
    fitmatch fit fundamentals matches.txt --threshold 5 --label-cost 40 --smoothness 1
    """
    _fit("fundamental", "fit fundamentals", matches, threshold, label_cost, smoothness, n_proposals, out, plot,
         quiet, seed, json_out)


def model_plural(model: str) -> str:
    """``"homography"`` -> ``"homographies"``, ``"fundamental"`` -> ``"fundamental matrices"``."""
    return "homographies" if model == "homography" else "fundamental matrices"


def _fit(model, command, matches, threshold, label_cost, smoothness, n_proposals, out, plot, quiet, seed, json_out):
    from fitmatch.algorithms import pearl as P
    from fitmatch.models import get_model

    out = out if out is not None else (None if json_out in (None, "-") else json_out)
    # the option values are checked before any work, named as the user typed them
    threshold = None if threshold is None else positive_float(threshold, "--threshold")
    label_cost = None if label_cost is None else positive_float(label_cost, "--label-cost", allow_zero=True)
    smoothness = None if smoothness is None else positive_float(smoothness, "--smoothness", allow_zero=True)
    n_proposals = None if n_proposals is None else positive_int(n_proposals, "--proposals")
    check_outputs(out, plot)
    rep = Reporter(quiet)
    M = get_model(model)
    m = read_matches(matches)
    if model == "homography":
        require_homography_matches(m)
    elif len(m) < M.min_matches:
        fail(f"MATCHES {m.source!r}: a fit of {model_plural(model)} needs at least {M.min_matches} matches, "
             f"the file has {len(m)}")
    kw = dict(threshold=M.threshold if threshold is None else threshold,
              label_cost=M.label_cost if label_cost is None else label_cost,
              smoothness=M.smoothness if smoothness is None else smoothness,
              n_proposals=M.n_proposals if n_proposals is None else n_proposals, seed=seed)
    what = model_plural(model)
    rep.say(f"{matches}: {len(m)} matches" + (f", labels {m.label_counts()}" if m.labels is not None else ""))
    with rep.progress("PEARL") as bar:
        bar(None, None, f"{what}: {kw['n_proposals']} proposals, alpha-expansion")
        res = P.pearl(m.src, m.dst, model=model, **kw)
    counts = [int((res.labels == k).sum()) for k in range(len(res.models))]
    rep.say(f"{len(m)} matches -> {len(res.models)} {what} {counts}, {int((res.labels < 0).sum())} outliers; "
            f"energy {res.energy:.3f} (data {res.data:.3f}, smooth {res.smooth:.3f}, label {res.label:.3f}), "
            f"{res.n_iterations} iterations")
    summary = dict(model=model, n_matches=len(m), models=res.models, labels=res.labels, inliers_per_model=counts,
                   energy=res.energy, energy_parts={"data": res.data, "smooth": res.smooth, "label": res.label},
                   energy_trace=res.energy_trace, steps=res.steps, times=res.times, n_iterations=res.n_iterations,
                   seconds=res.seconds)
    if m.labels is not None:
        from fitmatch.evaluation.misclassification import misclassification

        summary["input_labels"] = m.label_counts()
        summary["misclassification"] = float(misclassification(res.labels, m.labels))
        rep.say(f"misclassification against the file's labels: {100 * summary['misclassification']:.1f}%")
    if plot:
        from fitmatch.plotting.multimodel import plot_labels

        plot_labels(m.src, m.dst, res.labels, plot, image_a=m.image_1, image_b=m.image_2,
                    title=f"{len(res.models)} {what}")
        rep.say(f"wrote {plot}")
    emit(document(command, {"matches": matches, "n_matches": len(m)}, {"model": model, **kw}, res, **summary),
         out, quiet)
