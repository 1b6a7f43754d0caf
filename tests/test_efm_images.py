import numpy as np
import pytest

from fitmatch import InputError, efm, efm_images
from fitmatch.algorithms.efm.final_refit import final_homography
from fitmatch.algorithms.efm.images import view_model_result
from fitmatch.algorithms.efm.problem import Problem
from fitmatch.datasets.synthetic import synthetic_pair
from fitmatch.geometry.homography import apply_homography


def test_view_model_result_polishes_a_rough_model_onto_the_plane():
    # beta too high for the plane: EFM returns no model; stage 3 returns the polished plane anyway
    f1, f2, H, gt = synthetic_pair(n=120, seed=6)
    res = efm(f1, f2, label_cost=1e4, seed=0, variant="efm1", n_proposals=50, restarts=1, polish_proposals=0)
    assert not res.models
    rough = np.array([[1.0, 0, 3.0], [0, 1, -2.0], [0, 0, 1]]) @ H          # 3.6 px off
    out = view_model_result(res, f1, f2, rough)
    assert len(out.models) == 1 and len(out.matches) >= 0.9 * len(gt)
    found = {tuple(x) for x in out.matches.tolist()}
    assert sum(tuple(x) in found for x in gt.tolist()) >= 0.9 * len(gt)
    p = f1.xy[gt[:, 0]]
    assert np.median(np.linalg.norm(apply_homography(out.models[0], p) - apply_homography(H, p), axis=1)) < 0.3
    # its energy is E1 of that state: above the empty state's by (beta - saving)
    assert out.energy > res.energy and out.energy_trace[-1]["step"] == "view model"
    np.testing.assert_array_equal(out.labels, 0)
    # its refined model is the run's final refit (final_refit=2, "ml") of the polished model
    P = Problem(f1, f2, 2.0, 0.0, 0.0, 0)
    np.testing.assert_array_equal(out.refined_models[0], final_homography(P, out.models[0], 4.0, "ml"))
    assert out.main_model is out.refined_models[0]
    assert np.median(np.linalg.norm(apply_homography(out.main_model, p) - apply_homography(H, p), axis=1)) < 0.3


def test_efm_images_bad_input():
    img = np.zeros((64, 64), np.uint8)
    with pytest.raises(InputError, match="views"):
        efm_images(img, img, views="sometimes")
    with pytest.raises(InputError, match="proposals"):
        efm_images(img, img, proposals=[np.eye(3)])
