import numpy as np
import pytest

from fitmatch.datasets import image_pairs
from fitmatch.errors import DataNotFoundError
from fitmatch.geometry.homography import transfer_error


def test_missing_data_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("FITMATCH_DATA", str(tmp_path))
    with pytest.raises(DataNotFoundError, match="oxford_graf"):
        image_pairs.oxford_graf(3)


@pytest.mark.parametrize("name", image_pairs.CMP_PAIRS)
def test_cmp_ground_truth_maps_a_to_b(data_dir, name):
    pair = image_pairs.cmp_homogr(name)
    g = pair.gt_points
    assert len(g) >= 4 and len(pair.matches) > 20
    assert np.max(transfer_error(pair.H, g[:, :2], g[:, 2:])) < 0.05


def test_graf_h_agrees_with_cmp(data_dir):
    graf = image_pairs.oxford_graf(3)
    cmp = image_pairs.cmp_homogr("graf")
    g = cmp.gt_points
    assert np.max(transfer_error(graf.H, g[:, :2], g[:, 2:])) < 2.5


def test_adelaide_counts(data_dir):
    s = image_pairs.adelaide("unihouse")
    assert s.matches.shape == (2084, 4)
    assert np.bincount(s.labels).tolist() == [345, 500, 87, 496, 500, 156]
