"""fitmatch.results: every result type round-trips through JSON and matches its own JSON schema."""

from __future__ import annotations

import json

import numpy as np
import pytest

import fitmatch
from fitmatch.errors import InputError
from fitmatch.results import Result, from_dict, json_schema, load, result_class, save


def _check(value, schema, defs, path="$"):
    """A small validator for the subset of JSON Schema that json_schema() writes."""
    if not schema:
        return
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[1]
        assert isinstance(value, dict) and value.get("type") == name, f"{path}: expected a {name} dict"
        _check(value, defs[name], defs, path)
        return
    if "anyOf" in schema or "oneOf" in schema:
        alts = schema.get("anyOf") or schema.get("oneOf")
        errors = []
        for alt in alts:
            try:
                _check(value, alt, defs, path)
                return
            except AssertionError as exc:
                errors.append(str(exc))
        raise AssertionError(f"{path}: no alternative matched: {errors}")
    if "const" in schema:
        assert value == schema["const"], f"{path}: {value!r} != {schema['const']!r}"
        return
    if "enum" in schema:
        assert value in schema["enum"], f"{path}: {value!r} not in {schema['enum']}"
        return
    kind = schema.get("type")
    py = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}
    if kind == "integer":
        assert isinstance(value, int) and not isinstance(value, bool), f"{path}: {value!r} is not an integer"
    elif kind == "number":
        assert isinstance(value, (int, float)) and not isinstance(value, bool), f"{path}: {value!r} is not a number"
    elif kind in py:
        assert isinstance(value, py[kind]), f"{path}: {type(value).__name__} is not {kind}"
    if kind == "object":
        for key in schema.get("required", []):
            assert key in value, f"{path}: missing {key!r}"
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                _check(value[key], sub, defs, f"{path}.{key}")


def _validate(d):
    from fitmatch.results import registered_types, result_class

    assert d["type"] in registered_types()
    schema = json_schema(result_class(d["type"]))
    defs = {**schema.get("$defs", {}), d["type"]: schema}
    _check(d, schema, defs)


@pytest.fixture(scope="module")
def results():
    from fitmatch.datasets.synthetic import synthetic_pair
    from fitmatch.algorithms.sfm import kslack_sfm
    from fitmatch.cli.demo import synthetic_homography
    from fitmatch.datasets.sfm import synthetic_scene
    from fitmatch.datasets.synthetic import planted_planes

    src, dst, out, H = synthetic_homography(n=60)
    ks = fitmatch.kslack(fitmatch.Homography(src, dst, 2.0), k=0.1, keep_w=True)
    _, _, info = fitmatch.find_homography(src, dst, eps=2.0)
    s2, d2, _, _ = planted_planes(0, per_plane=30, n_outliers=20)
    pr = fitmatch.pearl(s2, d2, seed=0, n_proposals=40)
    f1, f2, _, _ = synthetic_pair(n=60, seed=0)
    er = fitmatch.efm(f1, f2, threshold=2.0, seed=0, n_proposals=20, restarts=1, label_cost="support")
    scene, _ = synthetic_scene(4, 20, noise=0.3, outlier_fraction=0.1, seed=1)
    prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0)
    run = kslack_sfm(prob, k=0.1, restore=True, refine=True, backend="highs-simplex")
    from fitmatch.algorithms.gap import ls_gap
    from fitmatch.algorithms.robust_homography import StageResult
    from fitmatch.algorithms.view_proposals import ViewProposals
    from fitmatch.evaluation.roc import roc_attributes

    Ps = scene.projection_matrices()
    tri = fitmatch.kslack(fitmatch.Triangulation(scene.obs[scene.obs[:, 0] == 0][:, 1:], Ps, 1.0), k="all",
                          backend="highs-simplex")
    g = ls_gap(3, 3, [0, 1, 2, 2], [0, 1, 2, 0], [0, 0, 1, 1], [0.1, 0.2, 0.3, 0.5], 1.0, 0.2,
               n_models=2)
    return {"KSlackResult": ks, "RobustHomographyInfo": info, "PearlResult": pr, "EFMResult": er, "SfMRun": run,
            "Features": f1, "TriangulationModel": tri.model, "GAPResult": g,
            "ROC": roc_attributes(er.matches, er.matches[:5], len(f1), len(f2)),
            "ViewProposals": ViewProposals(models=[np.eye(3)], inliers=[12], n_features=(40, 50), n_matches=30),
            "StageResult": StageResult(H=None, mask=np.ones(4, bool), info=info.stages[0])}


@pytest.mark.parametrize("name", ["KSlackResult", "RobustHomographyInfo", "PearlResult", "EFMResult", "SfMRun",
                                  "Features", "TriangulationModel", "GAPResult", "ROC", "ViewProposals",
                                  "StageResult"])
def test_round_trip_through_json(results, name, tmp_path):
    res = results[name]
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))  # strict JSON: no NaN / Infinity tokens
    assert d["type"] == name
    _validate(d)
    back = type(res).from_dict(d)
    assert type(back) is type(res)
    assert json.loads(json.dumps(back.to_dict())) == d
    # the arrays come back as arrays with their values and dtypes
    import dataclasses

    for f in dataclasses.fields(res):
        a, b = getattr(res, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray) and a.size:
            assert isinstance(b, np.ndarray) and b.shape == a.shape, f.name
            assert b.dtype.kind == a.dtype.kind or (a.dtype.kind == "f" and b.dtype.kind == "f"), f.name
            np.testing.assert_array_equal(np.asarray(b, a.dtype), a)
    # save / load through a file picks the class from "type"
    p = save(res, tmp_path / "r.json")
    assert type(load(p)) is type(res)


def test_nested_results_and_special_values(results):
    run = results["SfMRun"]
    back = Result.from_dict(run.to_dict())
    assert type(back.result).__name__ == "KSlackResult" and type(back.model).__name__ == "SfMModel"
    assert type(back.restoration).__name__ == "Restoration"
    assert np.array_equal(back.inliers, run.inliers)
    r0 = back.result.rounds[0]
    assert type(r0).__name__ == "KSlackRound" and r0.objective == run.result.rounds[0].objective
    # NaN points (no observations) survive as NaN, infinities as inf
    X = run.model.points.copy()
    X[0] = np.nan
    m = type(run.model)(points=X, translations=run.model.translations, errors=np.r_[np.inf, run.model.errors[1:]],
                        depths=run.model.depths)
    d = json.loads(json.dumps(m.to_dict(), allow_nan=False))
    assert d["points"][0] == [None, None, None] and d["errors"][0] == "inf"
    mb = type(m).from_dict(d)
    assert np.isnan(mb.points[0]).all() and mb.errors[0] == np.inf and np.array_equal(mb.points[1:], X[1:])


def test_efm_records_the_label_cost_it_used(results):
    er = results["EFMResult"]
    p = er.parameters
    assert p["label_cost_rule"] == "support" and p["label_cost"] > 0
    # E = data + smooth + label with label = beta * models: the recorded beta is the one that was used
    last = er.energy_trace[-1]
    assert last["label"] == pytest.approx(p["label_cost"] * last["n_models"])


def test_from_dict_errors():
    with pytest.raises(InputError, match="must name a result class"):
        from_dict({"type": "Nope"})
    ks = fitmatch.KSlackResult(inliers=np.ones(2, bool), model=np.zeros(2), w=np.zeros(2))
    with pytest.raises(InputError, match="not 'PearlResult'"):
        result_class("PearlResult").from_dict(ks.to_dict())
    d = ks.to_dict()
    del d["inliers"]
    with pytest.raises(InputError, match="no 'inliers'"):
        from_dict(d)
