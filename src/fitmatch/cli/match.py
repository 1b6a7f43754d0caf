"""``fitmatch match``: joint fitting & matching (EFM) of two images."""

from __future__ import annotations

import time

import click

from fitmatch.cli.common import write_json


@click.command()
@click.argument("img1", type=click.Path(dir_okay=False))
@click.argument("img2", type=click.Path(dir_okay=False))
@click.option("--variant", type=click.Choice(["efm2", "efm1", "ef", "noinit"]), default="efm2", show_default=True)
@click.option("--threshold", type=float, default=2.0, show_default=True,
              help="T: outlier cost / largest symmetric transfer error (pixels).")
@click.option("--label-cost", type=str, default=None, show_default="support: max(10 T, 0.3 S_max)",
              help="beta: cost per model, a number, or a rule: support, support<F> (e.g. support0.45), n/50.")
@click.option("--smoothness", type=float, default=None, show_default="T / 4", help="lambda: Potts weight (E2).")
@click.option("--sbr", type=float, default=0.8, show_default=True, help="Ratio of the initial SIFT matching.")
@click.option("--proposals", "n_proposals", type=int, default=300, show_default=True)
@click.option("--max-features", type=int, default=8000, show_default=True,
              help="Keep at most this many strongest SIFT features per image (0: all).")
@click.option("--max-candidates", type=int, default=0, show_default=True,
              help="Candidate right features per left feature and model (0: all with D < T).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--restarts", type=int, default=None, show_default="3 for efm1/efm2, 1 otherwise",
              help="Independent seeded runs; the lowest final energy is kept.")
@click.option("--views", is_flag=True,
              help="Add homography proposals from affine view simulation (ASIFT-style, fitmatch.view_proposals): "
                   "for viewpoint changes past ~50 degrees (Oxford Graffiti 1->5, 1->6); +3-5 s on Graffiti.")
@click.option("--max-tilt", type=float, default=2.0, show_default=True, help="Largest simulated tilt (--views).")
@click.option("--json", "json_out", type=str, default=None, help="Write the result as JSON here ('-': stdout).")
@click.option("--plot", type=click.Path(dir_okay=False), default=None, help="PNG of the matches by model.")
@click.option("--quiet", is_flag=True, help="No progress lines.")
def match(img1, img2, variant, threshold, label_cost, smoothness, sbr, n_proposals, max_features, max_candidates,
          seed, json_out, plot, quiet, restarts=None, views=False, max_tilt=2.0):
    """Detect SIFT in IMG1 and IMG2 and jointly fit homographies and match features (EFM).

    Example: fitmatch match img1.png img2.png --variant efm2 --json out.json --plot out.png
    """
    from fitmatch.algorithms.efm import efm
    from fitmatch.errors import InputError
    from fitmatch.features import detect

    def say(msg):
        if not quiet:
            click.echo(msg, err=True)

    if not threshold > 0:
        raise click.BadParameter(f"must be > 0, got {threshold}", param_hint="--threshold")
    if label_cost is not None:
        from fitmatch.algorithms.label_cost import parse_rule
        try:
            label_cost = float(label_cost)
        except ValueError:
            try:
                parse_rule(label_cost)
            except InputError as exc:
                raise click.BadParameter(str(exc), param_hint="--label-cost") from exc
    t0 = time.perf_counter()
    try:
        f1 = detect(img1, max_features)
        f2 = detect(img2, max_features)
    except InputError as exc:
        raise click.UsageError(str(exc)) from exc
    t_feat = time.perf_counter() - t0
    say(f"features: {len(f1)} / {len(f2)} ({t_feat:.1f} s)")
    vp, t_views = None, 0.0
    if views:
        from fitmatch.algorithms.view_proposals import view_proposals

        t1 = time.perf_counter()
        try:
            vp = view_proposals(img1, img2, threshold, max_tilt=max_tilt, seed=seed, max_features=max_features)
        except InputError as exc:
            raise click.UsageError(str(exc)) from exc
        t_views = time.perf_counter() - t1
        say(f"view proposals: {len(vp.models)} homographies (inliers {vp.inliers}) from {vp.n_features[0]} / "
            f"{vp.n_features[1]} simulated-view features ({t_views:.1f} s)")

    def progress(s):
        say(f"  [{s['seconds']:6.1f} s] run {s['restart']} {s['step']:<22s} energy {s['energy']:12.2f}  "
            f"models {s['n_models']:3d}  "
            f"matches {s['n_matches']:6d}")

    try:
        res = efm(f1, f2, threshold=threshold, label_cost=label_cost, smoothness=smoothness, seed=seed,
                  variant=variant, sbr=sbr, n_proposals=n_proposals, max_candidates=max_candidates,
                  restarts=restarts, proposals=vp, progress=progress)
    except InputError as exc:
        raise click.UsageError(str(exc)) from exc
    counts = [int((res.labels == k).sum()) for k in range(len(res.models))]
    click.echo(f"{variant}: {len(res.matches)} matches, {len(res.models)} homographies {counts}, "
               f"energy {res.energy:.2f} (best of {len(res.restart_energies)} runs), {time.perf_counter() - t0:.1f} s")
    if json_out is not None:
        write_json({"variant": variant, "image_1": img1, "image_2": img2, "n_features": [len(f1), len(f2)],
                    "parameters": {"threshold": threshold, "label_cost": label_cost, "smoothness": smoothness,
                                   "sbr": sbr, "n_proposals": n_proposals, "max_features": max_features,
                                   "max_candidates": max_candidates, "seed": seed, "restarts": restarts,
                                   "views": views, "max_tilt": max_tilt},
                    "view_proposals": None if vp is None else {"models": vp.models, "inliers": vp.inliers,
                                                               "n_features": list(vp.n_features)},
                    "models": res.models, "matches": res.matches, "labels": res.labels,
                    "xy1": f1.xy[res.matches[:, 0]], "xy2": f2.xy[res.matches[:, 1]],
                    "energy": res.energy, "restart_energies": res.restart_energies,
                    "energy_trace": res.energy_trace,
                    "timings": {"features": t_feat, "view_proposals": t_views, **res.timings}}, json_out)
    if plot is not None:
        from fitmatch.plotting.matches import plot_matches

        plot_matches(img1, img2, f1.xy, f2.xy, res.matches, res.labels,
                     title=f"{variant}: {len(res.matches)} matches, {len(res.models)} models", out=plot)
        say(f"wrote {plot}")
