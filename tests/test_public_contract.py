"""The public multi-model API as a user checks it: what ``pearl`` / ``efm`` return for both model
classes, every bad argument refused by name, runs reproducible from the seed, the shared result fields,
and ``fitmatch fit fundamentals`` / ``fit homographies`` on every promised input format."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

import fitmatch
from fitmatch import InputError
from fitmatch.cli import main
from fitmatch.datasets.synthetic import planted_motions, planted_planes, synthetic_pair
from fitmatch.evaluation.misclassification import misclassification
from fitmatch.models.fundamental import sampson_distance
from fitmatch.results import from_dict


@pytest.fixture(scope="module")
def motions():
    return planted_motions(seed=5, n_motions=2, per_motion=50, n_outliers=15, noise=0.3)


@pytest.fixture(scope="module")
def planes():
    src, dst, lab, _ = planted_planes(seed=2, n_planes=2, per_plane=40, n_outliers=15)
    return src, dst, lab


F_KW = dict(model="fundamental", threshold=3.0, n_proposals=120)


def test_pearl_fundamental_returns_rank_two_epipolar_models_and_int_labels(motions):
    src, dst, lab, Fs = motions
    res = fitmatch.pearl(src, dst, seed=0, **F_KW)
    assert isinstance(res.models, list) and len(res.models) == 2
    assert res.labels.dtype == np.int64 and res.labels.shape == (len(src),)
    assert res.labels.min() == -1 and set(np.unique(res.labels)) <= set(range(-1, len(res.models)))
    p, q = np.c_[src, np.ones(len(src))], np.c_[dst, np.ones(len(dst))]
    for k, F in enumerate(res.models):
        assert F.shape == (3, 3)
        sv = np.linalg.svd(F, compute_uv=False)
        assert sv[2] <= 1e-10 * sv[0]
        mine = res.labels == k
        # dst^T F src = 0 (not src^T F dst): the algebraic residual of the members is small, that of
        # the transposed matrix is not; the members lie near their model (Sampson, px; the smoothness
        # term may keep a few above T)
        r = np.abs(np.einsum("ni,ij,nj->n", q[mine], F / np.linalg.norm(F), p[mine]))
        rt = np.abs(np.einsum("ni,ji,nj->n", q[mine], F / np.linalg.norm(F), p[mine]))
        assert np.median(r) < 0.1 * np.median(rt)
        d = sampson_distance([F], src[mine], dst[mine])[:, 0]
        assert np.median(d) < 1.0 and np.mean(d <= 3.0) >= 0.95
    assert misclassification(res.labels, lab) <= 0.05


def test_pearl_homography_models_map_src_to_dst(planes):
    src, dst, lab = planes
    res = fitmatch.pearl(src, dst, threshold=6.0, label_cost=60.0, n_proposals=80, seed=0)
    assert len(res.models) == 2 and res.labels.dtype == np.int64
    for k, H in enumerate(res.models):
        mine = res.labels == k
        m = np.c_[src[mine], np.ones(mine.sum())] @ H.T
        assert H[2, 2] == pytest.approx(1.0)
        assert np.median(np.linalg.norm(m[:, :2] / m[:, 2:] - dst[mine], axis=1)) < 2.0


@pytest.mark.parametrize("model", ["homography", "fundamental"])
def test_pearl_same_seed_same_result(model, motions, planes):
    src, dst = (motions[0], motions[1]) if model == "fundamental" else (planes[0], planes[1])
    kw = dict(model=model, n_proposals=60)
    a, b = fitmatch.pearl(src, dst, seed=7, **kw), fitmatch.pearl(src, dst, seed=7, **kw)
    assert np.array_equal(a.labels, b.labels) and a.energy == b.energy
    assert all(np.array_equal(x, y) for x, y in zip(a.models, b.models)) and len(a.models) == len(b.models)
    np.testing.assert_array_equal(a.energy_trace, b.energy_trace)
    c = fitmatch.pearl(src, dst, seed=8, **kw)   # may differ, but is a valid result of the same call
    assert c.labels.shape == a.labels.shape and np.all(np.diff(c.energy_trace.sum(axis=1)) <= 1e-9 * c.energy)


def _bad_calls(src, dst, model):
    n_min = 8 if model == "fundamental" else 4
    nan, inf = src.copy(), dst.copy()
    nan[2, 0], inf[5, 1] = np.nan, np.inf
    return {
        "fewer matches": ((src[:n_min - 1], dst[:n_min - 1]), {}, f"at least {n_min} matches"),
        "NaN": ((nan, dst), {}, "src contains a non-finite"),
        "inf": ((src, inf), {}, "dst contains a non-finite"),
        "three columns": ((np.c_[src, src[:, 0]], dst), {}, r"src must have shape \(any, 2\)"),
        "flat": ((src, dst.ravel()), {}, "dst must have shape"),
        "text": ((src.astype(str), dst), {}, "src must be numeric"),
        "lengths": ((src, dst[:-1]), {}, "src and dst must have the same length"),
        "model name": ((src, dst), {"model": "Fundamental"}, "model must be one of"),
        "model class": ((src, dst), {"model": fitmatch.models.FundamentalModel}, "model must be one of"),
        "threshold": ((src, dst), {"threshold": -1.0}, "threshold"),
        "threshold nan": ((src, dst), {"threshold": float("nan")}, "threshold"),
        "label_cost": ((src, dst), {"label_cost": -1.0}, "label_cost"),
        "smoothness": ((src, dst), {"smoothness": "1"}, "smoothness"),
        "n_proposals": ((src, dst), {"n_proposals": 10.0}, "n_proposals"),
        "seed": ((src, dst), {"seed": 1.5}, "seed"),
        "max_iterations": ((src, dst), {"max_iterations": 0}, "max_iterations"),
        "hops": ((src, dst), {"hops": 0}, "hops"),
        "backend": ((src, dst), {"backend": "boykov"}, "backend"),
        "restarts": ((src, dst), {"restarts": -1}, "restarts"),
        "cap_factor": ((src, dst), {"cap_factor": 0.5}, "cap_factor"),
        "local_sampling": ((src, dst), {"local_sampling": 1}, "local_sampling"),
        "neighbors": ((src, dst), {"neighbors": [[0, len(src)]]}, "neighbors"),
        "one initial model": ((src, dst), {"initial_models": np.eye(3)}, "initial_models must be a list"),
        "initial model shape": ((src, dst), {"initial_models": [np.eye(3)[:2]]}, r"initial_models\[0\]"),
    }


@pytest.mark.parametrize("model", ["homography", "fundamental"])
def test_pearl_bad_input_names_the_argument(model, motions):
    src, dst = motions[0][:30], motions[1][:30]
    for what, (args, kw, needle) in _bad_calls(src, dst, model).items():
        kw = {"model": model, "n_proposals": 5, **kw}
        with pytest.raises(InputError, match=needle):
            fitmatch.pearl(*args, **kw)


def test_result_seconds_field_is_shared_and_saved(motions):
    import fitmatch.algorithms.pearl as P

    src, dst = motions[0], motions[1]
    res = fitmatch.pearl(src, dst, seed=0, **{**F_KW, "n_proposals": 40})
    assert res.seconds >= res.times[-1] > 0
    back = from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.seconds == res.seconds
    old = res.to_dict()
    del old["seconds"]   # a result saved before the field existed still loads
    assert isinstance(from_dict(old), P.PearlResult)
    x = np.linspace(0, 1, 20)
    ks = fitmatch.kslack(fitmatch.LineFit(x, 2 * x, eps=0.01))
    assert ks.seconds > 0
    f1, f2, _, _ = synthetic_pair(n=60, seed=1)
    e = fitmatch.efm(f1, f2, seed=0, variant="efm1", n_proposals=30, restarts=1, polish_proposals=0)
    assert e.seconds >= max(s["seconds"] for s in e.energy_trace) > 0
    assert e.seconds >= sum(e.timings.values()) * 0.999


def test_image_pair_timings_and_the_deprecated_seconds_alias():
    from fitmatch.algorithms.efm.images import ImagePairResult

    r = ImagePairResult(result=None, f1=None, f2=None, policy="none", timings={"detect": 0.5, "total": 1.0})
    with pytest.warns(DeprecationWarning, match="timings"):
        assert r.seconds is r.timings


# ------------------------------------------------------------------ efm: initial matches, F specifics
def test_efm_initial_matches_are_checked_per_model():
    f1, f2, H, gt = synthetic_pair(n=60, seed=1)
    kw = dict(seed=0, variant="efm1", n_proposals=20, restarts=1)
    with pytest.raises(InputError, match="at least 8 are needed for model 'fundamental'"):
        fitmatch.efm(f1, f2, model="fundamental", initial_matches=gt[:7], **kw)
    with pytest.raises(InputError, match="integer feature indices, got dtype bool"):
        fitmatch.efm(f1, f2, initial_matches=np.ones((6, 2), bool), **kw)
    with pytest.raises(InputError, match="integer feature indices"):
        fitmatch.efm(f1, f2, initial_matches=[["a", "b"]] * 5, **kw)
    with pytest.raises(InputError, match="integer feature indices"):
        fitmatch.efm(f1, f2, initial_matches=np.array([[0, 1], [2, None]] * 3, dtype=object), **kw)
    with pytest.raises(InputError, match=f"left feature .of f1., index {gt[2, 0]}"):
        fitmatch.efm(f1, f2, initial_matches=(np.r_[gt[:6, 0], gt[2, 0]], np.r_[gt[:6, 1], 0]), **kw)
    with pytest.raises(InputError, match=r"must be in \[0, 80\) for f1"):
        fitmatch.efm(f1, f2, initial_matches=(gt[:6, 0], np.r_[gt[:5, 1], 80]), **kw)
    # a feature of f2 may appear twice (M is the first PEARL's data; the re-matching is one-to-one)
    twice = gt[:12].copy()
    twice[1, 1] = twice[0, 1]
    res = fitmatch.efm(f1, f2, initial_matches=twice, **kw)
    assert len(np.unique(res.matches[:, 1])) == len(res.matches)


def test_features_from_cv2_dtypes():
    import cv2

    kps = [cv2.KeyPoint(float(3 * i), float(i), 2.0) for i in range(4)]
    d = np.abs(np.random.default_rng(0).normal(size=(4, 128)))
    ref = fitmatch.Features.from_cv2(kps, d.astype(np.float32))
    for dtype in (np.float64, np.float16):
        f = fitmatch.Features.from_cv2(kps, d.astype(dtype))
        assert f.descriptors.dtype == np.float32
        np.testing.assert_allclose(f.descriptors, ref.descriptors, atol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(ref.descriptors, axis=1), 1, atol=1e-6)
    for width in (32, 61, 64):
        with pytest.raises(InputError, match=f"descriptors are binary .uint8, {width} bytes"):
            fitmatch.Features.from_cv2(kps, np.zeros((4, width), np.uint8))
    with pytest.raises(InputError, match="descriptors must be"):
        fitmatch.Features.from_cv2(kps, np.zeros((4, 128), bool))


# ------------------------------------------------------------------ CLI: fit fundamentals / homographies
def _write_formats(d, src, dst, lab):
    one = np.ones((len(src), 1))
    paths = {}
    paths["4 columns"] = d / "m4.txt"
    np.savetxt(paths["4 columns"], np.c_[src, dst], fmt="%.17g")
    paths["commas"] = d / "m.csv"
    np.savetxt(paths["commas"], np.c_[src, dst], fmt="%.17g", delimiter=",", header="x1,y1,x2,y2")
    paths["6 columns"] = d / "m6.txt"
    np.savetxt(paths["6 columns"], np.c_[src, one, dst, one], fmt="%.17g")
    paths["7 columns"] = d / "m7.txt"
    np.savetxt(paths["7 columns"], np.c_[src, one, dst, one, lab], fmt="%.17g")
    paths["npz src/dst"] = d / "m.npz"
    np.savez(paths["npz src/dst"], src=src, dst=dst, labels=lab)
    paths["npz matches"] = d / "mm.npz"
    np.savez(paths["npz matches"], matches=np.c_[src, one, dst, one, lab])
    return paths


@pytest.mark.parametrize("command,model,kw", [
    ("fundamentals", "fundamental", {"threshold": 3.0, "n_proposals": 120}),
    ("homographies", "homography", {"threshold": 6.0, "label_cost": 60.0, "n_proposals": 80}),
])
def test_cli_fit_every_input_format_gives_the_library_result(tmp_path, motions, planes, command, model, kw):
    src, dst, lab = (motions[0], motions[1], motions[2]) if model == "fundamental" else planes
    ref = fitmatch.pearl(src, dst, model=model, seed=0, **kw)
    flag = {"threshold": "--threshold", "label_cost": "--label-cost", "n_proposals": "--proposals"}
    opts = [x for k, v in kw.items() for x in (flag[k], str(v))]
    for what, path in _write_formats(tmp_path, src, dst, lab).items():
        plot = ["--plot", str(tmp_path / "labels.png")] if what == "7 columns" else []
        r = CliRunner().invoke(main, ["fit", command, str(path), *opts, *plot, "--quiet"])
        assert r.exit_code == 0, (what, r.output)
        doc = json.loads(r.stdout)
        assert doc["command"] == f"fit {command}" and doc["model"] == model, what
        assert doc["seconds"] == doc["result"]["seconds"] > 0, what
        np.testing.assert_array_equal(doc["labels"], ref.labels, err_msg=what)
        np.testing.assert_allclose(np.array(doc["models"]), np.array(ref.models), rtol=0, atol=1e-12, err_msg=what)
        assert doc["energy"] == pytest.approx(ref.energy, rel=1e-12)
        assert ("misclassification" in doc) == (what not in ("4 columns", "commas", "6 columns")), what
        if "misclassification" in doc:
            assert doc["misclassification"] == pytest.approx(misclassification(ref.labels, lab))
        res = from_dict(doc["result"])
        assert res.model == model and np.array_equal(res.labels, ref.labels)
    assert (tmp_path / "labels.png").stat().st_size > 10_000


def test_cli_fit_bad_values_are_one_error_line_before_any_work(tmp_path, motions):
    src, dst, lab, _ = motions
    f = tmp_path / "m.txt"
    np.savetxt(f, np.c_[src, dst])
    (tmp_path / "x.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 32)
    (tmp_path / "three.txt").write_text("1 2 3\n4 5 6\n")
    cases = [
        (["--threshold", "-1"], "--threshold must be finite and > 0"),
        (["--threshold", "nan"], "--threshold must be finite"),
        (["--label-cost", "-2"], "--label-cost must be finite and >= 0"),
        (["--smoothness", "-0.1"], "--smoothness"),
        (["--proposals", "0"], "--proposals must be an integer >= 1"),
        (["--proposals", "many"], "'many' is not a valid integer"),
        (["--seed", "-1"], "--seed"),
    ]
    for command in ("fundamentals", "homographies"):
        for args, needle in cases:
            r = CliRunner().invoke(main, ["fit", command, str(f), *args])
            lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
            assert r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("Error: "), (command, args, r.stderr)
            assert needle in lines[0] and r.stdout == "", (command, args, lines)
        for path, needle in ((tmp_path / "nope.txt", "does not exist"), (tmp_path / "x.png", "is an image"),
                             (tmp_path / "three.txt", "expected 4 columns"), (tmp_path, "is a folder")):
            r = CliRunner().invoke(main, ["fit", command, str(path)])
            assert r.exit_code == 2 and r.stderr.startswith(f"Error: MATCHES '{path}'") and needle in r.stderr, \
                r.stderr
            assert "Traceback" not in r.output


def test_cli_fit_help_and_module_entry_point():
    for command, words in (("fundamentals", ["MATCHES", "adelaidef:breadcube", "Sampson", "rank 2", "(5.0)", "(200)"]),
                           ("homographies", ["MATCHES", "adelaide:barrsmith", "symmetric-transfer", "(20.0)", "(300)"])):
        r = CliRunner().invoke(main, ["fit", command, "--help"])
        assert r.exit_code == 0
        text = " ".join(r.output.split())
        for w in words:
            assert w in text, (command, w)
    r = CliRunner().invoke(main, ["fit", "--help"])
    assert "fundamentals" in r.output and "homographies" in r.output
    out = subprocess.run([sys.executable, "-m", "fitmatch", "fit", "fundamentals", "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and "Usage:" in out.stdout and "fundamentals" in out.stdout


def test_cli_fit_on_adelaidermf_equals_the_library_call(data_dir, tmp_path):
    from fitmatch.io import read_matches

    for command, model, scene in (("fundamentals", "fundamental", "adelaidef:biscuit"),
                                  ("homographies", "homography", "adelaide:nese")):
        out, png = tmp_path / f"{model}.json", tmp_path / f"{model}.png"
        r = CliRunner().invoke(main, ["fit", command, scene, "--proposals", "100", "--out", str(out),
                                      "--plot", str(png)])
        assert r.exit_code == 0, r.output
        assert f"{scene}: " in r.stderr and "misclassification against the file's labels" in r.stderr
        doc = json.loads(out.read_text())
        m = read_matches(scene)
        ref = fitmatch.pearl(m.src, m.dst, model=model, n_proposals=100, seed=0)
        np.testing.assert_array_equal(doc["labels"], ref.labels)
        assert doc["input"] == {"matches": scene, "n_matches": len(m.src)}
        assert doc["parameters"]["model"] == model and doc["parameters"]["seed"] == 0
        assert doc["misclassification"] == pytest.approx(misclassification(ref.labels, m.labels))
        assert png.stat().st_size > 10_000
