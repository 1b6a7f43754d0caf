"""``fitmatch kslack sfm DATASET``: K-slack on known-rotation structure from motion.

DATASET is a loader name (dinosaur, model_house, merton_college_1, lund_door, alcatraz, or the
short names dino, house, merton1) or a ``.npz`` with ``obs`` (M, 4), ``K`` and ``R`` (C, 3, 3).
Progress per LP on stderr, JSON (summary, inlier indices, points, translations) to stdout or
``--out``; ``--plot`` writes a 3-D scatter PNG.
"""

from __future__ import annotations

import sys

import click
import numpy as np

from fitmatch.cli.common import write_json
from fitmatch.cli.kslack import parse_k


def _parse_perturb(text):
    if text is None:
        return None
    try:
        frac, px = text.split(":")
        return float(frac), float(px)
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected FRACTION:PIXELS, e.g. 0.15:5", param_hint="--perturb") from None


@click.command("sfm")
@click.argument("dataset")
@click.option("--eps", type=float, default=2.0, show_default=True, help="pixel tolerance")
@click.option("--k", "k_text", default="10%", show_default=True, help="K: int, fraction, percentage or 'all'")
@click.option("--depth", nargs=2, type=float, default=(0.1, 100.0), show_default=True, help="depth range d1 d2")
@click.option("--perturb", default=None, help="FRACTION:PIXELS of observations to perturb (e.g. 0.15:5)")
@click.option("--seed", type=int, default=0, show_default=True, help="seed of --perturb")
@click.option("--restore", is_flag=True, help="restore inliers after cleaning")
@click.option("--refine/--no-refine", default=True, show_default=True, help="least-squares refinement at the end")
@click.option("--backend", default="clarabel", show_default=True,
              type=click.Choice(["auto", "highs-simplex", "highs-ipm", "clarabel"]))
@click.option("--plot", "plot", default=None, is_flag=False, flag_value="sfm.png",
              help="write a 3-D scatter PNG (default sfm.png)")
@click.option("--out", default=None, help="JSON output file (default stdout)")
@click.option("--quiet", is_flag=True, help="no progress lines")
def sfm(dataset, eps, k_text, depth, perturb, seed, restore, refine, backend, plot, out, quiet):
    """Known-rotation SfM outlier removal on DATASET (loader name or .npz)."""
    from fitmatch.algorithms.sfm import kslack_sfm
    from fitmatch.datasets import sfm as ds
    from fitmatch.errors import FitmatchError
    from fitmatch.problems.sfm import KnownRotationSfM

    k = parse_k(k_text)
    pert = _parse_perturb(perturb)
    try:
        data = ds.load(dataset)
        if pert is not None:
            data, _ = ds.perturb(data, pert[0], pert[1], seed=seed)
        prob = KnownRotationSfM(data.obs, data.K, data.R, eps, tuple(depth))
    except FitmatchError as exc:
        raise click.ClickException(str(exc)) from exc

    def progress(r, alive):
        if not quiet:
            click.echo(f"LP {r.index}: {r.n_data} observations, K={r.k}, objective {r.objective:.4g}, "
                       f"removed {len(r.removed)} ({len(r.dependent)} with their points), "
                       f"{r.seconds:.1f} s [{r.backend}]", err=True)

    if not quiet:
        click.echo(f"{data.name}: {data.n_cameras} cameras, {data.n_points} points, {data.n_obs} observations",
                   err=True)
    try:
        run = kslack_sfm(prob, k=k, restore=restore, refine=refine, backend=backend, progress=progress)
    except FitmatchError as exc:
        raise click.ClickException(str(exc)) from exc
    summary = run.summary()
    if not quiet:
        click.echo(f"done: {summary['lps']} LPs, removed {summary['removed_obs']} observations "
                   f"({summary['removed_points']} points), RMS {summary['rms_lp']:.3f} px"
                   + (f", refined {summary['rms_refined']:.3f} px" if refine else ""), err=True)
    if plot:
        from fitmatch.plotting.sfm import scatter3d

        keep = np.bincount(prob.point[run.inliers], minlength=prob.n_points) >= 2
        scatter3d(run.model.points[keep], plot, title=f"{data.name} K={k_text}")
        click.echo(f"wrote {plot}", err=True)
    write_json({"dataset": data.name, "eps": eps, "k": k_text, "depth": list(depth), "perturb": perturb,
                "seed": seed, "summary": summary, "inliers": np.flatnonzero(run.inliers),
                "rounds": [{"objective": r.objective, "n_data": r.n_data, "removed": len(r.removed),
                            "dependent": len(r.dependent), "seconds": r.seconds, "backend": r.backend}
                           for r in run.result.rounds],
                "translations": run.model.translations, "points": run.model.points}, out)


if __name__ == "__main__":  # pragma: no cover
    sfm(sys.argv[1:])
