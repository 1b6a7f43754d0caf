"""``fitmatch homography``: robust homography between two images or from a match file."""

from __future__ import annotations

import click

from fitmatch.cli.common import read_matches, write_json


@click.command("homography")
@click.argument("images", nargs=-1, type=click.Path(exists=True, dir_okay=False))
@click.option("--matches", "matches_file", type=click.Path(), default=None,
              help="Text (x1 y1 x2 y2 per row) or .npz match file instead of two images.")
@click.option("--eps", type=float, default=2.0, show_default=True, help="Inlier tolerance (px).")
@click.option("--k", "k", type=float, default=None, help="Run the K-slack stage with this K, a fraction of the "
              "pre-filtered matches (default: no K-slack stage).")
@click.option("--refine", type=click.Choice(["ml", "symmetric", "sigma", "robust-lsq", "lsq", "linf", "linf+lsq", "none"]), default=None,
              help="Final fit on the restored inliers (default: fitmatch's).")
@click.option("--ratio", type=float, default=0.8, show_default=True, help="SIFT ratio test (images only).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None,
              help="PNG with the inlier matches (and the mosaic when images are given).")
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None, help="JSON file (default stdout).")
@click.option("--indices/--no-indices", default=True, show_default=True, help="List inlier indices in the JSON.")
def homography(images, matches_file, eps, k, refine, ratio, seed, plot, out, indices):
    """Estimate H (IMG1 -> IMG2, pixels) robustly: USAC pre-filter, consensus search, ML fit.

    \b
    fitmatch homography IMG1 IMG2 [--plot out.png]
    fitmatch homography --matches FILE [--plot out.png]
    """
    import numpy as np

    import fitmatch
    from fitmatch.errors import InputError

    if matches_file is None and len(images) != 2:
        raise click.UsageError("give two images IMG1 IMG2, or --matches FILE")
    if matches_file is not None and images and len(images) != 2:
        raise click.UsageError("with --matches, images are optional (exactly two, for the plot)")
    img_a = img_b = None
    if images:
        img_a, img_b = images
    if matches_file is not None:
        src, dst = read_matches(matches_file)
        source = {"matches_file": str(matches_file)}
    else:
        from fitmatch.features import sift_matches

        src, dst = sift_matches(img_a, img_b, ratio=ratio)
        source = {"image_1": str(img_a), "image_2": str(img_b), "ratio": ratio}
    kw = {}
    if k is not None:
        kw["k"] = int(k) if k >= 1 and float(k).is_integer() else k
    if refine is not None:
        kw["refine"] = refine
    try:
        H, mask, info = fitmatch.find_homography(src, dst, eps=eps, seed=seed, **kw)
    except InputError as exc:
        raise click.ClickException(str(exc)) from exc
    result = {**source, "n_matches": int(len(src)), "n_inliers": int(mask.sum()), "H": H,
              "info": info.as_dict()}
    if indices:
        result["inliers"] = np.flatnonzero(mask)
    if plot:
        from fitmatch.plotting.homography import plot_homography

        plot_homography(plot, src, dst, mask, H, img_a, img_b,
                        title=f"{int(mask.sum())}/{len(src)} inliers, eps {eps:g} px, "
                              f"max residual {info.max_residual:.2f} px")
        click.echo(f"wrote {plot}", err=True)
        result["plot"] = str(plot)
    write_json(result, out)
