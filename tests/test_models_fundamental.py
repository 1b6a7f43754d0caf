"""The fundamental-matrix model (fitmatch.models.fundamental) and PEARL over it: the 7-point solver
against OpenCV's FM_7POINT and synthetic ground truth, rank 2, Sampson costs, refits, degenerate
samples, planted multi-motion scenes, bad input."""

import cv2
import numpy as np
import pytest

import fitmatch
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.errors import InputError
from fitmatch.evaluation.misclassification import misclassification
from fitmatch.models import FundamentalModel, HomographyModel, get_model
from fitmatch.models.fundamental import (cubic_real_roots, eight_point, inlier_eight_point_refine, is_planar,
                                         refine_fundamental, sampson_distance, seven_point)


def _same_up_to_scale(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


def _residuals(F, p, q):
    return np.einsum("ni,ij,nj->n", np.c_[q, np.ones(len(q))], F, np.c_[p, np.ones(len(p))])


@pytest.mark.parametrize("seed", range(6))
def test_seven_point_matches_opencv_fm_7point_on_exact_data(seed):
    src, dst, lab, Fs = planted_motions(seed=seed, n_motions=1, per_motion=7, n_outliers=0, noise=0.0)
    ours, k = seven_point(src[None], dst[None])
    cv, _ = cv2.findFundamentalMat(src, dst, cv2.FM_7POINT)
    cv = cv.reshape(-1, 3, 3)
    # OpenCV returns every real root; we drop those violating the oriented epipolar constraint
    assert 1 <= len(ours) <= len(cv) <= 3 and np.all(k == 0)
    for F in ours:
        assert min(_same_up_to_scale(F, G) for G in cv) < 1e-5   # OpenCV is accurate to ~1e-6 here
    # the true F is one of the solutions, and every solution satisfies the 7 constraints
    assert min(_same_up_to_scale(F, Fs[0]) for F in ours) < 1e-7
    scale = np.abs(np.c_[dst, np.ones(7)]).max() * np.abs(np.c_[src, np.ones(7)]).max()
    for F in ours:
        assert np.abs(_residuals(F, src, dst)).max() < 1e-9 * scale


def test_seven_point_batched_equals_one_by_one_and_outputs_rank_two():
    rng = np.random.default_rng(3)
    src, dst, _, _ = planted_motions(seed=3, n_motions=1, per_motion=200, n_outliers=0, noise=0.5)
    idx = np.array([rng.choice(200, 7, replace=False) for _ in range(40)])
    F, k = seven_point(src[idx], dst[idx])
    assert np.all(np.diff(k) >= 0)
    for j in range(40):
        Fj, _ = seven_point(src[idx[j]][None], dst[idx[j]][None])
        np.testing.assert_allclose(F[k == j], Fj, atol=1e-12)
    sv = np.linalg.svd(F, compute_uv=False)
    assert np.all(sv[:, 2] <= 1e-12 * sv[:, 0])
    np.testing.assert_allclose(np.linalg.norm(F.reshape(len(F), -1), axis=1), 1.0)


def test_cubic_real_roots_against_numpy_roots():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(500, 4)) * rng.choice([1e-3, 1.0, 1e3], (500, 1))
    got = cubic_real_roots(c[:, 0], c[:, 1], c[:, 2], c[:, 3])
    for row, r in zip(c, got):
        ref = np.roots(row)
        ref = np.sort(ref[np.abs(ref.imag) <= 1e-7 * np.maximum(1, np.abs(ref))].real)
        mine = np.sort(r[np.isfinite(r)])
        assert len(mine) == len(ref)
        np.testing.assert_allclose(mine, ref, rtol=1e-6, atol=1e-9)


def test_degenerate_samples_give_no_model():
    rng = np.random.default_rng(1)
    line = np.c_[np.linspace(0, 100, 7), 2 * np.linspace(0, 100, 7) + 5]
    assert len(seven_point(line[None], rng.uniform(0, 100, (1, 7, 2)))[0]) == 0
    # all 7 on one plane (a homography), no noise: the design matrix has rank 6
    p = rng.uniform(0, 300, (7, 2))
    H = np.array([[1.1, 0.05, 10.0], [0.02, 0.9, -4.0], [1e-4, 2e-4, 1.0]])
    q = np.c_[p, np.ones(7)] @ H.T
    q = q[:, :2] / q[:, 2:]
    assert len(seven_point(p[None], q[None])[0]) == 0
    assert is_planar(p, q) and not is_planar(*planted_motions(seed=0, n_motions=1, per_motion=30,
                                                              n_outliers=0)[:2])


def test_eight_point_and_refits_against_ground_truth_with_noise():
    src, dst, lab, Fs = planted_motions(seed=5, n_motions=1, per_motion=150, n_outliers=0, noise=0.5)
    clean_src, clean_dst, _, _ = planted_motions(seed=5, n_motions=1, per_motion=150, n_outliers=0, noise=0.0)
    F8 = eight_point(src, dst)
    F = refine_fundamental(F8, src, dst)
    for G in (F8, F):
        assert abs(np.linalg.det(G)) < 1e-12
        # the noise-free matches are close to the estimate's epipolar geometry
        assert np.median(sampson_distance([G], clean_src, clean_dst)) < 0.3
    assert sampson_distance([F], src, dst).sum() <= sampson_distance([F8], src, dst).sum()
    # Sampson distance of the noisy matches under the truth: about the noise level
    d = sampson_distance(Fs, src, dst)[:, 0]
    assert 0.1 < np.median(d) < 1.0


def test_inlier_eight_point_refine_never_loses_inliers():
    src, dst, lab, Fs = planted_motions(seed=6, n_motions=2, per_motion=80, n_outliers=40, noise=0.5)
    rng = np.random.default_rng(0)
    m = FundamentalModel()
    idx = np.array([np.flatnonzero(lab == 1)[rng.choice(80, 7, replace=False)] for _ in range(10)])
    props, _ = m.solve_minimal(src[idx], dst[idx])
    before = (sampson_distance(props, src, dst) < 3.0).sum(axis=0)
    pol = inlier_eight_point_refine(props, src, dst, 3.0, iterations=3)
    after = (sampson_distance(pol, src, dst) < 3.0).sum(axis=0)
    assert np.all(after >= before) and after.max() >= 75


def test_model_registry_and_checks():
    assert isinstance(get_model("fundamental"), FundamentalModel)
    assert isinstance(get_model("homography"), HomographyModel)
    with pytest.raises(InputError, match="model"):
        get_model("affine")
    F = FundamentalModel().check(np.diag([1.0, 2.0, 3.0]), "initial_models[0]")
    assert abs(np.linalg.det(F)) < 1e-12
    with pytest.raises(InputError, match=r"initial_models\[0\]"):
        FundamentalModel().check(np.outer([1.0, 2, 3], [1.0, 0, 1]), "initial_models[0]")


@pytest.mark.parametrize("seed", [0, 1])
def test_pearl_fundamental_finds_every_planted_motion(seed):
    src, dst, lab, Fs = planted_motions(seed=seed, n_motions=3, per_motion=100, n_outliers=30, noise=0.3)
    # the defaults: 5 consensus runs of 200 proposals
    kw = dict(model="fundamental", threshold=3.0, label_cost=40.0, smoothness=0.3, polish_radius=3.0)
    res = fitmatch.pearl(src, dst, seed=seed, **kw)
    assert len(res.models) == 3 and res.model == "fundamental"
    assert misclassification(res.labels, lab) <= 0.03
    for F in res.models:
        sv = np.linalg.svd(F, compute_uv=False)
        assert sv[2] <= 1e-10 * sv[0]
    # each true motion is matched by one found model: its matches are within T of it
    for k, G in enumerate(Fs):
        inl = lab == k + 1
        assert max(np.mean(sampson_distance([F], src[inl], dst[inl])[:, 0] < 3.0) for F in res.models) > 0.95
    # the chosen run's energy never rises; the last row is the consensus labelling's energy
    assert res.steps[-1] == "consensus" and res.energy == pytest.approx(res.energy_trace[-1].sum())
    e = res.energy_trace[:-1].sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0])))
    again = fitmatch.pearl(src, dst, seed=seed, **kw)
    assert np.array_equal(again.labels, res.labels) and again.energy == res.energy


def test_pearl_bad_input_names_the_argument():
    src, dst, _, _ = planted_motions(seed=0, n_motions=1, per_motion=20, n_outliers=0)
    with pytest.raises(InputError, match="at least 8 matches"):
        fitmatch.pearl(src[:7], dst[:7], model="fundamental")
    bad = src.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match="src"):
        fitmatch.pearl(bad, dst, model="fundamental")
    with pytest.raises(InputError, match="model"):
        fitmatch.pearl(src, dst, model="essential")
    with pytest.raises(InputError, match="refit"):
        fitmatch.pearl(src, dst, model="fundamental", refit="ste")
    with pytest.raises(InputError, match=r"initial_models\[0\]"):
        fitmatch.pearl(src, dst, model="fundamental", initial_models=[np.zeros((3, 3))])


def test_cli_fit_fundamentals(tmp_path):
    import json

    from click.testing import CliRunner

    from fitmatch.cli import main
    from fitmatch.cli.fit import HELP_DEFAULTS_F

    m = FundamentalModel
    assert HELP_DEFAULTS_F == {"threshold": m.threshold, "label_cost": m.label_cost, "smoothness": m.smoothness,
                               "n_proposals": m.n_proposals}
    src, dst, lab, _ = planted_motions(seed=0, n_motions=2, per_motion=100, n_outliers=20, noise=0.3)
    f = tmp_path / "m.txt"
    np.savetxt(f, np.c_[src, dst])
    out = tmp_path / "r.json"
    r = CliRunner().invoke(main, ["fit", "fundamentals", str(f), "--threshold", "3", "--label-cost", "40",
                                  "--smoothness", "0.3", "--proposals", "300", "--json", str(out)])
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    assert data["model"] == "fundamental" and len(data["models"]) == 2
    assert misclassification(np.array(data["labels"]), lab) <= 0.03
    r = CliRunner().invoke(main, ["fit", "fundamentals", str(f), "--threshold", "-1"])
    assert r.exit_code != 0 and "threshold" in r.output


def test_pearl_restarts_keep_the_first_run_and_never_raise_the_energy():
    src, dst, lab, _ = planted_motions(seed=4, n_motions=3, per_motion=60, n_outliers=40, noise=0.5)
    kw = dict(model="fundamental", n_proposals=100, seed=4, consensus_runs=1)   # restarts within one run
    r0 = fitmatch.pearl(src, dst, restarts=0, **kw)
    r2 = fitmatch.pearl(src, dst, restarts=2, **kw)
    k = len(r0.steps)
    assert r2.steps[:k] == r0.steps and r2.steps[k:] == ["restart", "restart"]
    np.testing.assert_array_equal(r2.energy_trace[:k], r0.energy_trace)   # the same first run
    e = r2.energy_trace.sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0]))) and r2.energy <= r0.energy
    assert np.isclose(r2.energy, e[-1]) and r2.n_proposals > r0.n_proposals
    # the homography default does not restart
    assert "restart" not in fitmatch.pearl(src, dst, n_proposals=50, seed=0).steps
    with pytest.raises(InputError, match="restarts"):
        fitmatch.pearl(src, dst, restarts=-1, **kw)


def test_label_proposals_merge_a_motion_split_in_two_labels():
    from fitmatch.models.base import label_proposals

    src, dst, lab, Fs = planted_motions(seed=7, n_motions=2, per_motion=80, n_outliers=30, noise=0.5)
    m1 = np.flatnonzero(lab == 1)
    left = m1[src[m1, 0] < np.median(src[m1, 0])]
    labels = np.where(lab == 2, 2, -1)
    labels[m1] = 1
    labels[left] = 0
    # each half's model fitted on its 10 matches nearest the half's centre (a spatially local fit,
    # like PEARL's local proposals): it does not extrapolate to the other half (an 8-point fit on a
    # whole half would: the same rigid motion)
    def local_fit(idx):
        near = idx[np.argsort(np.linalg.norm(src[idx] - src[idx].mean(axis=0), axis=1))[:10]]
        return eight_point(src[near], dst[near])

    models = [local_fit(np.flatnonzero(labels == k)) for k in range(2)] + [eight_point(src[lab == 2], dst[lab == 2])]
    rng = np.random.default_rng(0)
    props = label_proposals(FundamentalModel(), src, dst, labels, models, rng, 3.0, 6.0, None)
    def cover(F):
        return np.mean(sampson_distance([F], src[m1], dst[m1])[:, 0] < 3.0)

    assert max(cover(F) for F in models) < 0.9        # neither half's model explains the motion
    assert max(cover(F) for F in props) > 0.95        # a proposal does
