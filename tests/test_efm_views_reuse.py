"""The view stages of efm_images reuse work already done, with unchanged results.

* ``efm(..., proposals=..., proposal_run_only=True)`` makes only the proposals' run: with the
  plain call's result, the lower energy of the two is exactly the full call with proposals.
* ``detect_affine(..., above_tilt=t)`` simulates only the views above tilt ``t``: joined with the
  views up to ``t`` they are the features of all views.
"""

import numpy as np
import pytest

import fitmatch
from fitmatch.algorithms.view_proposals import detect_affine, join_features
from fitmatch.datasets.synthetic import synthetic_pair, textured_plane_pair
from fitmatch.errors import InputError


@pytest.mark.parametrize("repeated", [0, 120])
def test_proposal_run_only_with_plain_result_is_the_full_call(repeated):
    f1, f2, H, _ = synthetic_pair(seed=1, repeated=repeated)
    G = H @ np.array([[1.0, 0.002, 1.5], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]])  # a nearby proposal
    full = fitmatch.efm(f1, f2, seed=0, proposals=[G], restarts=2)
    plain = fitmatch.efm(f1, f2, seed=0, restarts=2)
    only = fitmatch.efm(f1, f2, seed=0, proposals=[G], restarts=2, proposal_run_only=True)
    # the full call is the plain call's runs followed by the proposals' run, each unchanged
    assert full.restart_energies == plain.restart_energies + only.restart_energies
    chosen = only if only.energy < plain.energy else plain
    assert chosen.energy == full.energy
    assert np.array_equal(chosen.matches, full.matches) and np.array_equal(chosen.labels, full.labels)
    assert all(np.array_equal(a, b) for a, b in zip(chosen.models, full.models))
    assert all(np.array_equal(a, b) for a, b in zip(chosen.refined_models, full.refined_models))
    assert only.parameters["label_cost"] == full.parameters["label_cost"]  # β of the full call


def test_proposal_run_only_needs_proposals():
    f1, f2, _, _ = synthetic_pair(n=60, seed=0)
    with pytest.raises(InputError, match="proposal_run_only"):
        fitmatch.efm(f1, f2, proposal_run_only=True)


def test_detect_affine_above_tilt_joins_to_all_views():
    img, _, _ = textured_plane_pair(seed=0, shape=(120, 160))
    low = detect_affine(img, 2.0, max_features=60)
    high = detect_affine(img, 4.0, max_features=60, above_tilt=2.0)
    every = detect_affine(img, 4.0, max_features=60)
    joined = join_features(low, high)
    assert len(low) > 0 and len(high) > 0 and len(joined) == len(every) == len(low) + len(high)
    assert np.array_equal(joined.xy, every.xy)
    assert np.array_equal(joined.descriptors, every.descriptors)
    # above the largest tilt there is no view left
    assert len(detect_affine(img, 2.0, max_features=60, above_tilt=2.0)) == 0


def test_efm_images_stops_at_the_first_tilt_level_that_gives_a_model():
    from fitmatch import efm_images
    from fitmatch.algorithms.efm.images import view_tilt_levels
    from fitmatch.geometry.homography import apply_homography

    assert view_tilt_levels(4.0) == pytest.approx([2 ** 0.5, 2.0, 2 ** 1.5, 4.0])
    img1, img2, H = textured_plane_pair(seed=0, shape=(200, 260), tilt_deg=40)
    r = efm_images(img1, img2, seed=0, views="always", view_features=200, restarts=1)
    assert r.policy == "views" and r.view_tilt == pytest.approx(2 ** 0.5)
    # its proposals are those of the first level's views alone (the image and tilt √2)
    assert r.view_proposals.n_features == (len(detect_affine(img1, 2 ** 0.5, max_features=200)),
                                           len(detect_affine(img2, 2 ** 0.5, max_features=200)))
    p = r.f1.xy
    assert np.median(np.linalg.norm(apply_homography(r.result.main_model, p) - apply_homography(H, p), axis=1)) < 0.5
