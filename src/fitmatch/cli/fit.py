"""``fitmatch fit``: multi-model fitting of pre-matched points."""

from __future__ import annotations

import click

from fitmatch.cli.common import (FitmatchGroup, Reporter, check_outputs, document, emit, read_matches,
                                 require_homography_matches, standard_options)

# shown in --help without importing the algorithm (kept equal to pearl's defaults by a test)
HELP_DEFAULTS = {"threshold": 20.0, "label_cost": 200.0, "smoothness": 1.0, "n_proposals": 500}


@click.group(cls=FitmatchGroup)
def fit():
    """Fit several models to matches (PEARL: propose, expand, re-estimate labels)."""


@fit.command("homographies")
@click.argument("matches")
@click.option("--threshold", type=float, default=None, show_default=str(HELP_DEFAULTS["threshold"]),
              help="T: outlier cost in symmetric-transfer-error pixels.")
@click.option("--label-cost", type=float, default=None, show_default=str(HELP_DEFAULTS["label_cost"]),
              help="beta: cost per model used.")
@click.option("--smoothness", type=float, default=None, show_default=str(HELP_DEFAULTS["smoothness"]),
              help="lambda: Potts weight per Delaunay edge.")
@click.option("--proposals", "n_proposals", type=int, default=None, show_default=str(HELP_DEFAULTS["n_proposals"]),
              help="Number of random minimal-sample proposals.")
@click.option("--json", "json_out", default=None, hidden=True, help="Same as --out.")
@standard_options()
def homographies(matches, threshold, label_cost, smoothness, n_proposals, json_out, out, plot, quiet, seed):
    """Fit homographies to MATCHES (a match file or a data set such as adelaide:barrsmith) with PEARL.

    \b
    fitmatch fit homographies adelaide:barrsmith --out fit.json --plot labels.png
    fitmatch fit homographies matches.txt --threshold 20 --label-cost 200 --smoothness 1
    """
    from fitmatch.algorithms import pearl as P

    out = out if out is not None else (None if json_out in (None, "-") else json_out)
    check_outputs(out, plot)
    rep = Reporter(quiet)
    m = read_matches(matches)
    require_homography_matches(m)
    kw = dict(threshold=P.DEFAULT_THRESHOLD if threshold is None else threshold,
              label_cost=P.DEFAULT_LABEL_COST if label_cost is None else label_cost,
              smoothness=P.DEFAULT_SMOOTHNESS if smoothness is None else smoothness,
              n_proposals=P.DEFAULT_N_PROPOSALS if n_proposals is None else n_proposals, seed=seed)
    rep.say(f"{matches}: {len(m)} matches" + (f", labels {m.label_counts()}" if m.labels is not None else ""))
    with rep.progress("PEARL") as bar:
        bar(None, None, f"{kw['n_proposals']} proposals, alpha-expansion")
        res = P.pearl(m.src, m.dst, **kw)
    counts = [int((res.labels == k).sum()) for k in range(len(res.models))]
    rep.say(f"{len(m)} matches -> {len(res.models)} homographies {counts}, {int((res.labels < 0).sum())} outliers; "
            f"energy {res.energy:.3f} (data {res.data:.3f}, smooth {res.smooth:.3f}, label {res.label:.3f}), "
            f"{res.n_iterations} iterations")
    summary = dict(n_matches=len(m), models=res.models, labels=res.labels, inliers_per_model=counts,
                   energy=res.energy, energy_parts={"data": res.data, "smooth": res.smooth, "label": res.label},
                   energy_trace=res.energy_trace, steps=res.steps, times=res.times, n_iterations=res.n_iterations)
    if m.labels is not None:
        from fitmatch.evaluation.misclassification import misclassification

        summary["input_labels"] = m.label_counts()
        summary["misclassification"] = float(misclassification(res.labels, m.labels))
        rep.say(f"misclassification against the file's labels: {100 * summary['misclassification']:.1f}%")
    if plot:
        from fitmatch.plotting.multimodel import plot_labels

        plot_labels(m.src, m.dst, res.labels, plot, image_a=m.image_1, image_b=m.image_2,
                    title=f"{len(res.models)} homographies")
        rep.say(f"wrote {plot}")
    emit(document("fit homographies", {"matches": matches, "n_matches": len(m)}, kw, res,
                  **summary), out, quiet)
