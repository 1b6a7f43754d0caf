"""The task registry: method name -> ``fn(dataset, params, seed) -> dict of metrics``.

Every task function takes the dataset spec (a dict with ``name`` and the data set's own
arguments), the parameter dict and the integer seed, and returns a flat dict of metrics
(numbers or short strings). It must be deterministic given its arguments, import the
algorithm it runs *inside* the function (so that the runner, and the tasks of algorithms
that exist, work on a checkout where some algorithm is still missing), and read its data
through :mod:`fitmatch.bench.data` (the worker loads a data set from ``FITMATCH_DATA`` once
and caches it; no data travel with a task).

Metric names shared with the report (:mod:`fitmatch.bench.report`):

* two-view matching (fit-&-match Tables 1-2): ``gq``, ``tp``, ``fp``, ``tpr``, ``fpr``,
  ``n_matches``, ``n_inliers``; multi-model scenes add ``gq_2`` ... (GQ of ground-truth model 2 ...,
  the papers' "#2" columns) and ``tp_k`` / ``p_k`` / ``found_k`` per model k;
* K-slack (K-slack Table 2, Figs. 5 and 8): ``n_lp`` (LPs solved), ``n_removed``,
  ``n_removed_points``, ``rms``, ``kslack_cpu_s`` / ``kslack_s`` (CPU / wall seconds of the
  K-slack run itself; the runner
  adds ``wall_s``/``cpu_s`` of the whole task, data loading included, to every task).

Registered now
--------------
``debug.sleep``, ``debug.fail``
    Runner diagnostics (sleep / raise), used by the runner's tests and overhead benchmark.
``kslack.line``, ``kslack.homography``, ``kslack.sfm``
    :func:`fitmatch.kslack` on ``synthetic_line`` (:class:`fitmatch.LineFit`), on the two-view
    sets (:class:`fitmatch.Homography`) and on the SfM sets (:class:`fitmatch.KnownRotationSfM`):
    LPs, removed data, RMS, time, ground-truth scores.
``homography.ransac``
    Plain RANSAC + DLT homography (:mod:`fitmatch.bench.baselines`) on ``synthetic_homography``,
    ``graf`` (SIFT + ratio matching) or ``cmp`` (the pairs' tentative matches), scored against
    ground truth. Runs on ``main`` (needs only geometry + features).

``pearl.homography``, ``efm.homography``
    The fit-&-match tables' EF and EFM (``fitmatch.efm`` variants ``ef`` and ``efm2``) on
    Graffiti, Merton College I (two facades), AdelaideRMF or synthetic pairs, scored against the
    section-4 ground truth, one model per region (``fitmatch.evaluation.multi_model``).

Pending tasks
-------------
A task registered with ``needs=("efm",)`` is *pending* while ``fitmatch.efm`` does not exist
in the checkout: the runner accepts grids naming it but does not run its tasks, and the report
marks the rows "pending".

Examples
--------
>>> from fitmatch.bench.tasks import get_task, run_task
>>> sorted(name for name in available() if name.startswith("debug"))
['debug.fail', 'debug.sleep']
>>> run_task({"method": "debug.sleep", "dataset": {"name": "none"},
...           "params": {"seconds": 0}, "seed": 3})["metrics"]["seed"]
3
"""

from __future__ import annotations

import os
import platform
import time
import traceback
from dataclasses import dataclass
from typing import Callable

from fitmatch.errors import InputError


@dataclass(frozen=True)
class TaskInfo:
    """A registered task. ``needs``: the ``fitmatch`` attributes the task imports; while one
    of them does not exist in the installed fitmatch the task is *pending*: grids naming
    it are accepted, its tasks are not run, and the report says why."""

    name: str
    fn: Callable
    description: str
    needs: tuple = ()

    def missing(self) -> list[str]:
        """The ``needs`` not importable in this checkout (empty: the task can run)."""
        import importlib.util

        import fitmatch

        out = []
        for attr in self.needs:
            module = fitmatch._EXPORTS.get(attr)
            try:
                if module is None or importlib.util.find_spec(module) is None:
                    out.append(attr)
            except ModuleNotFoundError:
                out.append(attr)
        return out


_REGISTRY: dict[str, TaskInfo] = {}


def register(name: str, description: str = "", needs: tuple = ()):
    """Decorator: register ``fn(dataset, params, seed) -> dict`` under ``name``.

    ``needs`` names the public ``fitmatch`` attributes (e.g. ``("efm",)``) the task imports;
    see :meth:`TaskInfo.missing`."""
    def deco(fn):
        _REGISTRY[name] = TaskInfo(name, fn, description or (fn.__doc__ or "").strip().split("\n")[0],
                                   tuple(needs))
        return fn
    return deco


def available() -> dict[str, TaskInfo]:
    """All registered tasks, by name."""
    return dict(_REGISTRY)


def get_task(name: str) -> TaskInfo:
    """The registered task ``name``; InputError listing the known names otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InputError(f"method {name!r} is not a registered task; known: {sorted(_REGISTRY)}") from None


def run_task(spec: dict, data_root: str | None = None) -> dict:
    """Run one task spec (``method``, ``dataset``, ``params``, ``seed``) and return its record.

    Never raises for a failing task: the record has ``status`` ``"ok"`` or ``"error"``
    (with ``error`` = ``"Type: message"`` and ``traceback``), ``metrics``, ``wall_s`` and
    ``cpu_s`` (CPU time of the worker process during the task), ``host`` and ``pid``.
    This is the function the executor ships to the workers.
    """
    from fitmatch.datasets import ENV_VAR

    previous = os.environ.get(ENV_VAR)
    if data_root:
        os.environ[ENV_VAR] = str(data_root)
    try:
        return _run_task(spec)
    finally:
        if data_root:
            if previous is None:
                os.environ.pop(ENV_VAR, None)
            else:
                os.environ[ENV_VAR] = previous


def _run_task(spec: dict) -> dict:
    rec = {"status": "ok", "error": "", "traceback": "", "metrics": {},
           "host": platform.node(), "pid": os.getpid()}
    w0, c0 = time.perf_counter(), time.process_time()
    rec["started"] = time.time()
    try:
        info = get_task(spec["method"])
        metrics = info.fn(dict(spec["dataset"]), dict(spec["params"]), int(spec["seed"]))
        if not isinstance(metrics, dict):
            raise TypeError(f"task {spec['method']!r} returned {type(metrics).__name__}, not a dict")
        rec["metrics"] = _plain(metrics)
    except Exception as exc:  # a failing task is data, not a crash of the grid
        rec["status"] = "error"
        rec["error"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=20)
    rec["wall_s"] = time.perf_counter() - w0
    rec["cpu_s"] = time.process_time() - c0
    return rec


def _plain(metrics: dict) -> dict:
    import numpy as np

    out = {}
    for k, v in metrics.items():
        if isinstance(v, np.generic):
            v = v.item()
        if not isinstance(v, (int, float, str, bool)) and v is not None:
            raise TypeError(f"metric {k!r} must be a number or string, got {type(v).__name__}")
        out[str(k)] = v
    return out


def _only(params: dict, allowed: set, method: str) -> None:
    extra = set(params) - allowed
    if extra:
        raise InputError(f"{method}: unknown params {sorted(extra)}; allowed {sorted(allowed)}")


# --------------------------------------------------------------------------------------
# runner diagnostics


@register("debug.sleep")
def _debug_sleep(dataset: dict, params: dict, seed: int) -> dict:
    """Sleep ``params['seconds']`` (default 0) and report the seed and the worker pid.

    With ``params['mark_dir']`` it first creates the file ``<mark_dir>/<seed>-<pid>`` (tests use
    it to see which process started which task)."""
    _only(params, {"seconds", "mark_dir"}, "debug.sleep")
    seconds = float(params.get("seconds", 0.0))
    if params.get("mark_dir"):
        from pathlib import Path

        (Path(params["mark_dir"]) / f"{seed}-{os.getpid()}").touch()
    if seconds > 0:
        time.sleep(seconds)
    return {"seed": seed, "slept_s": seconds, "worker_pid": os.getpid()}


@register("debug.fail")
def _debug_fail(dataset: dict, params: dict, seed: int) -> dict:
    """Always raise RuntimeError (to test that failures are recorded)."""
    raise RuntimeError(f"debug.fail: deliberate failure (seed {seed})")


# --------------------------------------------------------------------------------------
# homography baselines (work on main)


@register("homography.ransac")
def _homography_ransac(dataset: dict, params: dict, seed: int) -> dict:
    """RANSAC + DLT homography on tentative matches, scored against ground truth.

    params: ``threshold`` (symmetric transfer error inlier bound, px, default 2), ``iterations``
    (default 1000), ``ratio`` (SBR for ``graf``; default 0.8).
    """
    import numpy as np

    from fitmatch.bench import baselines, data, metrics

    _only(params, {"threshold", "iterations", "ratio"}, "homography.ransac")
    threshold = float(params.get("threshold", 2.0))
    iterations = int(params.get("iterations", 1000))
    rng = np.random.default_rng(seed)
    pair = data.matches_for(dataset, ratio=float(params.get("ratio", 0.8)), seed=seed)
    H, inliers = baselines.ransac_homography(pair.src, pair.dst, threshold, iterations, rng)
    out = {"n_matches": int(len(pair.src)), "n_inliers": int(inliers.sum())}
    out.update(metrics.two_view_scores(H, inliers, pair, threshold))
    return out


# --------------------------------------------------------------------------------------
# K-slack (issue 2)


def _k_param(params: dict):
    k = params.get("k", 0.1)
    return k


def _timed_kslack(problem, k):
    """``(result, CPU seconds of this process during the call)``."""
    import fitmatch

    c0 = time.process_time()
    res = fitmatch.kslack(problem, k=k)
    return res, time.process_time() - c0


def _kslack_common(res, n: int, cpu: float) -> dict:
    return {"n_data": n, "kslack_cpu_s": float(cpu), "k": int(res.k), "k_pct": 100.0 * res.k / n, "n_lp": int(res.n_lps),
            "n_removed": int((~res.inliers).sum()), "removed_pct": 100.0 * (~res.inliers).sum() / n,
            "kslack_s": float(res.seconds), "solver_s": float(res.solver_seconds),
            "max_inlier_residual": float(res.max_inlier_residual)}


@register("kslack.line", needs=("kslack", "LineFit"))
def _kslack_line(dataset: dict, params: dict, seed: int) -> dict:
    """K-slack on ``synthetic_line`` (K-slack Figs. 1-3). params: ``k`` (int, fraction of N or
    "all"; default 0.1), ``eps`` (default 0.05, the paper's)."""
    import numpy as np

    import fitmatch
    from fitmatch.bench import data

    _only(params, {"k", "eps"}, "kslack.line")
    d = data.line_data(dataset, seed)
    eps = float(params.get("eps", 0.05))
    res, cpu = _timed_kslack(fitmatch.LineFit(d.x, d.y, eps), _k_param(params))
    out = _kslack_common(res, len(d.x), cpu)
    kept = res.inliers
    resid = np.abs(d.x * res.model[0] + res.model[1] - d.y)
    out.update({"outliers_removed": int((~kept & ~d.truth).sum()), "inliers_removed": int((~kept & d.truth).sum()),
                "outliers_kept": int((kept & ~d.truth).sum()), "rms": float(np.sqrt(np.mean(resid[kept] ** 2))),
                "slope_error": float(abs(res.model[0] - 0.5)), "intercept_error": float(abs(res.model[1] - 0.2))})
    return out


@register("kslack.homography", needs=("kslack", "Homography"))
def _kslack_homography(dataset: dict, params: dict, seed: int) -> dict:
    """K-slack homography (residual (13), cheirality) on a two-view data set (K-slack Figs. 5-6).

    params: ``k`` (default 0.1), ``eps`` (px, default 2, the paper's), ``ratio`` (SBR of the
    SIFT matching for graf/keble, default 0.8). ``rms``: RMS one-way transfer error of the
    kept matches under the returned H; ``tp``/``fp``/``gq`` where ground truth exists.
    """
    import numpy as np

    import fitmatch
    from fitmatch.bench import data, metrics
    from fitmatch.geometry.homography import transfer_error

    _only(params, {"k", "eps", "ratio"}, "kslack.homography")
    pair = data.matches_for(dataset, ratio=float(params.get("ratio", 0.8)), seed=seed)
    eps = float(params.get("eps", 2.0))
    res, cpu = _timed_kslack(fitmatch.Homography(pair.src, pair.dst, eps), _k_param(params))
    out = _kslack_common(res, len(pair.src), cpu)
    H = np.asarray(res.model)
    out["rms"] = float(np.sqrt(np.mean(transfer_error(H, pair.src[res.inliers], pair.dst[res.inliers]) ** 2)))
    out.update(metrics.two_view_scores(H, res.inliers, pair, 2 * eps))
    return out


@register("kslack.sfm", needs=("kslack", "KnownRotationSfM"))
def _kslack_sfm(dataset: dict, params: dict, seed: int) -> dict:
    """K-slack on known-rotation SfM (K-slack Table 2, Figs. 7-8), issue 4's problem and data.

    dataset: a :data:`fitmatch.datasets.sfm.LOADERS` name (``dino``, ``lund_door``, ``alcatraz``,
    ``model_house``, ``merton1``) or ``synthetic_sfm`` (``n_cameras``, ``n_points``,
    ``outlier_fraction``, ``noise``); optional ``perturb`` (fraction of observations moved by up
    to ``perturb_px`` px, default 5, drawn from the task seed: the paper's Dino / Church2).
    params: ``k`` (default 0.1), ``eps`` (px, default 2), ``d1``, ``d2`` (depth range, default
    0.1, 100). Metrics: ``n_lp``, ``n_removed`` (observations), ``n_removed_points`` (3-D points
    left without observations), ``rms`` (Euclidean reprojection error of the kept observations,
    px), ``kslack_cpu_s``; on perturbed / synthetic data ``perturbed_removed`` / ``perturbed_kept``.
    """
    import numpy as np

    import fitmatch
    from fitmatch.bench import data

    _only(params, {"k", "eps", "d1", "d2"}, "kslack.sfm")
    scene, planted = data.sfm_data(dataset, seed)
    eps = float(params.get("eps", 2.0))
    prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, eps=eps,
                                     depth=(float(params.get("d1", 0.1)), float(params.get("d2", 100.0))),
                                     n_points=scene.n_points)
    res, cpu = _timed_kslack(prob, _k_param(params))
    out = _kslack_common(res, prob.n_data, cpu)
    kept = res.inliers
    X, T = res.model.points, res.model.translations
    pt, cam = prob.point[kept], prob.camera[kept]
    c = np.einsum("mij,mj->mi", prob.R[cam], X[pt]) + T[cam]
    h = np.einsum("mij,mj->mi", prob.K[cam], c)
    err = np.linalg.norm(h[:, :2] / h[:, 2:3] - prob.obs[kept, 2:4], axis=1)
    out.update({"n_obs": int(prob.n_data), "n_points": int(scene.n_points), "n_cameras": int(prob.n_cameras),
                "n_removed_points": int(len(prob.removed_points(kept))),
                "rms": float(np.sqrt(np.mean(err ** 2))) if len(err) else float("nan")})
    if planted is not None:
        out.update({"perturbed": int(planted.sum()), "perturbed_removed": int((planted & ~kept).sum()),
                    "perturbed_kept": int((planted & kept).sum())})
    return out


# --------------------------------------------------------------------------------------
# joint fitting & matching (issues 6 and 8): EFM and the paper's EF (PEARL on SIFT matches)


def _fm_scores(models, matches, pair) -> dict:
    from fitmatch.evaluation.multi_model import match_scores

    out = match_scores(models, matches, pair.gt, pair.f1.xy, pair.f2.xy).metrics()
    out.update({"n_models": len(models), "n_gt_models": len(pair.gt.models), "n_matched": int(len(matches)),
                "n_left": len(pair.f1), "n_right": len(pair.f2)})
    return out


def _fm_run(dataset: dict, params: dict, seed: int, variant: str, method: str) -> dict:
    import fitmatch
    from fitmatch.bench import data

    _only(params, {"T", "ratio", "label_cost", "smoothness", "n_proposals", "max_iterations", "max_features",
                   "gt_restarts"}, method)
    T = float(params.get("T", 2.0))
    pair = data.fm_pair(dataset, T, int(params.get("max_features", 0)), int(params.get("gt_restarts", 5)))
    kw = {k: params[k] for k in ("label_cost", "smoothness", "n_proposals", "max_iterations") if k in params}
    res = fitmatch.efm(pair.f1, pair.f2, threshold=T, seed=seed, variant=variant,
                       sbr=float(params.get("ratio", 0.8)), **kw)
    out = _fm_scores(res.models, res.matches, pair)
    out.update({"energy": float(res.energy), "n_iterations": len(res.energy_trace),
                "gt_seconds": float(pair.gt_seconds)})
    out.update({f"t_{k}": float(v) for k, v in res.timings.items() if isinstance(v, (int, float))})
    return out


@register("pearl.homography", needs=("efm", "pearl"))
def _pearl_homography(dataset: dict, params: dict, seed: int) -> dict:
    """The fit-&-match tables' "EF": PEARL on SIFT matches at SBR ``ratio`` (``fitmatch.efm`` with
    ``variant="ef"``), scored against the section-4 ground truth.

    dataset: ``graf`` (``target``), ``merton`` (``a``, ``b``: the views; one ground-truth model
    per facade), ``adelaide`` (``scene``), ``synthetic_planes`` or ``synthetic_pair`` (see
    :func:`fitmatch.bench.data.fm_pair`). params: ``T`` (fitting threshold px, default 2; the
    ground truth is computed at the same T), ``ratio`` (default 0.8), ``label_cost``,
    ``smoothness``, ``n_proposals``, ``max_iterations``, ``max_features`` (SIFT cap, 0 = all),
    ``gt_restarts`` (default 5). Metrics (:meth:`fitmatch.evaluation.multi_model.MatchScores.metrics`):
    ``tp``, ``fp``, ``tpr``, ``fpr``, ``p`` of the whole matching; per ground-truth model k = 1, 2,
    ...: ``gq`` (k = 1) / ``gq_k``, ``tp_k``, ``p_k``, ``found_k`` (``tp_k >= p_k / 2``); ``n_models``,
    ``n_gt_models``, ``energy``, ``gt_seconds``.
    """
    return _fm_run(dataset, params, seed, "ef", "pearl.homography")


@register("efm.homography", needs=("efm",))
def _efm_homography(dataset: dict, params: dict, seed: int) -> dict:
    """EFM (EFM1 then one EFM2 iteration, ``fitmatch.efm`` default ``variant="efm2"``) on a
    two-view pair; data, params and metrics as ``pearl.homography`` (``ratio``: the initial SBR
    matching)."""
    return _fm_run(dataset, params, seed, "efm2", "efm.homography")
