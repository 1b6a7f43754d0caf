"""find_homography (issue 7): pre-filter, K-slack, restoration; each stage; CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import linprog

import fitmatch
from fitmatch.algorithms import robust_homography as rh
from fitmatch.errors import InputError
from fitmatch.geometry.homography import apply_homography

EPS = 2.0


def grid_error(H, H_true, size=640.0, n=15):
    """Mean ||H p - H_true p|| over a grid covering the synthetic image."""
    g = np.stack(np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n)), -1).reshape(-1, 2)
    return float(np.linalg.norm(apply_homography(H, g) - apply_homography(H_true, g), axis=1).mean())


# --------------------------------------------------------------------------- planted truth
@pytest.mark.parametrize("frac", [0.1, 0.3, 0.5, 0.8])
def test_planted_homography_recovered(frac):
    # noise sigma 0.5 px (clipped at 1.5 px, so every true inlier is within eps of H_true)
    src, dst, H_true, is_in = rh.synthetic_pair(250, outlier_fraction=frac, noise=0.5, seed=11)
    H, mask, info = fitmatch.find_homography(src, dst, eps=EPS)
    # a least-squares fit of >= 50 points with 0.5 px noise is accurate to a few tenths of
    # a pixel over the image; 1 px is a bound a wrong or skewed model cannot meet
    assert grid_error(H, H_true) < 1.0
    # outliers are >= 20 px off: none can be within eps of a model this close to H_true
    assert not mask[~is_in].any()
    assert mask[is_in].mean() > 0.95
    assert info.n_inliers == mask.sum()
    assert [s.name for s in info.stages] == ["prefilter", "kslack", "search", "restore"]
    assert info.path in ("search", "prefilter") and info.stages[1].note == "not run (k=None)"
    assert info.n_lps == sum(s.n_lps for s in info.stages) == 0
    # the optional K-slack stage and the consensus check still run when asked for
    Hk, mk, ik = fitmatch.find_homography(src, dst, eps=EPS, k=0.1, fallback_ratio=0.8)
    assert [s.name for s in ik.stages] == ["prefilter", "kslack", "search", "restore", "check"]
    assert ik.stages[1].n_lps >= 1 and ik.n_lps == sum(s.n_lps for s in ik.stages)
    assert grid_error(Hk, H_true) < 1.0 and not mk[~is_in].any()


def test_returned_inliers_within_eps_under_problem_residual():
    src, dst, H_true, is_in = rh.synthetic_pair(200, outlier_fraction=0.5, noise=0.8, seed=5)
    for refine in rh.REFINE_METHODS:
        H, mask, info = fitmatch.find_homography(src, dst, eps=EPS, refine=refine, inlier_test="kslack")
        # the Homography problem's own residual (an independent implementation of (13))
        r = fitmatch.Homography(src, dst, EPS).residuals(H)
        assert np.array_equal(mask, r <= EPS), refine
        assert r[mask].max() <= EPS
        assert info.max_residual == pytest.approx(r[mask].max())
        d = np.linalg.norm(apply_homography(H, src[mask]) - dst[mask], axis=1)
        assert info.rms_residual == pytest.approx(np.sqrt(np.mean(d ** 2)))
        assert H[2, 2] == 1.0


def test_deterministic_for_seed_and_inputs_untouched():
    src, dst, _, _ = rh.synthetic_pair(150, outlier_fraction=0.6, seed=8)
    s0, d0 = src.copy(), dst.copy()
    H1, m1, _ = fitmatch.find_homography(src, dst, seed=3)
    H2, m2, _ = fitmatch.find_homography(src, dst, seed=3)
    assert np.array_equal(H1, H2) and np.array_equal(m1, m2)
    assert np.array_equal(src, s0) and np.array_equal(dst, d0)


def test_indices_refer_to_original_order():
    src, dst, _, is_in = rh.synthetic_pair(120, outlier_fraction=0.4, seed=9)
    perm = np.random.default_rng(0).permutation(len(src))
    H, mask, _ = fitmatch.find_homography(src, dst)
    Hp, maskp, _ = fitmatch.find_homography(src[perm], dst[perm])
    # USAC samples differently after a permutation, so H may move by sampling noise only
    assert grid_error(Hp, H) < 0.3
    assert (maskp == mask[perm]).mean() > 0.98
    assert np.array_equal(mask, rh.inlier_residuals(H, src, dst) <= EPS)


# --------------------------------------------------------------------------- stages alone
def test_prefilter_keeps_inliers_at_loose_threshold():
    src, dst, H_true, is_in = rh.synthetic_pair(200, outlier_fraction=0.7, seed=2)
    r = rh.prefilter(src, dst, EPS, factor=5.0)
    assert r.mask[is_in].all()
    res = rh.homography_residuals(r.H, src, dst)
    assert np.array_equal(r.mask, res <= 5.0 * EPS)
    assert r.info.n_out == r.mask.sum() and r.info.n_in == len(src)


def test_kslack_stage_maps_back_to_original_indices():
    src, dst, _, is_in = rh.synthetic_pair(120, outlier_fraction=0.3, seed=4)
    sel = np.zeros(len(src), bool)
    sel[::2] = True
    r = rh.kslack_stage(src, dst, EPS, k=0.1, mask=sel)
    assert not r.mask[~sel].any()
    direct = fitmatch.kslack(fitmatch.Homography(src[sel], dst[sel], EPS), k=0.1)
    assert np.array_equal(r.mask[sel], direct.inliers)
    assert r.info.n_lps == direct.n_lps
    # K-slack's contract: its model fits every datum it keeps within eps
    assert rh.homography_residuals(r.H, src[r.mask], dst[r.mask]).max() <= EPS + 1e-6


def _independent_linf(src, dst, tol=1e-4):
    """min_H max_i max(|dx|, |dy|) by bisection, each step a scipy linprog feasibility LP in
    normalised coordinates built here from eq. (14)/(16): |(h_j - x_j h3) u| <= t h3 u."""
    c1, c2 = src.mean(0), dst.mean(0)
    s1 = np.sqrt(2) / np.linalg.norm(src - c1, axis=1).mean()
    s2 = np.sqrt(2) / np.linalg.norm(dst - c2, axis=1).mean()
    u = np.column_stack([(src - c1) * s1, np.ones(len(src))])
    v = (dst - c2) * s2
    n = len(u)

    def feasible(t):
        tn = t * s2
        rows, rhs = [], []
        for j in range(2):
            for sign in (1, -1):
                A = np.zeros((n, 8))
                A[:, 3 * j:3 * j + 3] = sign * u
                A[:, 6:8] = -sign * v[:, j:j + 1] * u[:, :2] - tn * u[:, :2]
                rows.append(A)
                rhs.append(sign * v[:, j] + tn)  # h33 = 1 terms moved to the right
        A = np.vstack(rows)
        b = np.concatenate(rhs)
        res = linprog(np.zeros(8), A_ub=A, b_ub=b, bounds=[(None, None)] * 8, method="highs")
        return res.status == 0

    lo, hi = 0.0, 50.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def test_linf_homography_is_optimal_against_scipy():
    rng = np.random.default_rng(1)
    src, dst, H_true, _ = rh.synthetic_pair(25, outlier_fraction=0.0, noise=1.0, seed=6)
    H, t, n_lps = rh.linf_homography(src, dst, tol=1e-4)
    t_ref = _independent_linf(src, dst)
    assert t == pytest.approx(t_ref, abs=2e-3)
    assert rh.homography_residuals(H, src, dst).max() == pytest.approx(t)
    # an L-infinity optimum is no worse than the least-squares model in the max residual
    assert t <= rh.homography_residuals(rh.lsq_homography(src, dst), src, dst).max() + 1e-9
    assert n_lps >= 1
    del rng


def test_lsq_homography_minimises_symmetric_transfer_error():
    src, dst, H_true, _ = rh.synthetic_pair(60, outlier_fraction=0.0, noise=1.0, seed=7)

    def cost(H):
        return (np.sum((apply_homography(H, src) - dst) ** 2)
                + np.sum((apply_homography(np.linalg.inv(H), dst) - src) ** 2))

    H = rh.lsq_homography(src, dst)
    assert cost(H) <= cost(H_true)
    assert cost(H) <= cost(fitmatch.geometry.homography.dlt_homography(src, dst)) + 1e-9
    rng = np.random.default_rng(0)
    for _ in range(20):  # a local minimum: small perturbations do not lower the cost
        P = H + rng.normal(scale=1e-6, size=(3, 3)) * np.abs(H)
        assert cost(P / P[2, 2]) >= cost(H) - 1e-9


def test_restore_reports_inliers_of_its_final_fit():
    src, dst, H_true, is_in = rh.synthetic_pair(150, outlier_fraction=0.5, seed=12)
    H0 = H_true.copy()
    H0[0, 2] += 1.2  # a slightly wrong model: some true inliers are outside eps of it
    before = rh.homography_residuals(H0, src, dst) <= EPS
    r = rh.restore(src, dst, H0, EPS, refine="linf", inlier_test="kslack")
    after = rh.homography_residuals(r.H, src, dst) <= EPS
    assert np.array_equal(r.mask, after)
    assert (r.mask | ~before).all()          # the L-inf fit of the re-admitted set keeps all of it
    assert r.mask.sum() > before.sum()
    r0 = rh.restore(src, dst, H0, EPS, refine="none", inlier_test="kslack")
    assert np.array_equal(r0.mask, before) and np.array_equal(r0.H, H0)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("src, dst, match", [
    (np.zeros((10, 3)), np.zeros((10, 2)), "src must have shape"),
    (np.ones((10, 2)), np.ones((9, 2)), "same length"),
    (np.ones((3, 2)), np.ones((3, 2)), "at least 4"),
    (np.column_stack([np.arange(10.), np.arange(10.)]), np.random.default_rng(0).random((10, 2)), "collinear"),
    (np.random.default_rng(0).random((10, 2)), np.full((10, 2), 1.0), "dst points are degenerate"),
    ([["a", "b"]] * 5, np.ones((5, 2)), "src must be numeric"),
])
def test_bad_points_raise_input_error(src, dst, match):
    with pytest.raises(InputError, match=match):
        fitmatch.find_homography(src, dst)


def test_bad_options_raise_input_error():
    src, dst, _, _ = rh.synthetic_pair(30, 0.1, seed=0)
    bad = src.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match="src contains a non-finite"):
        fitmatch.find_homography(bad, dst)
    for eps in (0, -1.0, np.inf, "2"):
        with pytest.raises(InputError, match="eps"):
            fitmatch.find_homography(src, dst, eps=eps)
    with pytest.raises(InputError, match="refine"):
        fitmatch.find_homography(src, dst, refine="l2")
    with pytest.raises(InputError, match="factor"):
        fitmatch.find_homography(src, dst, prefilter_factor=0)
    with pytest.raises(InputError, match="method"):
        fitmatch.find_homography(src, dst, prefilter_method="ransac")
    with pytest.raises(InputError, match="seed"):
        fitmatch.find_homography(src, dst, seed=1.5)
    with pytest.raises(InputError):
        fitmatch.find_homography(src, dst, k=0)
    with pytest.raises(InputError, match="mask"):
        rh.kslack_stage(src, dst, mask=np.ones(5, bool))
    with pytest.raises(InputError, match="H must have shape"):
        rh.restore(src, dst, np.eye(2))
    with pytest.raises(InputError, match="singular"):
        rh.restore(src, dst, np.zeros((3, 3)))


# --------------------------------------------------------------------------- real data, CLI
def test_real_data_smoke_boat(data_dir):
    from fitmatch.datasets.image_pairs import cmp_homogr

    p = cmp_homogr("boat")  # the pair's own tentative matches (no SIFT run here)
    H, mask, info = fitmatch.find_homography(p.matches[:, :2], p.matches[:, 2:], eps=EPS)
    gt = p.gt_points
    err = np.linalg.norm(apply_homography(H, gt[:, :2]) - gt[:, 2:], axis=1).mean()
    assert err < 3.0
    assert info.n_inliers > 0.3 * len(p.matches)


def test_cli_matches_file_json_and_plot(tmp_path):
    from click.testing import CliRunner

    from fitmatch.cli import main

    src, dst, H_true, is_in = rh.synthetic_pair(80, 0.3, seed=1)
    f = tmp_path / "m.txt"
    np.savetxt(f, np.hstack([src, dst]), header="x1 y1 x2 y2")
    out, png = tmp_path / "r.json", tmp_path / "p.png"
    res = CliRunner().invoke(main, ["homography", "--matches", str(f), "--out", str(out), "--plot", str(png)])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert d["n_matches"] == 80 and d["n_inliers"] == len(d["inliers"])
    assert grid_error(np.array(d["H"]), H_true) < 1.0
    assert png.stat().st_size > 1000
    res = CliRunner().invoke(main, ["homography"])
    assert res.exit_code != 0 and "two images" in res.output
    bad = tmp_path / "few.txt"
    np.savetxt(bad, np.hstack([src, dst])[:3])
    res = CliRunner().invoke(main, ["homography", "--matches", str(bad)])
    assert res.exit_code != 0 and "at least 4" in res.output


def test_robust_lsq_lowers_the_cauchy_cost_and_resists_a_contaminant():
    src, dst, H_true, _ = rh.synthetic_pair(80, outlier_fraction=0.0, noise=0.3, seed=13)
    dst = dst.copy()
    dst[:4] += [1.9, -1.9]  # four matches pushed to the edge of eps in one direction
    c = 0.5

    def cauchy_cost(H):
        r = np.concatenate([(apply_homography(H, src) - dst).ravel(),
                            (apply_homography(np.linalg.inv(H), dst) - src).ravel()])
        return np.sum(c * c * np.log1p((r / c) ** 2))

    H_ls = rh.lsq_homography(src, dst)
    H_c = rh.lsq_homography(src, dst, H_ls, loss="cauchy", f_scale=c)
    assert cauchy_cost(H_c) <= cauchy_cost(H_ls)
    assert grid_error(H_c, H_true) < grid_error(H_ls, H_true)
    with pytest.raises(InputError, match="loss"):
        rh.lsq_homography(src, dst, loss="l1")


def test_search_and_consensus_check_reject_a_wrong_kslack_model(monkeypatch):
    src, dst, H_true, is_in = rh.synthetic_pair(150, outlier_fraction=0.4, seed=14)
    real = rh.kslack_stage
    Hbad = H_true.copy()
    Hbad[0, 2] += 30.0  # a model 30 px off: only junk (if anything) is within eps of it

    def wrong_kslack(src_, dst_, eps, *, k, mask):
        r = real(src_, dst_, eps, k=k, mask=mask)
        return rh.StageResult(Hbad, r.mask, r.info)

    monkeypatch.setattr(rh, "kslack_stage", wrong_kslack)
    # the consensus search scores the K-slack model against USAC's: the wrong one loses
    H, mask, info = rh.find_homography(src, dst, k=0.1)
    assert info.path != "kslack" and grid_error(H, H_true) < 1.0 and not mask[~is_in].any()
    # with the search forced onto the wrong model, the consensus check returns USAC's restoration
    real_search = rh.search_stage

    def wrong_search(*a, **kw):
        r = real_search(*a, **kw)
        return rh.StageResult(Hbad, r.mask, r.info, ((Hbad, 0),))

    monkeypatch.setattr(rh, "search_stage", wrong_search)
    H, mask, info = rh.find_homography(src, dst, k=0.1, fallback_ratio=0.8)
    assert info.path == "usac" and "returned" in info.stages[-1].note
    assert grid_error(H, H_true) < 1.0 and not mask[~is_in].any()
    H0, mask0, info0 = rh.find_homography(src, dst, k=0.1, fallback_ratio=0)
    assert info0.path == "kslack" and grid_error(H0, H_true) > 10
    with pytest.raises(InputError, match="fallback_ratio"):
        rh.find_homography(src, dst, fallback_ratio=1.5)


# --------------------------------------------------------------------------- OpenCV habits
def test_opencv_layouts_dtypes_and_lists_give_the_same_result():
    src, dst, H_true, is_in = rh.synthetic_pair(150, outlier_fraction=0.3, seed=21)
    src32, dst32 = src.astype(np.float32), dst.astype(np.float32)
    H, mask, info = fitmatch.find_homography(src32.astype(np.float64), dst32.astype(np.float64))
    Hc, maskc, _ = fitmatch.find_homography(src32.reshape(-1, 1, 2), dst32.reshape(-1, 1, 2))
    assert maskc.shape == (150, 1) and maskc.dtype == np.uint8 and set(np.unique(maskc)) <= {0, 1}
    assert np.array_equal(Hc, H) and np.array_equal(maskc.ravel().astype(bool), mask)
    Hl, maskl, _ = fitmatch.find_homography(src32.tolist(), dst32.tolist())
    assert np.array_equal(Hl, H) and maskl.dtype == bool and maskl.shape == (150,)
    Hn, maskn, _ = fitmatch.find_homography(src32.reshape(-1, 1, 2).tolist(), dst32.reshape(-1, 1, 2).tolist())
    assert np.array_equal(Hn, H) and np.array_equal(maskn, mask)


def test_mask_is_opencvs_reprojection_test_or_the_kslack_test():
    import cv2

    src, dst, H_true, is_in = rh.synthetic_pair(200, outlier_fraction=0.3, noise=0.9, seed=22)
    for test in rh.INLIER_TESTS:
        H, mask, info = fitmatch.find_homography(src, dst, inlier_test=test)
        if test == "reprojection":
            # OpenCV's definition, through OpenCV's own transform: ||H src - dst|| <= eps
            proj = cv2.perspectiveTransform(src.reshape(-1, 1, 2), H).reshape(-1, 2)
            ref = np.linalg.norm(proj - dst, axis=1) <= EPS
        else:
            ref = fitmatch.Homography(src, dst, EPS).residuals(H) <= EPS
        assert np.array_equal(mask, ref), test
        assert info.max_residual <= EPS and info.params["inlier_test"] == test
    # the two tests differ: max(|dx|, |dy|) <= eps admits matches up to sqrt(2) eps away
    H, mask_r, _ = fitmatch.find_homography(src, dst)
    r = np.abs(apply_homography(H, src) - dst)
    between = (r.max(axis=1) <= EPS) & (np.linalg.norm(r, axis=1) > EPS)
    assert not mask_r[between].any()
    with pytest.raises(InputError, match="inlier_test"):
        fitmatch.find_homography(src, dst, inlier_test="l1")


def test_noise_scale_is_reported():
    src, dst, H_true, is_in = rh.synthetic_pair(400, outlier_fraction=0.3, noise=0.4, seed=23)
    H, mask, info = fitmatch.find_homography(src, dst)
    # Gaussian noise (0.4 px, clipped at 3 sigma) in image 2 only: for an H close to a similarity
    # of scale ~1 the Sampson distance is about the image-2 error over sqrt(1 + scale^2) ~ sqrt(2),
    # so the reported 4-d noise scale is about 0.4 / sqrt(2) = 0.28 px
    assert 0.2 < info.sigma < 0.4
    assert grid_error(H, H_true) < 0.3
