"""Fuzz cases over every public entry point, run by tests/test_fuzz.py in subprocesses.

A case is a call of an entry point with one argument replaced by a probe value (or its data
corrupted). Its outcome is one of

* ``ok``: the call returned and the result passed the entry point's correctness check;
* ``input_error``: ``fitmatch.InputError`` (its message is recorded, to check that it names the
  argument);
* ``bad_result``: the call returned a result that fails the check (a silent wrong result);
* ``raw``: any other exception.

``python tests/_fuzz_cases.py START STOP`` prints one JSON line per case ``START <= i < STOP``.
"""

from __future__ import annotations

import json
import sys
import traceback

import numpy as np

import fitmatch
from fitmatch.features import Features, match_ratio

# ------------------------------------------------------------------ small valid data
_rng = np.random.default_rng(0)
X_LINE = np.linspace(0.0, 1.0, 20)
Y_LINE = 2.0 * X_LINE + 1.0 + 0.002 * (-1.0) ** np.arange(20)
Y_LINE[[3, 11]] += 3.0
SRC = _rng.uniform(0, 200, (30, 2))
H_TRUE = np.array([[1.02, 0.03, 5.0], [-0.02, 0.98, -3.0], [1e-4, -5e-5, 1.0]])


def _apply(H, p):
    q = np.c_[p, np.ones(len(p))] @ H.T
    return q[:, :2] / q[:, 2:]


DST = _apply(H_TRUE, SRC) + _rng.uniform(-0.3, 0.3, (30, 2))
DST[:5] += 40.0


def _tri():
    P0 = np.c_[np.eye(3), [0.0, 0.0, 5.0]]
    P1 = np.c_[np.eye(3), [-1.0, 0.0, 5.0]]
    P2 = np.c_[np.eye(3), [0.0, -1.0, 5.0]]
    Ps = np.stack([P0, P1, P2])
    X = np.array([0.2, 0.1, 1.0])
    obs = []
    for c, P in enumerate(Ps):
        h = P @ np.r_[X, 1.0]
        obs.append([c, h[0] / h[2], h[1] / h[2]])
    obs.append([1, 0.9, 0.9])  # an outlier
    return np.array(obs), Ps


TRI_OBS, TRI_P = _tri()


def _sfm():
    from fitmatch.datasets.sfm import synthetic_scene

    scene, _ = synthetic_scene(3, 12, outlier_fraction=0.1, seed=0)
    return scene


SFM = _sfm()


def _images():
    from fitmatch.datasets.synthetic import textured_plane_pair

    a, b, _ = textured_plane_pair(seed=0, shape=(64, 80))
    return a, b


IMG1, IMG2 = _images()


def _features():
    from fitmatch.datasets.synthetic import synthetic_pair

    f1, f2, _, _ = synthetic_pair(n=30, seed=0, n_outliers_left=5, n_outliers_right=5, occluded=2)
    return f1, f2


F1, F2 = _features()

# ------------------------------------------------------------------ result checks
def _check_kslack(res, problem):
    assert res.inliers.dtype == bool and res.inliers.shape == (problem.n_data,)
    r = problem.vector_residuals(res.w)
    assert np.all(r[res.inliers] <= problem.eps * (1 + 1e-4))


def _check_H(H):
    H = np.asarray(H)
    assert H.shape == (3, 3) and np.all(np.isfinite(H))


def _check_find_homography(out, src=SRC, dst=DST, eps=2.0):
    H, mask, info = out
    _check_H(H)
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if mask.any():
        res = np.abs(_apply(H, src[mask]) - dst[mask]).max(axis=1)
        assert res.max() <= info.params["eps"] * (1 + 1e-6)


def _check_features(f, shape=None):
    assert isinstance(f, Features)
    assert f.xy.shape[1] == 2 and np.all(np.isfinite(f.xy))
    if len(f) and shape is not None:
        assert f.xy.min() >= -1 and f.xy[:, 0].max() <= shape[1] + 1 and f.xy[:, 1].max() <= shape[0] + 1
    if len(f):
        assert np.allclose(np.linalg.norm(f.descriptors, axis=1), 1, atol=1e-4)


def _check_pearl(res, n):
    assert res.labels.shape == (n,) and res.labels.min() >= -1 and res.labels.max() < len(res.models)
    assert np.isfinite(res.energy)
    for H in res.models:
        _check_H(H)


def _check_efm(res):
    m = res.matches
    assert m.ndim == 2 and m.shape[1] == 2
    if len(m):
        assert m[:, 0].max() < len(F1) and m[:, 1].max() < len(F2) and m.min() >= 0
    assert np.isfinite(res.energy)


def _check_vp(vp):
    for H in vp.models:
        _check_H(H)


# ------------------------------------------------------------------ entry points
FAST_EFM = dict(n_proposals=10, max_iterations=1, polish_proposals=0, restarts=1, variant="efm1",
                label_cost=20.0)


def _kslack_line(**kw):
    p = fitmatch.LineFit(X_LINE, Y_LINE, 0.01)
    _check_kslack(fitmatch.kslack(p, **kw), p)


def _kslack_homography(**kw):
    p = fitmatch.Homography(SRC, DST, 2.0)
    _check_kslack(fitmatch.kslack(p, **kw), p)


def _linefit(x=X_LINE, y=Y_LINE, eps=0.01):
    p = fitmatch.LineFit(x, y, eps)
    _check_kslack(fitmatch.kslack(p, k=0.2), p)


def _homography(src=SRC, dst=DST, eps=2.0, **kw):
    p = fitmatch.Homography(src, dst, eps, **kw)
    _check_kslack(fitmatch.kslack(p, k=0.2), p)


def _triangulation(obs=TRI_OBS, cameras=TRI_P, eps=1e-3, **kw):
    p = fitmatch.Triangulation(obs, cameras, eps, **kw)
    _check_kslack(fitmatch.kslack(p, k=1), p)


def _sfm_problem(obs=None, K=None, R=None, eps=1.0, **kw):
    p = fitmatch.KnownRotationSfM(SFM.obs if obs is None else obs, SFM.K if K is None else K,
                                  SFM.R if R is None else R, eps, **kw)
    _check_kslack(fitmatch.kslack(p, k=0.1), p)


def _find_homography(src=SRC, dst=DST, eps=2.0, **kw):
    _check_find_homography(fitmatch.find_homography(src, dst, eps, **kw), src, dst, eps)


def _detect(image=IMG1, **kw):
    shape = np.asarray(image).shape if not isinstance(image, str) else None
    _check_features(fitmatch.detect(image, **kw), shape)


def _detect_affine(image=IMG1, **kw):
    shape = np.asarray(image).shape if not isinstance(image, str) else None
    _check_features(fitmatch.detect_affine(image, **kw), shape)


def _view_proposals(image1=IMG1, image2=IMG2, **kw):
    _check_vp(fitmatch.view_proposals(image1, image2, **kw))


def _pearl(src=SRC, dst=DST, **kw):
    base = dict(threshold=4.0, label_cost=20.0, n_proposals=20, max_iterations=2)
    base.update(kw)
    _check_pearl(fitmatch.pearl(src, dst, **base), len(np.asarray(src)))


def _efm(f1=F1, f2=F2, **kw):
    base = dict(FAST_EFM)
    base.update(kw)
    base.setdefault("threshold", 2.0)
    _check_efm(fitmatch.efm(f1, f2, **base))


def _features(xy=None, descriptors=None, image_shape=(10, 10)):
    f = Features(F1.xy if xy is None else xy, F1.descriptors if descriptors is None else descriptors, image_shape)
    _check_features(f)
    m = match_ratio(f, F1)
    assert m.ndim == 2 and (len(m) == 0 or m[:, 0].max() < len(f))


def _match_ratio(**kw):
    m = match_ratio(F1, F2, **kw)
    assert m.ndim == 2 and m.shape[1] == 2 and (len(m) == 0 or (m[:, 0].max() < len(F1) and m[:, 1].max() < len(F2)))


def _efm_images(image1=IMG1, image2=IMG2, **kw):
    base = dict(FAST_EFM, max_features=300, view_features=200)
    base.update(kw)
    out = fitmatch.efm_images(image1, image2, **base)
    _check_efm(out.result)
    assert out.policy in ("plain", "views", "view model", "none")


def _kslack_sfm(**kw):
    from fitmatch.algorithms.sfm import kslack_sfm

    p = fitmatch.KnownRotationSfM(SFM.obs, SFM.K, SFM.R, 1.0)
    base = dict(k=0.1, backend="highs-simplex")
    base.update(kw)
    run = kslack_sfm(p, **base)
    _check_kslack(run.result, p)
    assert run.inliers.shape == (p.n_data,) and np.all(p.residuals(run.model)[run.inliers] <= 1.0 + 1e-6) \
        or base.get("refine")   # refinement leaves the eps bound (documented)


def _cli_files():
    """Small valid inputs for every CLI command, in a temporary folder."""
    import tempfile

    import cv2

    d = tempfile.mkdtemp(prefix="fitmatch_fuzz_")
    np.savetxt(f"{d}/m.txt", np.c_[SRC, DST])
    np.savetxt(f"{d}/line.txt", np.c_[X_LINE, Y_LINE])
    np.savez(f"{d}/scene.npz", obs=SFM.obs, K=SFM.K, R=SFM.R)
    cv2.imwrite(f"{d}/a.png", IMG1)
    cv2.imwrite(f"{d}/b.png", IMG2)
    with open(f"{d}/file", "w") as fh:
        fh.write("a regular file\n")
    return d


CLI_DIR = _cli_files()


def _cli(args):
    """One CLI call in-process: exit 0 is a result, exit 2 with exactly one ``Error:`` line on
    stderr is the CLI's InputError (its message is that line); anything else is raw."""
    from click.testing import CliRunner

    from fitmatch.cli import main

    r = CliRunner().invoke(main, [a.replace("{d}", CLI_DIR) for a in args])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    if r.exit_code == 0:
        return
    if r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("Error: ") and "Traceback" not in r.output:
        raise fitmatch.InputError(lines[0])
    raise RuntimeError(f"exit {r.exit_code}: {r.output[-300:]!r} {r.exception!r}")


#: every leaf command of the CLI, with arguments that make a valid call of it
CLI_VALID = {
    "kslack line": ["kslack", "line", "{d}/line.txt", "--eps", "0.01", "--quiet"],
    "kslack homography": ["kslack", "homography", "{d}/m.txt", "--eps", "2", "--quiet"],
    "kslack sfm": ["kslack", "sfm", "{d}/scene.npz", "--eps", "1", "--backend", "highs-simplex", "--quiet"],
    "homography": ["homography", "{d}/m.txt", "--quiet"],
    "fit homographies": ["fit", "homographies", "{d}/m.txt", "--proposals", "20", "--quiet"],
    "fit fundamentals": ["fit", "fundamentals", "{d}/m.txt", "--proposals", "20", "--quiet"],
    "match": ["match", "{d}/a.png", "{d}/b.png", "--proposals", "10", "--max-features", "200", "--quiet"],
    "schema": ["schema", "--quiet"],
    "report": ["report", "{d}/nonexistent-results"],
    "demo": ["demo", "--out", "{d}/file/sub"],
    "bench": ["bench", "{d}/nonexistent-grid.toml"],
}
#: the commands whose valid call is too slow for the fuzz, or needs the data sets: only bad input
CLI_REFUSE_ONLY = {"report", "demo", "bench"}


def _cli_cases():
    """(label, args, expect) per leaf command: an unknown option, a bad value of each of its
    numeric options, an output path under a regular file, and (unless listed in CLI_REFUSE_ONLY)
    the valid call."""
    bad_values = {"--eps": ["-1", "nan", "x"], "--seed": ["-1", "1.5"], "--k": ["0", "150%", "x"],
                  "--threshold": ["-2", "inf"], "--proposals": ["-5", "x"], "--max-features": ["-1"],
                  "--label-cost": ["-3"], "--smoothness": ["-1"], "--depth": ["5", "1"]}
    cases = []
    for name, args in CLI_VALID.items():
        cases.append((f"cli {name} --bogus", args + ["--bogus"], "refuse:--bogus"))
        if name in CLI_REFUSE_ONLY:
            cases.append((f"cli {name}", args, "refuse:Error"))
            continue
        cases.append((f"cli {name}", args, "accept"))
        cases.append((f"cli {name} --out under a file", args + ["--out", "{d}/file/o.json"], "refuse:is a file"))
        for opt, vals in bad_values.items():
            if opt in args or name in ("homography", "kslack sfm") and opt in ("--seed", "--k"):
                for v in vals:
                    if opt in args:
                        i = args.index(opt)
                        a = args[:i + 1] + [v] + args[i + 2:]
                    else:
                        a = args + [opt, v]
                    if opt == "--depth":
                        a = args + ["--depth", "5", "1"]
                    cases.append((f"cli {name} {opt} {v}", a, f"refuse:{opt.lstrip('-')}"))
    return cases


# ------------------------------------------------------------------ probe values per kind of parameter
BAD_COMMON = [None, "x", [1], {}, 1 + 2j, object()]
KINDS = {
    # kind: (values that must be refused, values that must be accepted)
    "int>=1": ([0, -1, 1.5, True, float("nan"), "3", None], [1, np.int32(2)]),
    "int>=0": ([-1, 1.5, True, "3", None, float("inf")], [0, np.int64(2)]),
    "real>0": ([0, -1.0, float("nan"), float("inf"), "1", None, True, 1 + 0j], [np.float32(0.5), 3]),
    "real>=0": ([-1.0, float("nan"), float("inf"), "1", None, True], [0, np.float32(0.5)]),
    "fraction0": ([-0.1, 1.5, float("nan"), "0.8", None, True], [0, np.float32(0.8), 1]),
    "tol": ([0, -1e-9, float("nan"), 3, "1e-7", None, True], [1e-9, np.float32(1e-6)]),
    "rtol": ([-1e-9, 1.0, float("nan"), "0", None, True], [0, np.float32(1e-3), 0.5]),
    "fraction": ([0, -0.1, 1.5, float("nan"), "0.8", None, True], [np.float32(0.8), 1, 0.5]),
    "seed": ([1.5, None, -1, "a", True, float("nan"), 2 ** 64], [0, np.int64(7), 2 ** 40]),
    "bool": (["yes", 1, None, 0.0], [True, np.bool_(False)]),
    "callable": ([5, "f"], [None, lambda *a: None]),
    "dict": ([5, "x", [1]], [None]),
}

# (entry, parameter, kind, extra fixed kwargs)
PARAMS = [
    (_kslack_line, "k", "fraction", {}),
    (_kslack_line, "tol", "tol", {}),
    (_kslack_line, "tie_rtol", "rtol", {}),
    (_kslack_line, "threads", "int>=1", {"backend": "clarabel"}),
    (_kslack_line, "seed", "seed", {}),
    (_kslack_line, "max_rounds", "int>=1", {}),
    (_kslack_line, "progress", "callable", {}),
    (_kslack_line, "warm", "bool", {}),
    (_kslack_line, "keep_w", "bool", {}),
    (_kslack_line, "early_stop", "bool", {}),
    (_kslack_line, "solver_options", "dict", {}),
    (_kslack_homography, "verify_rtol", "real>=0", {}),
    (_linefit, "eps", "real>0", {}),
    (_homography, "eps", "real>0", {}),
    (_homography, "min_depth", "fraction", {}),
    (_triangulation, "eps", "real>0", {}),
    (_sfm_problem, "eps", "real>0", {}),
    (_sfm_problem, "gauge", "int>=0", {}),
    (_find_homography, "eps", "real>0", {}),
    (_find_homography, "seed", "seed", {}),
    (_find_homography, "prefilter_factor", "real>0", {}),
    (_find_homography, "cauchy_scale", "real>0", {}),
    (_find_homography, "restore_rounds", "int>=1", {}),
    (_find_homography, "fallback_ratio", "fraction0", {}),
    (_detect, "max_features", "int>=0", {}),
    (_detect, "contrast_threshold", "real>=0", {}),
    (_detect_affine, "max_tilt", "real>0", {}),
    (_detect_affine, "rotate_step", "real>0", {}),
    (_detect_affine, "max_features", "int>=0", {}),
    (_view_proposals, "threshold", "real>0", {}),
    (_view_proposals, "sbr", "fraction", {}),
    (_view_proposals, "seed", "seed", {}),
    (_view_proposals, "max_models", "int>=0", {}),
    (_view_proposals, "max_features", "int>=0", {}),
    (_pearl, "threshold", "real>0", {}),
    (_pearl, "label_cost", "real>=0", {}),
    (_pearl, "smoothness", "real>=0", {}),
    (_pearl, "n_proposals", "int>=1", {}),
    (_pearl, "max_iterations", "int>=1", {}),
    (_pearl, "hops", "int>=1", {}),
    (_pearl, "refine_proposals", "int>=0", {}),
    (_pearl, "max_sweeps", "int>=1", {}),
    (_pearl, "tol", "real>=0", {}),
    (_pearl, "local_sampling", "bool", {}),
    (_efm, "threshold", "real>0", {}),
    (_efm, "seed", "seed", {}),
    (_efm, "sbr", "fraction", {}),
    (_efm, "n_proposals", "int>=1", {}),
    (_efm, "tol", "real>=0", {}),
    (_efm, "descriptor_rank", "int>=0", {}),
    (_efm, "ste_refit", "bool", {}),
    (_efm, "progress", "callable", {}),
    (_efm, "pearl_kwargs", "dict", {}),
    (_match_ratio, "ratio", "fraction", {}),
    (_match_ratio, "mutual", "bool", {}),
    (_kslack_line, "working_set", "bool", {}),
    (_pearl, "seed", "seed", {}),
    (_pearl, "n_refresh", "int>=0", {}),
    (_pearl, "refit_nfev", "int>=1", {}),
    (_view_proposals, "fit_threshold", "real>0", {}),
    (_efm, "max_iterations", "int>=1", {}),
    (_efm, "efm2_iterations", "int>=0", {"variant": "efm2"}),
    (_efm, "polish_samples", "int>=1", {}),
    (_efm, "restarts", "int>=1", {}),
    (_kslack_sfm, "restore", "bool", {}),
    (_kslack_sfm, "refine", "bool", {}),
    (_kslack_sfm, "stage_progress", "callable", {}),
    (_kslack_sfm, "k", "fraction", {}),
]

# accepted values that do not fit a parameter's own range (the kind's generic "accept" list)
ACCEPT_SKIP = {("_homography", "min_depth", "1"), ("_detect_affine", "max_tilt", "np.float32(0.5)"),
               ("_detect_affine", "rotate_step", "np.float32(0.5)"), ("_detect_affine", "rotate_step", "3")}
# refused values a parameter takes on purpose (documented): k=1 is an int K, "all" a string, ...
REFUSE_SKIP = {("_kslack_line", "k", "0.0"), ("_kslack_line", "max_rounds", "None")} | {
    ("_pearl", p, "None") for p in ("threshold", "label_cost", "smoothness", "n_proposals", "hops", "refit_nfev")} | {
    ("_efm", "threshold", "None"), ("_pearl", "seed", "None"), ("_view_proposals", "fit_threshold", "None"),
    ("_efm", "restarts", "None"), ("_efm", "tol", "None"),
    ("_efm", "descriptor_rank", "None")}  # None: the documented default (pearl: fresh entropy)


def _data_cases():
    """Corrupted data for every array argument: (entry, kwargs, name the error must contain)."""
    nan_src = SRC.copy()
    nan_src[3, 1] = np.nan
    ro = SRC.copy()
    ro.flags.writeable = False
    img_nan = IMG1.astype(np.float64) / 255
    img_nan[10:20, 10:20] = np.nan
    collinear = np.c_[np.arange(30.0), 2 * np.arange(30.0)]
    cases = []
    for entry, a, b in ((_homography, "src", "dst"), (_find_homography, "src", "dst"), (_pearl, "src", "dst")):
        cases += [
            (entry, {a: nan_src}, a), (entry, {b: np.inf * SRC}, b), (entry, {a: SRC + 0j}, a),
            (entry, {a: SRC[:, :1]}, a), (entry, {a: SRC[:3], b: DST[:3]}, a), (entry, {a: SRC[:10]}, a),
            (entry, {a: [["a", "b"]] * 30}, a), (entry, {a: np.zeros((0, 2)), b: np.zeros((0, 2))}, a),
            (entry, {a: ro}, None), (entry, {a: SRC.astype(np.float32)}, None), (entry, {a: SRC.tolist()}, None),
            (entry, {a: np.asfortranarray(SRC)}, None),
            # far from the origin: fitted (pearl fits homographies in centred coordinates)
            (entry, {a: SRC + 1e6, b: DST + 1e6}, None),
        ]
    cases += [(_homography, {"src": collinear}, "src"), (_find_homography, {"dst": collinear}, "dst")]
    cases += [
        (_linefit, {"x": X_LINE + 0j}, "x"), (_linefit, {"y": Y_LINE[:5]}, "x"), (_linefit, {"x": np.zeros(20)}, "x"),
        (_linefit, {"x": X_LINE + 1e8, "y": Y_LINE + 1e8}, None), (_linefit, {"x": X_LINE * 1e6}, None),
        (_linefit, {"y": np.where(np.arange(20) == 4, np.nan, Y_LINE)}, "y"),
        (_triangulation, {"obs": np.array([[0, 0.1, 0.1], [0, 0.1, 0.1], [0, 0.1, 0.1]])}, "obs"),
        (_triangulation, {"obs": TRI_OBS[:1]}, "obs"), (_triangulation, {"cameras": TRI_P[:, :2]}, "cameras"),
        (_triangulation, {"obs": TRI_OBS + [[9, 0, 0]]}, "obs"),
        (_triangulation, {"obs": np.c_[[1e12] * 4, TRI_OBS]}, "points"),
        (_sfm_problem, {"obs": SFM.obs + [[1e12, 0, 0, 0]]}, "points"),
        (_sfm_problem, {"obs": SFM.obs[:, :3]}, "obs"), (_sfm_problem, {"K": SFM.K[:1]}, "K"),
        (_detect, {"image": IMG1.astype(np.uint16) * 257}, None), (_detect, {"image": IMG1 / 255.0}, None),
        (_detect, {"image": np.dstack([IMG1] * 3)}, None), (_detect, {"image": np.dstack([IMG1] * 4)}, None),
        (_detect, {"image": img_nan}, "image"), (_detect, {"image": IMG1 + 0j}, "image"),
        (_detect, {"image": IMG1 > 100}, "image"), (_detect, {"image": np.zeros((0, 5), np.uint8)}, "image"),
        (_detect, {"image": np.zeros((1, 1), np.uint8)}, None), (_detect, {"image": IMG1.astype(float) * 10}, "image"),
        (_detect, {"image": np.dstack([IMG1] * 2)}, "image"), (_detect, {"image": "/nonexistent.png"}, "image"),
        (_detect, {"image": IMG1[:, :, None, None]}, "image"), (_detect, {"image": -IMG1.astype(np.int32)}, "image"),
        (_detect_affine, {"image": np.zeros((1, 1), np.uint8)}, None),
        (_detect_affine, {"image": np.zeros((3, 300), np.uint8), "max_tilt": 8.0}, None),
        (_detect_affine, {"max_tilt": 1e4}, "max_tilt"), (_detect_affine, {"rotate_step": 1e-2}, "rotate_step"),
        (_view_proposals, {"image1": np.zeros((1, 1), np.uint8), "image2": np.zeros((1, 1), np.uint8)}, None),
        (_view_proposals, {"max_tilt": 1e4}, "max_tilt"), (_view_proposals, {"image2": img_nan}, "image2"),
        (_features, {"xy": F1.xy.tolist(), "descriptors": F1.descriptors.tolist()}, None),
        (_features, {"descriptors": np.ones(len(F1))}, "descriptors"),
        (_features, {"xy": F1.xy[:5]}, "Features"), (_features, {"image_shape": "ab"}, "image_shape"),
        (_features, {"descriptors": F1.descriptors + 1j}, "descriptors"),
        (_efm, {"f1": "not features"}, "f1"), (_efm, {"pearl_kwargs": {"bogus": 1}}, "pearl_kwargs"),
        (_efm, {"pearl_kwargs": {"max_sweeps": 2}}, None),
        (_pearl, {"n_proposals": 10 ** 9}, "n_proposals"), (_pearl, {"model": "bogus"}, "model"),
        (_pearl, {"model": "fundamental", "threshold": 2.0}, None), (_pearl, {"model": 5}, "model"),
        (_kslack_line, {"solver_options": {"bogus_option": 1}}, "solver_options"),
        (_kslack_line, {"solver_options": {"time_limit": 30.0}}, None),
        (_kslack_line, {"solver_options": {"time_limit": "x"}}, "solver_options"),
        (_kslack_line, {"backend": "nope"}, "backend"),
        (_detect_affine, {"rotate_step": 90.0}, None), (_detect_affine, {"rotate_step": np.float32(72.0)}, None), (_kslack_line, {"verify": "maybe"}, "verify"),
        (_find_homography, {"prefilter_method": "zz"}, "prefilter_method"), (_find_homography, {"refine": 1}, "refine"),
        (_find_homography, {"k": 0.2}, None), (_find_homography, {"k": -1}, "k"),
        # kslack's cone side and problem options
        (_kslack_line, {"cost": "squared"}, None), (_kslack_line, {"cost": "cubic"}, "cost"),
        (_kslack_line, {"cost": "squared", "eps": -1.0}, "eps"), (_kslack_line, {"eps": 0.1}, "eps"),
        (_kslack_homography, {"cost": "squared"}, "cost"), (_kslack_line, {"working_set": "auto"}, None),
        (_homography, {"norm": "l2"}, None), (_homography, {"norm": "l3"}, "norm"),
        (_triangulation, {"norm": "l2"}, None), (_triangulation, {"depth": (5.0, 1.0)}, "depth"),
        (_triangulation, {"depth": "far"}, "depth"),
        (_sfm_problem, {"norm": "l2"}, None), (_sfm_problem, {"depth": (0.0, 1.0)}, "depth"),
        (_sfm_problem, {"row_scale": "px"}, "row_scale"), (_sfm_problem, {"row_scale": "pixel"}, None),
        (_sfm_problem, {"n_points": 0}, "n_points"), (_sfm_problem, {"n_points": SFM.n_points + 3}, None),
        (_sfm_problem, {"gauge": 99}, "gauge"),
        (_sfm_problem, {"obs": np.c_[SFM.obs[:, :2], SFM.obs[:, 2:] + 1e8],
                        "K": np.concatenate([SFM.K[:, :, :2], SFM.K[:, :, 2:] + [[[1e8], [1e8], [0]]]], axis=2)}, None),
        # the all-tied K-slack round: 3 exact observations and 1 gross error, K = 1
        (_triangulation, {"obs": np.r_[TRI_OBS[:3], [[2, 0.5, 0.2]]], "cameras": TRI_P}, None),
        (_view_proposals, {"min_inliers": 2}, "min_inliers"), (_view_proposals, {"max_tilt": 1.0}, None),
        (_pearl, {"cap_factor": 0.5}, "cap_factor"), (_pearl, {"initial_models": [np.eye(3)], "n_proposals": 0}, None),
        (_pearl, {"initial_models": [np.zeros((3, 3))], "n_proposals": 0}, "initial_models"),
        (_pearl, {"neighbors": np.array([[0, 99]])}, "neighbors"),
        (_efm, {"label_cost": "bogus-rule"}, "label_cost"), (_efm, {"variant": "efm9"}, "variant"),
        (_efm, {"restarts": 101}, "restarts"), (_efm, {"max_iterations": 1001}, "max_iterations"),
        (_efm_images, {}, None), (_efm_images, {"views": "sometimes"}, "views"),
        (_efm_images, {"threshold": -1.0}, "threshold"), (_efm_images, {"seed": 1.5}, "seed"),
        (_efm_images, {"max_features": -1}, "max_features"), (_efm_images, {"view_features": "x"}, "view_features"),
        (_efm_images, {"max_tilt": 1e4}, "max_tilt"), (_efm_images, {"fallback_tilt": 0.5}, "fallback_tilt"),
        (_efm_images, {"min_inliers": 2}, "min_inliers"), (_efm_images, {"bogus": 1}, "bogus"),
        (_efm_images, {"proposals": [np.eye(3)]}, "proposals"), (_efm_images, {"image1": "/nonexistent.png"}, "image"),
        (_kslack_sfm, {}, None), (_kslack_sfm, {"restore": True, "refine": True}, None),
        (_kslack_sfm, {"bogus": 1}, "bogus"), (_kslack_sfm, {"backend": "nope"}, "backend"),
    ]
    return cases


def all_cases():
    """Every case: (label, entry, kwargs, expect) with expect "accept", "refuse:<name>" or "either:<name>"."""
    out = []
    for entry, param, kind, fixed in PARAMS:
        refuse, accept = KINDS[kind]
        for v in refuse + ([] if kind in ("bool", "callable", "dict") else BAD_COMMON):
            if (entry.__name__, param, repr(v)) in REFUSE_SKIP:
                continue
            out.append((f"{entry.__name__}({param}={v!r})", entry, {**fixed, param: v}, f"refuse:{param}"))
        for v in accept:
            if (entry.__name__, param, repr(v)) in ACCEPT_SKIP:
                continue
            out.append((f"{entry.__name__}({param}={v!r})", entry, {**fixed, param: v}, "accept"))
    for entry, kwargs, name in _data_cases():
        label = f"{entry.__name__}({', '.join(f'{k}=<{type(v).__name__}>' for k, v in kwargs.items())})"
        out.append((label, entry, kwargs, "accept" if name is None else f"refuse:{name}"))
    for label, args, expect in _cli_cases():
        out.append((label, _cli, {"args": args}, expect))
    return out


#: the fuzz entry of every public callable (``fitmatch.__all__`` and kslack_sfm)
ENTRY_OF = {"kslack": _kslack_line, "LineFit": _linefit, "Homography": _homography, "Triangulation": _triangulation,
            "KnownRotationSfM": _sfm_problem, "find_homography": _find_homography, "detect": _detect,
            "detect_affine": _detect_affine, "view_proposals": _view_proposals, "pearl": _pearl, "efm": _efm,
            "efm_images": _efm_images, "Features": _features, "match_ratio": _match_ratio, "kslack_sfm": _kslack_sfm}


def run(i: int) -> dict:
    label, entry, kwargs, expect = all_cases()[i]
    try:
        entry(**kwargs)
        outcome, msg = "ok", ""
    except fitmatch.InputError as exc:
        outcome, msg = "input_error", str(exc)
    except fitmatch.SolverError as exc:
        outcome, msg = "solver_error", str(exc)
    except AssertionError:
        outcome, msg = "bad_result", traceback.format_exc(limit=3)
    except Exception as exc:  # noqa: BLE001 - a raw exception is what the fuzz looks for
        outcome, msg = "raw", f"{type(exc).__name__}: {exc}"[:400]
    return {"i": i, "label": label, "expect": expect, "outcome": outcome, "msg": msg}


if __name__ == "__main__":
    start, stop = int(sys.argv[1]), int(sys.argv[2])
    for i in range(start, stop):
        print("START", i, flush=True)
        print(json.dumps(run(i)), flush=True)
