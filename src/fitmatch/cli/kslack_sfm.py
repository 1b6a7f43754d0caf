"""``fitmatch kslack sfm DATASET``: K-slack on known-rotation structure from motion.

DATASET is a loader name (dinosaur, model_house, merton_college_1, lund_door, alcatraz, or the
short names dino, house, merton1; ``sfm:NAME`` too) or an ``.npz`` with ``obs`` (M, 4), ``K`` and
``R`` (C, 3, 3). Progress per LP, restoration and refinement on stderr; the JSON document
(summary, inlier indices, points, translations, ``"result"``: the SfMRun) to stdout or
``--out``; ``--plot`` writes a 3-D scatter PNG, ``--export DIR`` a COLMAP text model + PLY.
"""

from __future__ import annotations

import click
import numpy as np

from fitmatch.cli.common import Reporter, check_outputs, document, emit, parse_k, parse_perturb, standard_options

__all__ = ["sfm"]


@click.command("sfm")
@click.argument("dataset")
@click.option("--eps", type=float, default=2.0, show_default=True, help="Pixel tolerance.")
@click.option("--k", "k_text", default="10%", show_default=True, help="K: an int, a fraction, N% or 'all'.")
@click.option("--depth", nargs=2, type=float, default=(0.1, 100.0), show_default=True, help="Depth range d1 d2.")
@click.option("--perturb", default=None, help="FRACTION:PIXELS of observations to perturb (e.g. 0.15:5).")
@click.option("--restore", is_flag=True, help="Restore inliers after cleaning.")
@click.option("--refine/--no-refine", default=True, show_default=True, help="Least-squares refinement at the end.")
@click.option("--backend", default="clarabel", show_default=True,
              type=click.Choice(["auto", "highs-simplex", "highs-ipm", "clarabel"]), help="LP solver.")
@click.option("--export", "export_dir", default=None, metavar="DIR",
              help="Write the reconstruction (inlier observations) as a COLMAP text model + points.ply to DIR.")
@standard_options(seed_help="Seed of --perturb.")
def sfm(dataset, eps, k_text, depth, perturb, restore, refine, backend, export_dir, out, plot, quiet, seed):
    """Known-rotation SfM outlier removal on DATASET (loader name or .npz).

    \b
    fitmatch kslack sfm dinosaur --eps 2 --k 10% --restore --export dino-colmap --out dino.json
    """
    from fitmatch.algorithms.sfm import kslack_sfm
    from fitmatch.datasets import sfm as ds
    from fitmatch.io import check_output_dir, write_colmap
    from fitmatch.problems.sfm import KnownRotationSfM

    check_outputs(out, plot)
    if export_dir is not None:
        check_output_dir(export_dir, "--export")
    k = parse_k(k_text)
    pert = parse_perturb(perturb)
    name = dataset[4:] if dataset.lower().startswith("sfm:") else dataset
    data = ds.load(name)
    if pert is not None:
        data, _ = ds.perturb(data, pert[0], pert[1], seed=seed)
    prob = KnownRotationSfM(data.obs, data.K, data.R, eps, tuple(depth))
    rep = Reporter(quiet)
    rep.say(f"{data.name}: {data.n_cameras} cameras, {data.n_points} points, {data.n_obs} observations")
    with rep.progress("K-slack") as bar:
        def progress(r, alive):
            bar(prob.n_data - int(alive.sum()), prob.n_data,
                f"LP {r.index + 1}: objective {r.objective:.4g}, removed {len(r.removed)} "
                f"({len(r.dependent)} with their points), {int(alive.sum())} left, {r.seconds:.1f} s")

        def stage(name, done, total, msg):
            bar.stage({"restore": "restoration", "refine": "refinement"}.get(name, name), done, total, msg)

        run = kslack_sfm(prob, k=k, restore=restore, refine=refine, backend=backend,
                         progress=None if quiet else progress, stage_progress=None if quiet else stage)
    summary = run.summary()
    rep.say(f"done: {summary['lps']} LPs, removed {summary['removed_obs']} observations "
            f"({summary['removed_points']} points), RMS {summary['rms_lp']:.3f} px"
            + (f", refined {summary['rms_refined']:.3f} px" if refine else ""))
    export = None
    if export_dir is not None:
        export = write_colmap(export_dir, prob.K, prob.R, run.model.translations, run.model.points, prob.obs,
                              run.inliers, image_size=data.image_size)
        rep.say(f"wrote COLMAP model to {export_dir}: {export['n_images']} images, {export['n_points']} points, "
                f"mean reprojection error {export['mean_reprojection_error']:.3f} px")
    if plot:
        from fitmatch.plotting.sfm import camera_centres, scatter3d

        keep = np.bincount(prob.point[run.inliers], minlength=prob.n_points) >= 2
        scatter3d(run.model.points[keep], plot, title=f"{data.name} K={k_text}",
                  cameras=camera_centres(prob.R, run.model.translations), rotations=prob.R)
        rep.say(f"wrote {plot}")
    emit(document("kslack sfm", {"dataset": dataset, "n_cameras": data.n_cameras, "n_points": data.n_points,
                                 "n_obs": data.n_obs},
                  {"eps": eps, "k": k_text, "depth": list(depth), "perturb": perturb, "restore": restore,
                   "refine": refine, "backend": backend, "seed": seed}, run,
                  dataset=data.name, eps=eps, k=k_text, depth=list(depth), perturb=perturb, seed=seed,
                  summary=summary, inliers=np.flatnonzero(run.inliers),
                  rounds=[{"objective": r.objective, "n_data": r.n_data, "removed": len(r.removed),
                           "dependent": len(r.dependent), "seconds": r.seconds, "backend": r.backend}
                          for r in run.result.rounds],
                  translations=run.model.translations, points=run.model.points, export=export), out, quiet)
