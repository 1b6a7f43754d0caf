"""The polish stage of EFM1 (``fitmatch.algorithms.efm.polished_proposals``): graduated radii,
exclusive (cascade) ranking, threshold continuation of the proposals."""

import numpy as np
import pytest

import fitmatch.algorithms.efm.polish as ep
from fitmatch.algorithms.efm import _Problem, efm, polish_schedule, polished_proposals, synthetic_pair
from fitmatch.algorithms.efm_candidates import pair_costs
from fitmatch.errors import InputError
from fitmatch.evaluation.roc import roc_attributes
from fitmatch.features import Features, match_ratio
from fitmatch.geometry.homography import apply_homography

T = 1.0
BETA = 40.0
OFF = dict(polish_start=None, polish_exclusive=False, polish_continuation=False)   # the stage before


def _two_planes(seed):
    """Plane A (300 inliers, unique descriptors) beside plane B (300 inliers, perspective),
    whose descriptors are one repeated texture except in a 120 px corner, so only ~10-20 of B's
    matches survive the ratio test (all in that corner) while ~290 are within T of its H."""
    Ha = np.array([[1.0, 0.02, 10.0], [0.0, 1.0, 5.0], [0.0, 0.0, 1.0]])
    Hb = np.array([[0.9, 0.1, 20.0], [0.0, 1.05, -20.0], [8e-4, 2e-4, 1.0]])
    kw = dict(size=500, n_outliers_left=20, n_outliers_right=20, noise=0.15)
    fa, fb, _, ga = synthetic_pair(n=300, seed=seed, H=Ha, **kw)
    fc, fd, _, gb = synthetic_pair(n=300, seed=seed + 100, H=Hb, **kw)
    sh = np.array([[1, 0, 600.0], [0, 1, 0], [0, 0, 1]])
    dc, dd = fc.descriptors.copy(), fd.descriptors.copy()
    far = (fc.xy[:, 0] > 120) | (fc.xy[:, 1] > 120)
    rep = gb[far[gb[:, 0]]]
    dc[rep[:, 0]] = dc[rep[0, 0]]
    dd[rep[:, 1]] = dc[rep[0, 0]]
    f1 = Features(np.vstack([fa.xy, apply_homography(sh, fc.xy)]), np.vstack([fa.descriptors, dc]))
    f2 = Features(np.vstack([fb.xy, fd.xy]), np.vstack([fb.descriptors, dd]))
    gt = np.vstack([ga, gb + [len(fa), len(fb)]])
    lab = np.r_[np.zeros(len(ga), int), np.ones(len(gb), int)]
    return f1, f2, [Ha, Hb @ np.linalg.inv(sh)], gt, lab


def _off(H, G, pts):
    """Median ||H p - G p|| over pts (px)."""
    return float(np.median(np.linalg.norm(apply_homography(H, pts) - apply_homography(G, pts), axis=1)))


@pytest.fixture(scope="module", params=[1, 3])
def two_planes(request):
    return _two_planes(request.param) + (request.param,)


def test_polish_schedule():
    assert polish_schedule(1.0, 2.0) == [2.0, 1.0]                    # the stage before: one loose radius
    assert polish_schedule(1.0, 1.0) == [1.0]
    assert polish_schedule(1.0, 2.0, 8.0) == [8.0, 4.0, 2.0, 1.0]
    assert polish_schedule(2.0, 4.0, 8.0) == [8.0, 4.0, 2.0]
    assert polish_schedule(3.0, 6.0, 8.0) == [8.0, 6.0, 3.0]
    assert polish_schedule(4.0, 8.0, 8.0) == [8.0, 4.0]                # start not above the radius: no change
    assert polish_schedule(1.5, 2.0, 5.0) == [5.0, 2.5, 2.0, 1.5]
    for T_, r, s in [(1.0, 2.0, 8.0), (0.7, 1.3, 11.0), (2.5, 5.0, 3.0)]:
        radii = polish_schedule(T_, r, s)
        assert radii[-1] == T_ and all(a > b for a, b in zip(radii, radii[1:]))


def test_exclusive_ranking_reaches_the_plane_the_sbr_ranking_misses(two_planes):
    """Every top-ranked proposal is on plane A (it has ~20x more SBR matches), so the plain
    ranking polishes plane A only; the cascade discounts what A explains and polishes B."""
    f1, f2, Hs, gt, lab, seed = two_planes
    P = _Problem(f1, f2, T, BETA, 0.0, 0)
    m = match_ratio(f1, f2, 0.8)
    src, dst = f1.xy[m[:, 0]], f2.xy[m[:, 1]]
    pts = [f1.xy[gt[lab == k, 0]] for k in range(2)]
    old = polished_proposals(P, src, dst, 300, 3, 2.0 * T, np.random.default_rng(seed))
    new = polished_proposals(P, src, dst, 300, 3, 2.0 * T, np.random.default_rng(seed), exclusive=True)
    assert min(_off(H, Hs[0], pts[0]) for H in old) < 0.1
    assert min(_off(H, Hs[1], pts[1]) for H in old) > 5.0               # B is never polished
    assert min(_off(H, Hs[0], pts[0]) for H in new) < 0.1
    assert min(_off(H, Hs[1], pts[1]) for H in new) < 0.1               # B is
    # both polished from the same samples and the same first (highest-ranked) proposal
    assert np.allclose(old[0], new[0])


def _e1(res, f1, f2):
    d = np.concatenate([pair_costs(H, f1.xy, f2.xy, f1.descriptors, f2.descriptors, res.matches[res.labels == h, 0],
                                   res.matches[res.labels == h, 1]) for h, H in enumerate(res.models)])
    return float(d.sum() + T * (max(len(f1), len(f2)) - len(res.matches)) + BETA * len(res.models))


def test_efm_with_the_exclusive_polish_finds_both_planes_at_lower_energy(two_planes):
    f1, f2, Hs, gt, lab, seed = two_planes
    kw = dict(threshold=T, label_cost=BETA, seed=seed, variant="efm1", n_proposals=50, restarts=1)
    old = efm(f1, f2, **OFF, **kw)
    new = efm(f1, f2, polish_exclusive=True, **kw)                      # the other defaults
    r_old = roc_attributes(old.matches, gt, len(f1), len(f2))
    r_new = roc_attributes(new.matches, gt, len(f1), len(f2))
    assert len(old.models) == 1 and r_old.TPR < 0.55                    # plane A only
    assert len(new.models) == 2 and r_new.TPR > 0.95 and r_new.FP <= 5
    assert new.energy < old.energy - BETA                               # the energy is the judge
    assert new.energy == pytest.approx(_e1(new, f1, f2), rel=1e-9)      # independent bookkeeping
    e = [s["energy"] for s in new.energy_trace]
    assert all(b <= a + 1e-9 * max(1.0, abs(a)) for a, b in zip(e, e[1:]))
    again = efm(f1, f2, polish_exclusive=True, **kw)                    # reproducible from the seed
    assert again.energy == new.energy and np.array_equal(again.matches, new.matches)


def test_the_stage_never_raises_the_energy_and_leaves_inputs_alone():
    f1, f2, Hs, gt, lab = _two_planes(2)
    xy, d = f1.xy.copy(), f1.descriptors.copy()
    kw = dict(threshold=T, label_cost=BETA, variant="efm1", n_proposals=30, restarts=1)
    for seed in range(2):
        none = efm(f1, f2, seed=seed, polish_proposals=0, **kw)
        new = efm(f1, f2, seed=seed, **kw)
        # same PEARL start; LS-GAP starts from PEARL's label set and only adds proposals
        assert new.energy_trace[1]["energy"] == none.energy_trace[1]["energy"]
        assert new.energy_trace[2]["energy"] <= none.energy_trace[2]["energy"] + 1e-9
    assert np.array_equal(f1.xy, xy) and np.array_equal(f1.descriptors, d)


def test_graduated_radii_and_continuation_threshold_are_used(monkeypatch):
    """polished_proposals refits each proposal at the radii of polish_schedule, loosest first,
    and fits its samples' inlier DLT at ``sample_threshold``."""
    f1, f2, H, gt = synthetic_pair(n=150, seed=4, n_outliers_left=0, n_outliers_right=0, noise=0.2)
    P = _Problem(f1, f2, T, BETA, 0.0, 0)
    m = match_ratio(f1, f2, 0.8)
    radii, dlt = [], []
    real_refine, real_dlt = ep.single_model_refine, ep.inlier_dlt_refine
    monkeypatch.setattr(ep, "single_model_refine", lambda *a, **k: radii.append(a[5]) or real_refine(*a, **k))
    monkeypatch.setattr(ep, "inlier_dlt_refine", lambda *a, **k: dlt.append(a[3]) or real_dlt(*a, **k))
    out = polished_proposals(P, f1.xy[m[:, 0]], f2.xy[m[:, 1]], 60, 1, 2.0, np.random.default_rng(0),
                             start_radius=8.0, sample_threshold=2.0)
    assert radii == [8.0, 4.0, 2.0, 1.0] and dlt == [2.0]
    assert _off(out[0], H, f1.xy[gt[:, 0]]) < 0.2


def test_bad_polish_arguments():
    f1, f2, _, _ = synthetic_pair(n=40, seed=0)
    with pytest.raises(InputError, match="polish_start"):
        efm(f1, f2, polish_start=-1.0)
    with pytest.raises(InputError, match="polish_start"):
        efm(f1, f2, polish_start=0.0)


def test_merton_T1_the_default_stage_polishes_both_facades_where_the_old_one_does_not(data_dir):
    """Merton College I 001 -> 002 at T = 1 (docs/log/efm.md, Table 2): with the polish stage's
    defaults (radii 8, 4, 2, 1 px; the samples' inlier DLT at 2T) both facades get a proposal
    within 0.3 px of their exact plane-induced homography (VGG's cameras) on each of EFM's polish
    streams of seeds 0, 3, 8, 9; the stage before (radii 2, 1; DLT at T), on the same samples,
    misses one facade by more than 1 px on at least two of them (docs/log/efm.md)."""
    from fitmatch.datasets.merton import merton_planes
    from fitmatch.features import appearance_ok, detect

    import cv2

    s = merton_planes((1, 2))
    # grey as measured in docs/efm.md: cv2.imread(IMREAD_GRAYSCALE) (detect(path) now converts
    # the colour image with cvtColor, as for arrays)
    f1, f2 = (detect(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), 0) for p in (s.image_a, s.image_b))
    regions = s.region_masks(f1.xy, f2.xy)
    m = match_ratio(f1, f2, 0.8)
    m = m[appearance_ok(f1.descriptors[m[:, 0]], f2.descriptors[m[:, 1]])]
    P = _Problem(f1, f2, T, T * min(len(f1), len(f2)) / 50, 0.25 * T, 0)
    missed = 0
    for seed in (0, 3, 8, 9):
        polish_seed = int(np.random.SeedSequence(seed).generate_state(52)[1])  # efm(seed=seed)'s polish stream
        off = [[] for _ in range(2)]
        for kw in ({}, dict(start_radius=8.0, sample_threshold=2.0 * T)):
            out = polished_proposals(P, f1.xy[m[:, 0]], f2.xy[m[:, 1]], 300, 3, 2.0 * T,
                                     np.random.default_rng(polish_seed), **kw)
            for k in range(2):
                off[k].append(min(_off(H, s.homographies[k], f1.xy[np.asarray(regions[k][0], bool)]) for H in out))
        missed += max(off[0][0], off[1][0]) > 1.0          # before: a facade missed
        assert off[0][1] < 0.3 and off[1][1] < 0.3         # now: both, on every stream
    assert missed >= 2
