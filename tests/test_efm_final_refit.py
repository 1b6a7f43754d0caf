import numpy as np

from fitmatch import efm
from fitmatch.datasets.synthetic import synthetic_pair
from fitmatch.geometry.homography import apply_homography

KW = dict(threshold=2.0, label_cost=80.0, seed=0, variant="efm1", n_proposals=50, restarts=1, polish_proposals=0)


def _finding_seed(f1, f2):
    """KW at the first seed on which EFM finds the plane: with 50 proposals it does on about 2 seeds
    in 3 of the noisy pair below (13 of 20 seeds with either random stream of the proposal sampler)."""
    return next(k for k in ({**KW, "seed": s} for s in range(10)) if len(efm(f1, f2, **k).models) == 1)


def _map_error(G, H, p):
    return float(np.median(np.linalg.norm(apply_homography(G, p) - apply_homography(H, p), axis=1)))


def test_final_refit_keeps_the_energy_run_and_uses_the_wider_matching():
    # noise 0.55 px per coordinate: many true pairs have a symmetric transfer error near T = 2, so the
    # matches within T are a truncated sample; the wide refit sees (nearly) all of them
    f1, f2, H, gt = synthetic_pair(n=200, seed=5, noise=0.55)
    kw = _finding_seed(f1, f2)
    a = efm(f1, f2, final_refit=0, **kw)
    b = efm(f1, f2, **kw)                       # the default: final_refit=2, final_fit="ml"
    np.testing.assert_array_equal(a.matches, b.matches)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.energy == b.energy and b.timings["final_refit"] > 0 == a.timings["final_refit"]
    assert b.parameters["final_refit"] == 2.0 and b.parameters["final_fit"] == "ml"
    assert len(a.models) == len(b.models) == len(b.refined_models) == 1
    np.testing.assert_array_equal(a.models[0], b.models[0])          # the energy's model is unchanged
    np.testing.assert_array_equal(a.refined_models[0], a.models[0])  # no refit: a copy
    assert b.main_model is b.refined_models[0]
    # the refit is the documented one: the Gold Standard fit at 2 T of the energy's model
    P = Problem(f1, f2, 2.0, 0.0, 0.0, 0)
    np.testing.assert_allclose(b.refined_models[0], final_homography(P, b.models[0], 4.0, "ml"), rtol=0, atol=0)
    p = f1.xy[gt[:, 0]]
    assert _map_error(b.main_model, H, p) < _map_error(b.models[0], H, p)
    assert _map_error(b.main_model, H, p) < 0.1


def test_main_model_is_the_refined_model_with_most_matches():
    # two planes of unequal support side by side (the second one's images shifted by 700 px): the
    # main model is the larger plane's refit, the smaller plane's refit is the other refined model
    f1, f2, H, gt = synthetic_pair(n=200, seed=5, noise=0.55)
    g1, g2, _, gt2 = synthetic_pair(n=90, seed=6, noise=0.55)
    S = np.array([[1, 0, 700.0], [0, 1, 0], [0, 0, 1]])
    H2 = S @ H @ np.linalg.inv(S)               # maps the shifted left points to the shifted right ones
    xy1 = np.vstack([f1.xy, apply_homography(S, g1.xy)])
    xy2 = np.vstack([f2.xy, apply_homography(S, g2.xy)])
    r = efm(Features(xy1, np.vstack([f1.descriptors, g1.descriptors])),
            Features(xy2, np.vstack([f2.descriptors, g2.descriptors])), **{**KW, "label_cost": 40.0})
    counts = np.bincount(r.labels, minlength=len(r.models))
    assert len(r.models) == len(r.refined_models) >= 2
    assert r.main_model is r.refined_models[int(np.argmax(counts))]
    assert _map_error(r.main_model, H, f1.xy[gt[:, 0]]) < 0.1
    p2 = apply_homography(S, g1.xy[gt2[:, 0]])
    assert _map_error(r.main_model, H2, p2) > 10                  # the other plane is not the main one
    assert min(_map_error(M, H2, p2) for M in r.refined_models) < 0.2


# --------------------------------------------------------------------------- final_fit variants
import pytest  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

from fitmatch.algorithms.efm.final_refit import FINAL_FITS, final_homography, model_matching  # noqa: E402
from fitmatch.algorithms.efm.problem import Problem  # noqa: E402
from fitmatch.algorithms.efm_candidates import pair_costs  # noqa: E402
from fitmatch.errors import InputError  # noqa: E402
from fitmatch.features import Features  # noqa: E402
from fitmatch.geometry.homography_ml import refine_homography, robust_sigma, sampson_distances  # noqa: E402


def test_model_matching_is_the_optimal_one_to_one_matching():
    # brute force: all n1 x n2 pair costs, max-weight matching on (radius - D)+ by scipy
    for seed in range(3):
        f1, f2, H, _ = synthetic_pair(n=40, seed=seed, noise=1.0, n_outliers_left=8, n_outliers_right=12)
        P = Problem(f1, f2, 2.0, 20.0, 0.0, 0)
        radius = 4.0
        ii, jj = np.meshgrid(np.arange(P.n1), np.arange(P.n2), indexing="ij")
        D = pair_costs(H, P.xy1, P.xy2, P.d1, P.d2, ii.ravel(), jj.ravel()).reshape(P.n1, P.n2)
        gain = np.where(D < radius, radius - D, 0.0)
        r, c = linear_sum_assignment(-gain)
        best = gain[r, c].sum()
        left, right = model_matching(P, H, radius)
        assert len(set(right.tolist())) == len(right)
        assert np.all(D[left, right] < radius)
        np.testing.assert_allclose((radius - D[left, right]).sum(), best, rtol=1e-9)


def _off(G, H, p):
    return float(np.median(np.linalg.norm(apply_homography(G, p) - apply_homography(H, p), axis=1)))


def test_ml_final_fit_is_the_gold_standard_fit_of_its_own_matching():
    f1, f2, H, gt = synthetic_pair(n=200, seed=5, noise=0.55)
    P = Problem(f1, f2, 2.0, 20.0, 0.0, 0)
    start = np.array([[1., 0, 1.0], [0, 1, -0.5], [0, 0, 1]]) @ H
    G = final_homography(P, start, 6.0, "ml")
    left, right = model_matching(P, G, 6.0)
    G2 = refine_homography(P.xy1[left], P.xy2[right], G, cost="sampson")
    assert _off(G2, G, P.xy1[left]) < 1e-6
    assert _off(G, H, f1.xy[gt[:, 0]]) < 0.1
    # the Sampson distances of its matches give back the planted noise scale: 0.55 px per coordinate
    # in image 2 only, i.e. 0.55 / sqrt(2) = 0.39 px per coordinate of both images (H is near a
    # similarity of scale 1)
    assert 0.33 < robust_sigma(sampson_distances(G, P.xy1[left], P.xy2[right])) < 0.45


def test_trimmed_ml_drops_a_biased_group_that_the_plain_fits_keep():
    # a quarter of the true pairs' right points moved 1.6 px along x: inside the 8 px matching radius,
    # beyond 3.03 robust sigmas (noise 0.25 px) -- the trimmed Gold Standard fit ignores them
    f1, f2, H, gt = synthetic_pair(n=240, seed=3, noise=0.25, n_outliers_left=10, n_outliers_right=10)
    xy2 = f2.xy.copy()
    moved = gt[: len(gt) // 4, 1]
    xy2[moved, 0] += 1.6
    f2 = Features(xy2, f2.descriptors, f2.image_shape)
    P = Problem(f1, f2, 2.0, 20.0, 0.0, 0)
    p = f1.xy[gt[:, 0]]
    off = {fit: _off(final_homography(P, H, 8.0, fit), H, p) for fit in FINAL_FITS}
    assert off["ml-trim"] < 0.1
    assert off["ml"] > 2 * off["ml-trim"] and off["lsq"] > 2 * off["ml-trim"]


def test_efm_final_fit_keeps_the_energy_run():
    f1, f2, H, gt = synthetic_pair(n=200, seed=5, noise=0.55)
    kw = _finding_seed(f1, f2)
    a = efm(f1, f2, final_refit=0, **kw)
    b = efm(f1, f2, final_refit=3.0, final_fit="ml-trim", **kw)
    np.testing.assert_array_equal(a.matches, b.matches)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.energy == b.energy and b.parameters["final_fit"] == "ml-trim" and a.parameters["final_fit"] is None
    np.testing.assert_array_equal(a.models[0], b.models[0])
    p = f1.xy[gt[:, 0]]
    assert _off(b.refined_models[0], H, p) < min(0.1, _off(a.models[0], H, p))
    with pytest.raises(InputError, match="final_fit"):
        efm(f1, f2, final_refit=2.0, final_fit="median", **KW)
