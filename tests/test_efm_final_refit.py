import numpy as np

from fitmatch import efm
from fitmatch.datasets.synthetic import synthetic_pair
from fitmatch.geometry.homography import apply_homography

KW = dict(threshold=2.0, label_cost=80.0, seed=0, variant="efm1", n_proposals=50, restarts=1, polish_proposals=0)


def _map_error(G, H, p):
    return float(np.median(np.linalg.norm(apply_homography(G, p) - apply_homography(H, p), axis=1)))


def test_final_refit_keeps_the_energy_run_and_uses_the_wider_matching():
    # noise 0.55 px per coordinate: many true pairs have a symmetric transfer error near T = 2, so the
    # matches within T are a truncated sample; the wide refit sees (nearly) all of them
    f1, f2, H, gt = synthetic_pair(n=200, seed=5, noise=0.55)
    a = efm(f1, f2, **KW)
    b = efm(f1, f2, final_refit=2.0, **KW)
    np.testing.assert_array_equal(a.matches, b.matches)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.energy == b.energy and b.timings["final_refit"] > 0
    assert len(a.models) == len(b.models) == 1
    np.testing.assert_array_equal(a.models[0], b.energy_models[0])
    np.testing.assert_array_equal(a.models[0], a.energy_models[0])
    p = f1.xy[gt[:, 0]]
    assert _map_error(b.models[0], H, p) < _map_error(a.models[0], H, p)
    assert _map_error(b.models[0], H, p) < 0.1
