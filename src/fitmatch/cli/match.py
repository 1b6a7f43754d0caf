"""``fitmatch match``: joint fitting & matching (EFM) of two images."""

from __future__ import annotations

import time

import click

from fitmatch.cli.common import Reporter, check_outputs, document, emit, fail, standard_options


@click.command()
@click.argument("inputs", nargs=-1, metavar="IMG1 IMG2 | DATASET")
@click.option("--model", "model", type=click.Choice(["homography", "fundamental"]), default="homography",
              show_default=True, help="Model class fitted while matching: homographies (planes) or fundamental "
                                      "matrices (rigid motions).")
@click.option("--variant", type=click.Choice(["efm2", "efm1", "ef", "noinit"]), default="efm2", show_default=True,
              help="noinit: homographies only.")
@click.option("--threshold", type=float, default=None, show_default="2",
              help="T: outlier cost / largest matching cost (pixels): symmetric transfer error (homography), "
                   "Sampson distance (fundamental).")
@click.option("--label-cost", type=str, default=None,
              show_default="homography: support, max(10 T, 0.3 S_max); fundamental: 30",
              help="beta: cost per model, a number, or (homography) a rule: support, support<F> (e.g. support0.45), "
                   "n/50.")
@click.option("--smoothness", type=float, default=None, show_default="T / 4", help="lambda: Potts weight (E2).")
@click.option("--sbr", type=float, default=0.8, show_default=True, help="Ratio of the initial SIFT matching.")
@click.option("--proposals", "n_proposals", type=int, default=300, show_default=True)
@click.option("--max-features", type=click.IntRange(min=0), default=8000, show_default=True,
              help="Keep at most this many strongest SIFT features per image (0: all).")
@click.option("--max-candidates", type=click.IntRange(min=0), default=0, show_default=True,
              help="Candidate right features per left feature and model (0: all with D < T).")
@click.option("--restarts", type=click.IntRange(min=1), default=None, show_default="3 for efm1/efm2, 1 otherwise",
              help="Independent seeded runs; the lowest final energy is kept.")
@click.option("--views", is_flag=True,
              help="Add homography proposals from affine view simulation (ASIFT-style, fitmatch.view_proposals): "
                   "for viewpoint changes past ~50 degrees (Oxford Graffiti 1->5, 1->6); +3-5 s on Graffiti. "
                   "Homography only.")
@click.option("--max-tilt", type=float, default=2.0, show_default=True, help="Largest simulated tilt (--views).")
@click.option("--json", "json_out", default=None, hidden=True, help="Same as --out.")
@standard_options()
def match(inputs, model, variant, threshold, label_cost, smoothness, sbr, n_proposals, max_features, max_candidates,
          restarts, views, max_tilt, json_out, out, plot, quiet, seed):
    """Detect SIFT in IMG1 and IMG2 (or a data set's pair, e.g. graffiti:3) and jointly fit homographies
    (or fundamental matrices, --model fundamental) and match features (EFM).

    \b
    fitmatch match img1.png img2.png --variant efm2 --out out.json --plot out.png
    fitmatch match graffiti:5 --views --out graf15.json
    fitmatch match left.png right.png --model fundamental --out motions.json
    """
    from fitmatch.algorithms.efm import efm
    from fitmatch.algorithms.efm.driver import EFM_DEFAULTS
    from fitmatch.features import detect
    from fitmatch.io import check_image, is_dataset_name, read_pair

    out = out if out is not None else (None if json_out in (None, "-") else json_out)
    check_outputs(out, plot)
    rep = Reporter(quiet)
    source = {}
    if len(inputs) == 1 and is_dataset_name(inputs[0]):
        pair = read_pair(inputs[0])
        img1, img2 = str(pair.image_a), str(pair.image_b)
        source["dataset"] = inputs[0]
    elif len(inputs) == 2:
        img1, img2 = (str(check_image(p, n)) for p, n in zip(inputs, ("IMG1", "IMG2")))
    else:
        fail(f"give two images IMG1 IMG2 or a data set such as graffiti:3 (got {len(inputs)} inputs)")
    source.update({"image_1": img1, "image_2": img2})
    if threshold is not None and not threshold > 0:
        fail(f"--threshold must be > 0, got {threshold}")
    if model != "homography":
        for flag, given in (("--views", views), ("--variant noinit", variant == "noinit")):
            if given:
                fail(f"{flag} is for --model homography only (got --model {model})")
    if label_cost is not None and model != "homography":
        try:
            label_cost = float(label_cost)
        except ValueError:
            fail(f"--label-cost must be a number for --model {model}, got {label_cost!r}")
    elif label_cost is not None:
        from fitmatch.algorithms.label_cost import parse_rule

        try:
            label_cost = float(label_cost)
        except ValueError:
            parse_rule(label_cost)  # InputError -> one Error line naming the rule
    t0 = time.perf_counter()
    with rep.progress("SIFT") as bar:
        bar(0, 2, img1)
        f1 = detect(img1, max_features)
        bar(1, 2, img2)
        f2 = detect(img2, max_features)
        bar(2, 2, f"{len(f1)} / {len(f2)} features")
    t_feat = time.perf_counter() - t0
    vp, t_views = None, 0.0
    if views:
        from fitmatch.algorithms.view_proposals import view_proposals

        t1 = time.perf_counter()
        with rep.progress("view proposals") as bar:
            bar(None, None, f"affine view simulation up to tilt {max_tilt:g}")
            T = EFM_DEFAULTS["homography"]["threshold"] if threshold is None else threshold
            vp = view_proposals(img1, img2, T, max_tilt=max_tilt, seed=seed, max_features=max_features)
        t_views = time.perf_counter() - t1
        rep.say(f"view proposals: {len(vp.models)} homographies (inliers {vp.inliers}) from {vp.n_features[0]} / "
                f"{vp.n_features[1]} simulated-view features ({t_views:.1f} s)")

    with rep.progress(variant.upper()) as bar:
        def progress(s):
            bar(None, None, f"run {s['restart']} {s['step']:<22s} energy {s['energy']:12.2f}  "
                            f"models {s['n_models']:3d}  matches {s['n_matches']:6d}")

        res = efm(f1, f2, threshold=threshold, label_cost=label_cost, smoothness=smoothness, seed=seed,
                  variant=variant, model=model, sbr=sbr, n_proposals=n_proposals, max_candidates=max_candidates,
                  restarts=restarts, proposals=vp, progress=None if quiet else progress)
    counts = [int((res.labels == k).sum()) for k in range(len(res.models))]
    used = dict(res.parameters)
    kind = "homographies" if model == "homography" else "fundamental matrices"
    rep.say(f"{variant}: {len(res.matches)} matches, {len(res.models)} {kind} {counts}, "
            f"energy {res.energy:.2f} (best of {len(res.restart_energies)} runs), beta {used.get('label_cost', 0):.1f}"
            f", {time.perf_counter() - t0:.1f} s")
    parameters = {**used, "variant": variant, "max_features": max_features, "views": views, "max_tilt": max_tilt}
    if plot is not None:
        from fitmatch.plotting.matches import plot_matches

        plot_matches(img1, img2, f1.xy, f2.xy, res.matches, res.labels,
                     title=f"{variant}: {len(res.matches)} matches, {len(res.models)} models", out=plot)
        rep.say(f"wrote {plot}")
    emit(document("match", source, parameters, res, variant=variant, image_1=img1, image_2=img2,
                  n_features=[len(f1), len(f2)],
                  view_proposals=None if vp is None else {"models": vp.models, "inliers": vp.inliers,
                                                          "n_features": list(vp.n_features)},
                  models=res.models, matches=res.matches, labels=res.labels, inliers_per_model=counts,
                  xy1=f1.xy[res.matches[:, 0]], xy2=f2.xy[res.matches[:, 1]], energy=res.energy,
                  restart_energies=res.restart_energies, energy_trace=res.energy_trace,
                  timings={"features": t_feat, "view_proposals": t_views, **res.timings}), out, quiet)
