"""PEARL on synthetic multi-plane scenes with planted outliers, determinism, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from fitmatch import pearl
from fitmatch.datasets.synthetic import planted_planes
from fitmatch.errors import InputError
from fitmatch.evaluation.misclassification import misclassification


def planted_scene(seed, n_planes=3, per_plane=60, n_out=60, noise=0.5):
    """Planes occupy separate vertical strips of a 900x600 image; gross outliers anywhere."""
    return planted_planes(seed, n_planes=n_planes, per_plane=per_plane, n_outliers=n_out, noise=noise)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_planted_planes(seed):
    src, dst, truth, _ = planted_scene(seed)
    res = pearl(src, dst, threshold=6.0, label_cost=60.0, smoothness=0.5, n_proposals=150, seed=seed)
    assert len(res.models) == 3
    # 240 points, 3 planes of 60 + 60 gross outliers: a few outliers may fall within T of a plane
    # by chance and plane points with noise 0.5 px are essentially never beyond T = 6
    assert misclassification(res.labels, truth) <= 0.03
    assert res.labels.dtype == np.int64 and res.labels.min() >= -1 and res.labels.max() == 2
    tot = res.energy_trace.sum(axis=1)
    assert np.all(np.diff(tot) <= 1e-9 * tot[0])
    assert res.energy == pytest.approx(tot[-1])
    assert res.steps[0] == "init" and set(res.steps[1:]) <= {"expand", "refit"}


def test_energy_is_the_documented_energy():
    from fitmatch.problems.multi_homography import transfer_cost_matrix

    src, dst, _, _ = planted_scene(5, n_planes=2)
    T, beta, lam = 6.0, 50.0, 0.7
    res = pearl(src, dst, threshold=T, label_cost=beta, smoothness=lam, n_proposals=80, seed=3)
    D = transfer_cost_matrix(res.models, src, dst, cap=10 * T)
    d = np.where(res.labels >= 0, D[np.arange(len(src)), np.maximum(res.labels, 0)], T).sum()
    e = res.edges
    s = lam * np.sum(res.labels[e[:, 0]] != res.labels[e[:, 1]])
    assert res.energy == pytest.approx(d + s + beta * len(res.models))


def test_label_cost_and_no_smoothness_variants():
    src, dst, truth, _ = planted_scene(4, n_planes=2, per_plane=50, n_out=40)
    r0 = pearl(src, dst, threshold=6.0, label_cost=60.0, smoothness=0.0, n_proposals=100, seed=0)
    assert len(r0.models) == 2 and r0.smooth == 0.0
    assert misclassification(r0.labels, truth) <= 0.05
    # without label cost, nothing stops extra models: never fewer models, energy not higher
    r1 = pearl(src, dst, threshold=6.0, label_cost=0.0, smoothness=0.0, n_proposals=100, seed=0)
    assert len(r1.models) >= 2 and r1.label == 0.0


def test_deterministic_per_seed_and_inputs_untouched():
    src, dst, _, _ = planted_scene(8, n_planes=2, per_plane=40, n_out=20)
    s0, d0 = src.copy(), dst.copy()
    a = pearl(src, dst, n_proposals=60, seed=11)
    b = pearl(src, dst, n_proposals=60, seed=11)
    assert np.array_equal(a.labels, b.labels)
    assert all(np.array_equal(x, y) for x, y in zip(a.models, b.models))
    assert np.array_equal(a.energy_trace, b.energy_trace)
    assert np.array_equal(src, s0) and np.array_equal(dst, d0)


def test_initial_models_and_neighbors():
    src, dst, truth, Hs = planted_scene(9, n_planes=2, per_plane=40, n_out=20)
    # with the true models given and only 1 random proposal, both planes are found
    res = pearl(src, dst, threshold=6.0, label_cost=60.0, smoothness=0.0, n_proposals=1, seed=0,
                initial_models=Hs)
    assert len(res.models) == 2
    assert misclassification(res.labels, truth) <= 0.05
    chain = np.c_[np.arange(len(src) - 1), np.arange(1, len(src))]
    res = pearl(src, dst, n_proposals=50, seed=0, neighbors=chain)
    assert np.array_equal(res.edges, chain)


def test_bad_input():
    src, dst, _, _ = planted_scene(0, n_planes=1, per_plane=10, n_out=0)
    with pytest.raises(InputError, match="at least 4"):
        pearl(src[:3], dst[:3])
    bad = src.copy()
    bad[2, 1] = np.nan
    with pytest.raises(InputError, match="src"):
        pearl(bad, dst)
    with pytest.raises(InputError, match="same length"):
        pearl(src, dst[:-1])
    with pytest.raises(InputError, match="shape"):
        pearl(src[:, :1], dst)
    with pytest.raises(InputError, match="threshold"):
        pearl(src, dst, threshold=0.0)
    with pytest.raises(InputError, match="threshold"):
        pearl(src, dst, threshold=-1.0)
    with pytest.raises(InputError, match="label_cost"):
        pearl(src, dst, label_cost=-1.0)
    with pytest.raises(InputError, match="smoothness"):
        pearl(src, dst, smoothness=-0.5)
    with pytest.raises(InputError, match="n_proposals"):
        pearl(src, dst, n_proposals=-3)
    with pytest.raises(InputError, match="initial_models"):
        pearl(src, dst, initial_models=[np.eye(2)])
    with pytest.raises(InputError, match="neighbors"):
        pearl(src, dst, neighbors=[[0, 99]])
    with pytest.raises(InputError, match="seed"):
        pearl(src, dst, seed=-5)
    with pytest.raises(InputError, match="n_proposals is 0"):
        pearl(src, dst, n_proposals=0)
    with pytest.raises(InputError, match="refit"):
        pearl(src, dst, refit="l1")
    with pytest.raises(InputError, match="refit_nfev"):
        pearl(src, dst, refit_nfev=0)


def test_ste_refit_minimises_the_data_term():
    """refit="ste" re-estimates each model on PEARL's own data term: the returned model is a local
    minimum of its members' summed STE (no perturbation lowers it), lower than the squared-error
    refit's model on the same members; the energy never increases with either refit."""
    from fitmatch.geometry.homography import normalizing_transform
    from fitmatch.problems.multi_homography import transfer_cost_matrix

    rng = np.random.default_rng(3)
    src, dst, _, _ = planted_scene(9, n_planes=1, per_plane=80, n_out=30, noise=0.0)
    dst = dst.copy()
    dst[:80] += rng.laplace(0, 1.0, (80, 2))  # heavy-tailed inlier noise: L1-type and L2 fits differ
    kw = dict(threshold=12.0, label_cost=50.0, smoothness=0.0, n_proposals=60, seed=2)
    r_ste = pearl(src, dst, refit="ste", **kw)
    r_sq = pearl(src, dst, refit="squared", **kw)
    for r in (r_ste, r_sq):
        assert len(r.models) == 1
        tot = r.energy_trace.sum(axis=1)
        assert np.all(np.diff(tot) <= 1e-9 * tot[0])
    mem = r_ste.labels == 0
    H = r_ste.models[0]

    def ste(G):
        return transfer_cost_matrix([G], src[mem], dst[mem]).sum()

    e0 = ste(H)
    assert e0 < ste(r_sq.models[0])
    T1, T2 = normalizing_transform(src[mem]), normalizing_transform(dst[mem])
    Hn = T2 @ H @ np.linalg.inv(T1)
    for _ in range(30):  # small perturbations of the normalised homography (the squared-error
        dH = rng.normal(size=(3, 3)) * 1e-5 * np.abs(Hn).max()  # model fails this in 17 of 30)
        assert ste(np.linalg.inv(T2) @ (Hn + dH) @ T1) > e0 - 1e-8 * e0


def test_transfer_cost_matrix_matches_geometry_helper():
    from fitmatch.geometry.homography import symmetric_transfer_error
    from fitmatch.problems.multi_homography import transfer_cost_matrix

    rng = np.random.default_rng(0)
    src, dst = rng.uniform(0, 500, (50, 2)), rng.uniform(0, 500, (50, 2))
    Hs = [np.eye(3) + rng.normal(0, 0.05, (3, 3)) * [[1, 1, 100], [1, 1, 100], [1e-3, 1e-3, 0]] for _ in range(7)]
    Hs.append(np.zeros((3, 3)))  # singular: capped everywhere
    D = transfer_cost_matrix(Hs, src, dst, cap=1e9)
    for k in range(7):
        np.testing.assert_allclose(D[:, k], np.minimum(symmetric_transfer_error(Hs[k], src, dst), 1e9), rtol=1e-10)
    assert np.all(D[:, 7] == 1e9)
    assert np.all(transfer_cost_matrix(Hs, src, dst, cap=30.0) <= 30.0)


def test_misclassification_equals_brute_force_matching():
    import itertools

    rng = np.random.default_rng(1)
    for _ in range(40):
        n = int(rng.integers(1, 30))
        pred = rng.integers(-1, 3, n)
        truth = rng.integers(0, 4, n)
        pu, tu = np.unique(pred), np.unique(truth)
        C = [[int(np.sum((pred == a) & (truth == b))) for b in tu] for a in pu]
        if len(pu) > len(tu):  # enumerate injections of the smaller side into the larger
            C = [list(col) for col in zip(*C)]
        rows, cols = len(C), len(C[0])
        best = max(sum(C[i][j] for i, j in zip(range(rows), perm))
                   for perm in itertools.permutations(range(cols), rows))
        assert misclassification(pred, truth) == pytest.approx(1 - best / n)
    with pytest.raises(InputError):
        misclassification([0, 1], [0])
    with pytest.raises(InputError):
        misclassification([0.5, 1.0], [0, 1])


def test_cli_fit_homographies(tmp_path):
    import json

    from click.testing import CliRunner

    from fitmatch.cli import main

    src, dst, truth, _ = planted_scene(3, n_planes=2, per_plane=40, n_out=20)
    f = tmp_path / "m.txt"
    np.savetxt(f, np.c_[src, dst])
    out = tmp_path / "r.json"
    png = tmp_path / "r.png"
    r = CliRunner().invoke(main, ["fit", "homographies", str(f), "--threshold", "6", "--label-cost", "60",
                                  "--smoothness", "0.5", "--proposals", "60", "--json", str(out), "--plot", str(png)])
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    assert len(data["models"]) == 2 and len(data["labels"]) == len(src)
    assert misclassification(np.array(data["labels"]), truth) <= 0.05
    assert png.stat().st_size > 1000
    r = CliRunner().invoke(main, ["fit", "homographies", str(f), "--threshold", "0"])
    assert r.exit_code != 0 and "threshold" in r.output


def test_adelaide_smoke(data_dir):
    """One AdelaideRMF scene with the documented defaults (full evaluation: benchmarks/adelaide_pearl.py)."""
    from fitmatch.datasets.image_pairs import adelaide

    pair = adelaide("nese")
    res = pearl(pair.matches[:, :2], pair.matches[:, 2:], seed=0)
    assert len(res.models) == 2  # two planes in the ground truth
    assert misclassification(res.labels, pair.labels) < 0.05


def test_cli_help_defaults_are_pearls():
    from fitmatch.algorithms import pearl as P
    from fitmatch.cli.fit import HELP_DEFAULTS

    assert HELP_DEFAULTS == {"threshold": P.DEFAULT_THRESHOLD, "label_cost": P.DEFAULT_LABEL_COST,
                             "smoothness": P.DEFAULT_SMOOTHNESS, "n_proposals": P.DEFAULT_N_PROPOSALS}
