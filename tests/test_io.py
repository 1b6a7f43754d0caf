"""fitmatch.io: match files in every documented layout, data-set names, COLMAP export read by pycolmap."""

from __future__ import annotations

import numpy as np
import pytest

from fitmatch.errors import InputError
from fitmatch.io import check_output_path, read_matches, write_colmap


def _pts(n=6, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 500, (n, 2)), rng.uniform(0, 500, (n, 2)), rng.integers(0, 3, n)


def test_text_layouts_give_the_same_matches(tmp_path):
    src, dst, lab = _pts()
    one = np.ones((len(src), 1))
    layouts = {
        "four.txt": (np.c_[src, dst], None),
        "six.txt": (np.c_[src, one, dst, one], None),
        "seven.txt": (np.c_[src, one, dst, one, lab], lab),
    }
    for name, (table, labels) in layouts.items():
        np.savetxt(tmp_path / name, table, header="a comment line")
        m = read_matches(tmp_path / name)
        np.testing.assert_allclose(m.src, src, rtol=1e-15, atol=1e-12)
        np.testing.assert_allclose(m.dst, dst, rtol=1e-15, atol=1e-12)
        if labels is None:
            assert m.labels is None
        else:
            assert m.labels.dtype == np.int64 and np.array_equal(m.labels, labels)
            assert m.label_counts() == {int(v): int((labels == v).sum()) for v in np.unique(labels)}
    # comma-separated with trailing comments
    (tmp_path / "c.csv").write_text("\n".join(",".join(repr(float(v)) for v in r) + "  # row" for r in np.c_[src, dst]))
    np.testing.assert_array_equal(read_matches(tmp_path / "c.csv").dst, dst)


def test_npz_layouts(tmp_path):
    src, dst, lab = _pts()
    np.savez(tmp_path / "a.npz", src=src, dst=dst, labels=lab)
    m = read_matches(tmp_path / "a.npz")
    assert np.array_equal(m.src, src) and np.array_equal(m.dst, dst) and np.array_equal(m.labels, lab)
    np.savez(tmp_path / "b.npz", matches=np.c_[src, dst])
    assert np.array_equal(read_matches(tmp_path / "b.npz").dst, dst)


@pytest.mark.parametrize("content, message", [
    (b"\x89PNG\r\n\x1a\n" + b"\0" * 40, "is an image"),
    (b"\xff\xd8\xff\xe0" + b"\0" * 40, "is an image"),
    (b"1 2 3\n4 5 6\n", "expected 4 columns"),
    (b"1 2 3 4 5\n", "expected 4 columns"),
    (b"1 2 3 4\n1 2 3\n", "different numbers of columns"),
    (b"1 2 a 4\n", "not a numeric table"),
    (b"1 2 nan 4\n", "NaN or infinite"),
    (b"1 2 7 4 5 1 0\n", "columns 3 and 6 are not all 1"),
    (b"1 2 1 4 5 1 0.5\n", "label column"),
    (b"# only a comment\n", "no match rows"),
    (b"\xfe\xff\x00\x81\x92", "binary file"),
])
def test_bad_text_files_name_the_argument(tmp_path, content, message):
    p = tmp_path / "m.txt"
    p.write_bytes(content)
    with pytest.raises(InputError, match=message) as e:
        read_matches(p)
    assert str(e.value).startswith(f"MATCHES {str(p)!r}: ")


def test_bad_files_and_names(tmp_path):
    fake = tmp_path / "fake.npz"
    fake.write_text("1 2 3 4\n")
    with pytest.raises(InputError, match="not a numpy .npz archive"):
        read_matches(fake)
    np.savez(tmp_path / "w.npz", x=np.zeros(3))
    with pytest.raises(InputError, match="needs arrays 'src' and 'dst'"):
        read_matches(tmp_path / "w.npz")
    np.savez(tmp_path / "s.npz", src=np.zeros((3, 2)), dst=np.zeros((4, 2)))
    with pytest.raises(InputError, match="must both be"):
        read_matches(tmp_path / "s.npz")
    with pytest.raises(InputError, match="does not exist"):
        read_matches(tmp_path / "missing.txt")
    with pytest.raises(InputError, match="is a folder"):
        read_matches(tmp_path)
    with pytest.raises(InputError, match="AdelaideRMF scene must be one of"):
        read_matches("adelaide:nope")
    with pytest.raises(InputError, match="DATA 'x.txt': does not exist"):
        read_matches("x.txt", name="DATA")


def test_check_output_path(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file, not a folder"):
        check_output_path(tmp_path / "file" / "out.json")
    with pytest.raises(InputError, match="is a folder"):
        check_output_path(tmp_path)
    p = check_output_path(tmp_path / "new" / "deeper" / "o.json")
    assert p.parent.is_dir() and not p.exists()  # the probe file is removed again


@pytest.mark.realdata
def test_dataset_names_match_the_loaders(data_dir):
    from fitmatch.datasets.image_pairs import adelaide, cmp_homogr

    m = read_matches("adelaide:barrsmith")
    pair = adelaide("barrsmith")
    assert np.array_equal(m.src, pair.matches[:, :2]) and np.array_equal(m.labels, pair.labels)
    assert m.image_1 == pair.image_a and m.label_counts()[0] == int((pair.labels == 0).sum())
    # the shipped 7-column file gives the same matches and labels as the data-set name
    f = read_matches(data_dir / "adelaidermf_homography" / "barrsmith_pts.txt")
    assert np.array_equal(f.src, m.src) and np.array_equal(f.dst, m.dst) and np.array_equal(f.labels, m.labels)
    from fitmatch.datasets.image_pairs import adelaide_fundamental

    f2 = read_matches("adelaidef:breadcube")
    assert np.array_equal(f2.labels, adelaide_fundamental("breadcube").labels) and f2.image_2 is not None
    c = read_matches("cmp:graf")
    assert np.array_equal(c.dst, cmp_homogr("graf").matches[:, 2:]) and c.H is not None
    with pytest.raises(InputError, match="ships images but no matches"):
        read_matches("graffiti:3")


# --------------------------------------------------------------------------- COLMAP
def _pycolmap_errors(rec):
    """Per-observation Euclidean reprojection errors computed by pycolmap's own camera model."""
    errs = []
    for img in rec.images.values():
        for p2 in img.points2D:
            if p2.has_point3D():
                uv = img.project_point(rec.points3D[p2.point3D_id].xyz)
                errs.append(np.linalg.norm(np.asarray(uv) - np.asarray(p2.xy)))
    return np.array(errs)


def test_colmap_export_read_by_pycolmap(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    from fitmatch.datasets.sfm import synthetic_scene

    scene, _ = synthetic_scene(5, 40, noise=0.7, seed=3)
    rng = np.random.default_rng(0)
    inl = rng.uniform(size=scene.n_obs) > 0.15       # drop some observations: only inliers are written
    info = write_colmap(tmp_path, scene.K, scene.R, scene.t, scene.points, scene.obs, inl)
    for f in ("cameras.txt", "images.txt", "points3D.txt", "points.ply"):
        assert (tmp_path / f).stat().st_size > 0
    pt = scene.obs[:, 0].astype(int)
    n_kept = np.bincount(pt[inl], minlength=scene.n_points)
    written = inl & (n_kept[pt] >= 2)
    rec = pycolmap.Reconstruction(str(tmp_path))
    assert rec.num_reg_images() == scene.n_cameras
    assert rec.num_points3D() == int((n_kept >= 2).sum()) == info["n_points"]
    assert sum(len(p.track.elements) for p in rec.points3D.values()) == int(written.sum())
    # our errors, from the data set's own projection, against pycolmap's
    uv, _ = scene.project()
    ours = np.linalg.norm(uv - scene.obs[:, 2:4], axis=1)[written]
    theirs = _pycolmap_errors(rec)
    assert len(theirs) == len(ours) and abs(theirs.mean() - ours.mean()) < 1e-6
    assert abs(info["mean_observation_error"] - ours.mean()) < 1e-9
    rec.update_point_3d_errors()
    assert abs(rec.compute_mean_reprojection_error() - info["mean_reprojection_error"]) < 1e-6
    ply = (tmp_path / "points.ply").read_text().splitlines()
    assert f"element vertex {info['n_points']}" in ply and len(ply) == ply.index("end_header") + 1 + info["n_points"]


@pytest.mark.realdata
@pytest.mark.parametrize("name", ["merton_college_1", "model_house"])
def test_colmap_export_of_reference_reconstructions(data_dir, tmp_path, name):
    """The shipped reference reconstructions: pycolmap's errors equal the data set's own (Merton: no
    skew, pixel errors; Model House: skewed cameras, errors A e in the skew-free frame)."""
    pycolmap = pytest.importorskip("pycolmap")
    from fitmatch.datasets import sfm

    d = sfm.load(name)
    info = write_colmap(tmp_path, d.K, d.R, d.t, d.points, d.obs, image_size=d.image_size)
    rec = pycolmap.Reconstruction(str(tmp_path))
    assert rec.num_reg_images() == d.n_cameras and rec.num_points3D() == info["n_points"]
    uv, _ = d.project()
    pt = d.obs[:, 0].astype(int)
    cam = d.obs[:, 1].astype(int)
    written = (np.bincount(pt, minlength=d.n_points) >= 2)[pt]
    skew = d.K[cam, 0, 1] / d.K[cam, 2, 2]
    fy = d.K[cam, 1, 1] / d.K[cam, 2, 2]
    e = uv - d.obs[:, 2:4]
    e[:, 0] -= skew / fy * e[:, 1]  # A = K0 K^-1 = [[1, -s/fy], [0, 1]] on a pixel difference
    ours = np.linalg.norm(e, axis=1)[written]
    assert (info["n_skewed"] > 0) == (name == "model_house")
    assert abs(_pycolmap_errors(rec).mean() - ours.mean()) < 1e-6


def test_colmap_bad_input(tmp_path):
    with pytest.raises(InputError, match="obs must be"):
        write_colmap(tmp_path, np.eye(3)[None], np.eye(3)[None], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((2, 3)))
    (tmp_path / "f").write_text("")
    with pytest.raises(InputError, match="is a file"):
        write_colmap(tmp_path / "f", np.eye(3)[None], np.eye(3)[None], np.zeros((1, 3)), np.zeros((1, 3)),
                     np.zeros((0, 4)))
