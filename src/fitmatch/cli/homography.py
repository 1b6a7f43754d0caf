"""``fitmatch homography``: robust homography between two images or from a match file."""

from __future__ import annotations

import click

from fitmatch.cli.common import (Reporter, check_outputs, document, emit, fail, read_matches,
                                 require_homography_matches, standard_options)


@click.command("homography")
@click.argument("inputs", nargs=-1, metavar="IMG1 IMG2 | MATCHES | DATASET | IMG1 IMG2 MATCHES")
@click.option("--matches", "matches_file", default=None, hidden=True, help="Same as giving MATCHES.")
@click.option("--eps", type=float, default=2.0, show_default=True, help="Inlier tolerance (px).")
@click.option("--k", "k", type=float, default=None, help="Run the K-slack stage with this K, a fraction of the "
              "pre-filtered matches (default: no K-slack stage).")
@click.option("--refine", type=click.Choice(["ml", "symmetric", "sigma", "robust-lsq", "lsq", "linf", "linf+lsq", "none"]), default=None,
              help="Final fit on the restored inliers (default: fitmatch's).")
@click.option("--ratio", type=float, default=0.8, show_default=True, help="SIFT ratio test (images only).")
@click.option("--indices/--no-indices", default=True, show_default=True, help="List inlier indices in the JSON.")
@standard_options(seed_help="Seed of the USAC pre-filter and the consensus search.")
def homography(inputs, matches_file, eps, k, refine, ratio, indices, out, plot, quiet, seed):
    """Estimate H (image 1 -> image 2, pixels) robustly: USAC pre-filter, consensus search, LS fit.

    \b
    fitmatch homography IMG1 IMG2 --plot mosaic.png        SIFT + ratio test, then H
    fitmatch homography MATCHES --out h.json               a match file (x1 y1 x2 y2 ...)
    fitmatch homography cmp:graf                           a data set (graffiti:3, adelaide:NAME)
    fitmatch homography IMG1 IMG2 MATCHES --plot p.png     a match file, images for the plot
    """
    import numpy as np

    import fitmatch
    from fitmatch.io import check_image, is_dataset_name, read_pair

    check_outputs(out, plot)
    rep = Reporter(quiet)
    inputs = list(inputs) + ([matches_file] if matches_file is not None else [])
    img_a = img_b = None
    H_true = None
    source = {}
    if len(inputs) == 1 and is_dataset_name(inputs[0]):
        pair = read_pair(inputs[0])
        img_a, img_b, H_true = pair.image_a, pair.image_b, pair.H
        source = {"dataset": inputs[0]}
        if pair.matches is not None:
            m = read_matches(inputs[0])
            require_homography_matches(m)
            src, dst = m.src, m.dst
        else:
            inputs = [str(img_a), str(img_b)]
    if len(inputs) == 2:
        from fitmatch.features import sift_matches

        img_a, img_b = (str(check_image(p, n)) for p, n in zip(inputs, ("IMG1", "IMG2")))
        with rep.progress("SIFT") as bar:
            bar(None, None, f"{img_a} and {img_b}, ratio {ratio:g}")
            src, dst = sift_matches(img_a, img_b, ratio=ratio)
        source.update({"image_1": str(img_a), "image_2": str(img_b), "ratio": ratio})
    elif len(inputs) in (1, 3) and not source:
        m = read_matches(inputs[-1])
        require_homography_matches(m)
        src, dst = m.src, m.dst
        source = {"matches": inputs[-1]}
        if len(inputs) == 3:
            img_a, img_b = (str(check_image(p, n)) for p, n in zip(inputs[:2], ("IMG1", "IMG2")))
            source.update({"image_1": img_a, "image_2": img_b})
    elif not source:
        fail("give two images IMG1 IMG2, a match file MATCHES, a data set, or IMG1 IMG2 MATCHES "
             f"(got {len(inputs)} inputs)")
    kw = {}
    if k is not None:
        kw["k"] = int(k) if k >= 1 and float(k).is_integer() else k
    if refine is not None:
        kw["refine"] = refine
    with rep.progress("find_homography") as bar:
        bar(None, None, f"{len(src)} matches: USAC pre-filter, consensus search, ML fit")
        H, mask, info = fitmatch.find_homography(src, dst, eps=eps, seed=seed, **kw)
    rep.say(f"{int(mask.sum())}/{len(src)} inliers, max residual {info.max_residual:.2f} px, {info.seconds:.2f} s")
    summary = {**source, "n_matches": int(len(src)), "n_inliers": int(mask.sum()), "H": H, "info": info.as_dict()}
    if H_true is not None:
        from fitmatch.features import load_gray
        from fitmatch.geometry.homography import apply_homography

        h, w = load_gray(img_a).shape
        grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 15), np.linspace(0, h - 1, 15)), -1).reshape(-1, 2)
        summary["grid_error_px"] = float(np.linalg.norm(apply_homography(H, grid) - apply_homography(H_true, grid),
                                                        axis=1).max())
        rep.say(f"max error to the ground-truth H over image 1: {summary['grid_error_px']:.2f} px")
    if indices:
        summary["inliers"] = np.flatnonzero(mask)
    if plot:
        from fitmatch.plotting.homography import plot_homography

        plot_homography(plot, src, dst, mask, H, img_a, img_b,
                        title=f"{int(mask.sum())}/{len(src)} inliers, eps {eps:g} px, "
                              f"max residual {info.max_residual:.2f} px")
        rep.say(f"wrote {plot}")
        summary["plot"] = str(plot)
    emit(document("homography", source, {"eps": eps, **info.params, "seed": seed}, info, **summary), out, quiet)
