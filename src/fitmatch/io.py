"""Reading match files and data-set names; writing results for other tools.

* :func:`read_matches`: point matches from a text file (``x1 y1 x2 y2`` columns, or the
  7-column AdelaideRMF / CMP layout ``x1 y1 1 x2 y2 1 label``), an ``.npz`` archive
  (``src``/``dst``, optional ``labels``), or a data-set name such as ``adelaide:barrsmith``.
* :func:`read_pair`: a two-view data-set name (images, matches, ground truth) as a
  :class:`~fitmatch.datasets.image_pairs.ImagePair`.
* :func:`write_colmap`: a known-rotation SfM reconstruction as a COLMAP text model
  (``cameras.txt``, ``images.txt``, ``points3D.txt``) plus ``points.ply``.
* :func:`write_json` / :func:`read_json`: result documents (see :mod:`fitmatch.results`).

Every malformed input raises :class:`fitmatch.InputError` whose message starts with the
name of the argument (``MATCHES 'file.txt': ...``), so the same bad file gives the same
message from every command of the CLI.

Data-set names (they need ``FITMATCH_DATA``, see :mod:`fitmatch.datasets`):

* ``adelaide:SCENE``: an AdelaideRMF homography scene, labelled matches (0 = outlier), images;
* ``adelaidef:SCENE``: an AdelaideRMF fundamental-matrix (two-view motion) scene, likewise;
* ``cmp:PAIR`` (or ``homogr:PAIR``): a CMP homogr pair, tentative matches, images, ground-truth H;
* ``graffiti:N`` (or ``graf:N``): Oxford Graffiti 1 -> N (N = 2..6), images and H only.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fitmatch.errors import InputError
from fitmatch.results import to_jsonable

__all__ = ["Matches", "read_matches", "read_pair", "check_image", "is_dataset_name", "check_output_path", "write_json",
           "read_json", "to_jsonable", "write_colmap", "write_ply", "PAIR_SETS"]

#: data-set prefixes of :func:`read_pair` -> canonical set name
PAIR_SETS = {"adelaide": "adelaide", "adelaidermf": "adelaide", "adelaidef": "adelaidef", "cmp": "cmp",
             "homogr": "cmp", "graffiti": "graffiti", "graf": "graffiti"}

_IMAGE_MAGIC = (b"\x89PNG", b"\xff\xd8\xff", b"GIF8", b"BM", b"II*\x00", b"MM\x00*", b"P5", b"P6")


@dataclass(frozen=True)
class Matches:
    """Point matches and where they came from.

    Attributes
    ----------
    src, dst : ndarray (n, 2) float64
        Pixels in image 1 and image 2.
    labels : ndarray (n,) int64 or None
        The label column of a 7-column file or of the data set (AdelaideRMF: 0 = outlier,
        k >= 1 = structure k; CMP files: 0 = tentative match, 1 = hand-checked).
    source : str
        The file or data-set name read.
    image_1, image_2 : Path or None
        The images, when a data set names them.
    H : ndarray (3, 3) or None
        Ground-truth homography image 1 -> image 2, when the data set has one.
    """

    src: np.ndarray
    dst: np.ndarray
    labels: np.ndarray | None = None
    source: str = ""
    image_1: Path | None = None
    image_2: Path | None = None
    H: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.src)

    def label_counts(self) -> dict | None:
        """``{label: count}`` of :attr:`labels` (None without labels)."""
        if self.labels is None:
            return None
        vals, counts = np.unique(self.labels, return_counts=True)
        return {int(v): int(c) for v, c in zip(vals, counts)}


def is_dataset_name(text) -> bool:
    """True when ``text`` looks like ``SET:NAME`` with a known SET (and is not a file).

    Examples
    --------
    >>> is_dataset_name("adelaide:barrsmith"), is_dataset_name("matches.txt")
    (True, False)
    """
    t = str(text)
    if ":" not in t or Path(t).exists():
        return False
    return t.split(":", 1)[0].lower() in PAIR_SETS


def read_pair(name: str):
    """The two-view data set ``name`` (``adelaide:SCENE``, ``adelaidef:SCENE``, ``cmp:PAIR``, ``graffiti:N``).

    Returns
    -------
    fitmatch.datasets.image_pairs.ImagePair

    Raises
    ------
    InputError
        Unknown set or item (the message lists the valid ones).
    DataNotFoundError
        The data are not under ``FITMATCH_DATA``.
    """
    from fitmatch.datasets import image_pairs as ip

    text = str(name)
    prefix, _, item = text.partition(":")
    kind = PAIR_SETS.get(prefix.lower())
    if kind is None or not item:
        raise InputError(f"dataset {text!r}: expected SET:NAME with SET one of "
                         f"{sorted(set(PAIR_SETS))}, e.g. adelaide:barrsmith")
    if kind == "adelaide":
        if item not in ip.ADELAIDE_SCENES:
            raise InputError(f"dataset {text!r}: AdelaideRMF scene must be one of {list(ip.ADELAIDE_SCENES)}")
        return ip.adelaide(item)
    if kind == "adelaidef":
        if item not in ip.ADELAIDE_F_SCENES:
            raise InputError(f"dataset {text!r}: AdelaideRMF fundamental scene must be one of "
                             f"{list(ip.ADELAIDE_F_SCENES)}")
        return ip.adelaide_fundamental(item)
    if kind == "cmp":
        if item not in ip.CMP_PAIRS:
            raise InputError(f"dataset {text!r}: CMP homogr pair must be one of {list(ip.CMP_PAIRS)}")
        return ip.cmp_homogr(item)
    if item not in {str(t) for t in ip.GRAF_TARGETS}:
        raise InputError(f"dataset {text!r}: Graffiti target must be one of {list(ip.GRAF_TARGETS)}")
    return ip.oxford_graf(int(item))


def check_image(path, name: str = "IMAGE") -> Path:
    """``path`` when it names a file OpenCV can read as an image (by its header), else InputError.

    Examples
    --------
    >>> check_image("no-such.png", "IMG1")
    Traceback (most recent call last):
    ...
    fitmatch.errors.InputError: IMG1 'no-such.png': does not exist
    """
    import cv2

    p = Path(path)
    what = f"{name} {str(path)!r}"
    if not p.exists():
        raise InputError(f"{what}: does not exist")
    if not p.is_file():
        raise InputError(f"{what}: is a folder, not an image")
    if not cv2.haveImageReader(str(p)):
        raise InputError(f"{what}: not an image OpenCV can read")
    return p


def _looks_like_image(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return False
    return head.startswith(_IMAGE_MAGIC)


def _table(m: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    if m.ndim != 2 or m.shape[0] == 0:
        raise InputError(f"{what}: no match rows (shape {m.shape})")
    if not np.all(np.isfinite(m)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(m), axis=1))[0])
        raise InputError(f"{what}: row {bad + 1} has a NaN or infinite value")
    if m.shape[1] == 4:
        return m[:, 0:2].copy(), m[:, 2:4].copy(), None
    if m.shape[1] == 6 or m.shape[1] == 7:
        if not (np.all(m[:, 2] == 1) and np.all(m[:, 5] == 1)):
            raise InputError(f"{what}: {m.shape[1]} columns read as the AdelaideRMF/CMP layout "
                             f"x1 y1 1 x2 y2 1 [label], but columns 3 and 6 are not all 1")
        labels = None
        if m.shape[1] == 7:
            if not np.all(m[:, 6] == np.round(m[:, 6])):
                raise InputError(f"{what}: the label column (7th) must hold integers")
            labels = m[:, 6].astype(np.int64)
        return m[:, 0:2].copy(), m[:, 3:5].copy(), labels
    raise InputError(f"{what}: expected 4 columns (x1 y1 x2 y2) or 7 (x1 y1 1 x2 y2 1 label), "
                     f"got {m.shape[1]}")


def read_matches(source, *, name: str = "MATCHES") -> Matches:
    """Point matches from a file or a data-set name.

    Parameters
    ----------
    source : path or str
        * a text file (whitespace- or comma-separated, ``#`` comments) with 4 columns
          ``x1 y1 x2 y2`` or the AdelaideRMF/CMP layout ``x1 y1 1 x2 y2 1 label``
          (6 columns without the label);
        * an ``.npz`` archive with arrays ``src`` and ``dst`` (n, 2) and optionally
          ``labels`` (n,), or one array ``matches`` laid out as a text file;
        * a data-set name ``adelaide:SCENE`` or ``cmp:PAIR`` (see the module docstring).
    name : str
        How the argument is named in error messages.

    Returns
    -------
    Matches

    Raises
    ------
    InputError
        Missing file, an image, not an archive, wrong columns, non-finite values. The message
        starts with ``{name} '{source}':``.

    Examples
    --------
    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "m.txt")
    >>> _ = open(path, "w").write("10 20 1 11 21 1 2\\n30 40 1 33 44 1 0\\n")
    >>> m = read_matches(path)
    >>> m.src.tolist(), m.dst.tolist(), m.labels.tolist()
    ([[10.0, 20.0], [30.0, 40.0]], [[11.0, 21.0], [33.0, 44.0]], [2, 0])
    >>> read_matches(path + ".png")
    Traceback (most recent call last):
    ...
    fitmatch.errors.InputError: MATCHES '....txt.png': does not exist
    """
    text = str(source)
    what = f"{name} {text!r}"
    if is_dataset_name(text):
        pair = read_pair(text)
        if pair.matches is None:
            raise InputError(f"{what}: this data set ships images but no matches "
                             f"(give it where images are accepted, e.g. fitmatch homography {text})")
        return Matches(np.asarray(pair.matches[:, 0:2], float), np.asarray(pair.matches[:, 2:4], float),
                       pair.labels, text, pair.image_a, pair.image_b, pair.H)
    path = Path(text)
    if not path.exists():
        raise InputError(f"{what}: does not exist")
    if path.is_dir():
        raise InputError(f"{what}: is a folder, not a match file")
    if _looks_like_image(path):
        raise InputError(f"{what}: is an image, not a match file (text columns x1 y1 x2 y2, or .npz)")
    if path.suffix.lower() == ".npz":
        try:
            z = np.load(path, allow_pickle=False)
        except Exception as exc:  # numpy raises ValueError, OSError, BadZipFile, ... on non-archives
            raise InputError(f"{what}: not a numpy .npz archive ({type(exc).__name__})") from None
        with z:
            if not hasattr(z, "files"):
                raise InputError(f"{what}: a single .npy array, not an .npz archive")
            try:
                if "src" in z.files and "dst" in z.files:
                    src, dst = np.asarray(z["src"], float), np.asarray(z["dst"], float)
                    labels = np.asarray(z["labels"]) if "labels" in z.files else None
                    if src.ndim != 2 or src.shape[1] != 2 or dst.shape != src.shape:
                        raise InputError(f"{what}: src and dst must both be (n, 2), got {src.shape} and {dst.shape}")
                    if labels is not None and labels.shape != (len(src),):
                        raise InputError(f"{what}: labels must be ({len(src)},), got {labels.shape}")
                    s, d, _ = _table(np.c_[src, dst], what)
                    return Matches(s, d, None if labels is None else labels.astype(np.int64), text)
                if "matches" in z.files:
                    s, d, lab = _table(np.asarray(z["matches"], float), what)
                    return Matches(s, d, lab, text)
            except (TypeError, ValueError) as exc:
                if isinstance(exc, InputError):
                    raise
                raise InputError(f"{what}: arrays are not numeric ({exc})") from None
            raise InputError(f"{what}: .npz needs arrays 'src' and 'dst' (or 'matches'), has {z.files}")
    try:
        raw = path.read_text()
    except UnicodeDecodeError:
        raise InputError(f"{what}: binary file, not a text table of matches") from None
    rows = [ln.split("#", 1)[0].replace(",", " ").split() for ln in raw.splitlines()]
    rows = [r for r in rows if r]
    if not rows:
        raise InputError(f"{what}: no match rows")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        bad = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
        raise InputError(f"{what}: rows have different numbers of columns ({len(rows[0])} and "
                         f"{len(rows[bad])} in data row {bad + 1})")
    try:
        m = np.array(rows, dtype=float)
    except ValueError as exc:
        raise InputError(f"{what}: not a numeric table ({exc})") from None
    s, d, lab = _table(m, what)
    return Matches(s, d, lab, text)


# --------------------------------------------------------------------------- JSON
def _make_folder(folder: Path, what: str) -> None:
    """Create ``folder`` (and its parents); InputError when one of them is a regular file."""
    for a in [folder, *folder.parents]:
        if a.exists():
            if not a.is_dir():
                raise InputError(f"{what}: {str(a)!r} is a file, not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{what}: cannot create the folder ({exc.strerror})") from None


def check_output_path(path, name: str = "--out") -> Path:
    """``path`` as a Path once it is known that a file can be written there (InputError otherwise).

    The folder is created when missing; fails when a parent is a regular file, when the path
    is a folder, or when the folder is not writable.
    """
    p = Path(path)
    what = f"{name} {str(path)!r}"
    if p.is_dir():
        raise InputError(f"{what}: is a folder, expected a file name")
    parent = p.parent if str(p.parent) else Path(".")
    _make_folder(parent, what)
    existed = p.exists()
    try:  # the definitive test: open for appending (created files are removed again)
        with open(p, "a"):
            pass
    except OSError as exc:
        raise InputError(f"{what}: not writable ({exc.strerror})") from None
    if not existed:
        p.unlink()
    return p


def check_output_dir(path, name: str = "--export") -> Path:
    """``path`` as a folder that exists (created) and is writable, else InputError."""
    p = Path(path)
    what = f"{name} {str(path)!r}"
    _make_folder(p, what)
    try:
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as exc:
        raise InputError(f"{what}: not writable ({exc.strerror})") from None
    return p


def write_json(doc, path=None) -> str:
    """Write ``doc`` (made JSON-ready by :func:`to_jsonable`) to ``path``; return the text.

    ``path`` None: only return the text.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "doc.json")
    >>> _ = write_json({"H": np.eye(3), "n": np.int64(4)}, path)
    >>> read_json(path)["n"], len(read_json(path)["H"])
    (4, 3)
    """
    text = json.dumps(to_jsonable(doc), indent=2) + "\n"
    if path is not None:
        p = check_output_path(path)
        try:
            p.write_text(text)
        except OSError as exc:
            raise InputError(f"--out {str(path)!r}: {exc.strerror}") from None
    return text


def read_json(path) -> dict:
    """The JSON document in ``path`` (InputError when missing or not JSON)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"JSON {str(path)!r}: does not exist")
    try:
        return json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"JSON {str(path)!r}: not a JSON document ({exc})") from None


# --------------------------------------------------------------------------- COLMAP
def _rotmat_to_qvec(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (qw, qx, qy, qz), qw >= 0, of a rotation matrix (COLMAP's convention)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


def write_ply(path, points: np.ndarray, colors: np.ndarray | None = None) -> Path:
    """ASCII PLY of ``points`` (n, 3) with optional uint8 ``colors`` (n, 3).

    Examples
    --------
    >>> import os, tempfile
    >>> p = write_ply(os.path.join(tempfile.mkdtemp(), "p.ply"), np.zeros((2, 3)))
    >>> open(p).readline().strip()
    'ply'
    """
    X = np.asarray(points, float)
    p = Path(path)
    lines = ["ply", "format ascii 1.0", f"element vertex {len(X)}", "property float x", "property float y",
             "property float z"]
    if colors is not None:
        lines += ["property uchar red", "property uchar green", "property uchar blue"]
    lines.append("end_header")
    if colors is None:
        lines += [f"{a:.9g} {b:.9g} {c:.9g}" for a, b, c in X]
    else:
        C = np.asarray(colors, np.uint8)
        lines += [f"{a:.9g} {b:.9g} {c:.9g} {r} {g} {bb}" for (a, b, c), (r, g, bb) in zip(X, C)]
    p.write_text("\n".join(lines) + "\n")
    return p


def write_colmap(directory, K, R, translations, points, obs, inliers=None, *, image_size=None,
                 image_names=None) -> dict:
    """Write a reconstruction ``x ~ K (R X + t)`` as a COLMAP text model plus ``points.ply``.

    Parameters
    ----------
    directory : path
        Created if missing; ``cameras.txt``, ``images.txt``, ``points3D.txt`` and
        ``points.ply`` are written into it (existing files overwritten).
    K, R : ndarray (C, 3, 3)
        Calibrations and rotations world -> camera. COLMAP has no skew parameter: a camera
        with skew is written as ``PINHOLE`` without it, and its observations are mapped by
        ``K0 K^-1`` (``K0``: K without the skew), the pixels the same rays have under ``K0``;
        COLMAP's reprojection errors are then those of that frame.
    translations : ndarray (C, 3)
    points : ndarray (P, 3)
        NaN rows (points without observations) are skipped.
    obs : ndarray (M, 4)
        Rows ``(point, camera, x, y)`` in pixels (x right, y down, origin at the centre of the
        top-left pixel as in :mod:`fitmatch.datasets`; COLMAP's origin is the pixel's corner,
        so 0.5 is added).
    inliers : bool array (M,), optional
        Observations to write (default all); a point is written when it keeps >= 2.
    image_size : (width, height), optional
        Camera size in pixels (default: the extent of the observations).
    image_names : list of str, optional
        One name per camera (default ``cam0000.png``, ...).

    Returns
    -------
    dict
        ``n_images``, ``n_points``, ``n_observations``, ``mean_reprojection_error`` (px: the
        mean over points of each point's mean Euclidean reprojection error, COLMAP's figure),
        ``mean_observation_error`` (px, mean over the written observations), ``n_skewed``
        (cameras whose skew was moved into the observations) and ``files``.

    Examples
    --------
    >>> import tempfile
    >>> from fitmatch.datasets.sfm import synthetic_scene
    >>> scene, _ = synthetic_scene(3, 20, noise=0.0, seed=0)
    >>> info = write_colmap(tempfile.mkdtemp(), scene.K, scene.R, scene.t, scene.points, scene.obs)
    >>> info["n_images"], info["n_points"], bool(info["mean_reprojection_error"] < 1e-6)
    (3, 20, True)
    """
    K = np.asarray(K, float)
    R = np.asarray(R, float)
    T = np.asarray(translations, float)
    X = np.asarray(points, float)
    obs = np.asarray(obs, float)
    C = len(K)
    if K.shape != (C, 3, 3) or R.shape != (C, 3, 3) or T.shape != (C, 3):
        raise InputError(f"K, R, translations must be (C, 3, 3), (C, 3, 3), (C, 3), got {K.shape}, {R.shape}, "
                         f"{T.shape}")
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"points must be (P, 3), got {X.shape}")
    if obs.ndim != 2 or obs.shape[1] != 4:
        raise InputError(f"obs must be (M, 4) rows (point, camera, x, y), got {obs.shape}")
    inl = np.ones(len(obs), bool) if inliers is None else np.asarray(inliers, bool)
    if inl.shape != (len(obs),):
        raise InputError(f"inliers must be ({len(obs)},), got {inl.shape}")
    if image_names is not None and len(image_names) != C:
        raise InputError(f"image_names must have {C} entries, got {len(image_names)}")
    names = list(image_names) if image_names is not None else [f"cam{c:04d}.png" for c in range(C)]
    pt = obs[:, 0].astype(np.int64)
    cam = obs[:, 1].astype(np.int64)
    if len(obs) and (pt.min() < 0 or pt.max() >= len(X) or cam.min() < 0 or cam.max() >= C):
        raise InputError("obs: point or camera index out of range")
    keep = inl & np.all(np.isfinite(X[pt]), axis=1)
    n_per_pt = np.bincount(pt[keep], minlength=len(X))
    keep &= n_per_pt[pt] >= 2
    if image_size is None:
        w = int(np.ceil(obs[:, 2].max())) + 1 if len(obs) else 1
        h = int(np.ceil(obs[:, 3].max())) + 1 if len(obs) else 1
    else:
        w, h = (int(v) for v in image_size)
    d = check_output_dir(directory, "directory")
    # COLMAP has no skew: a camera with K[0, 1] != 0 is written as PINHOLE (fx, fy, cx, cy) and its
    # observations are mapped by A = K0 K^-1 (K0 = K without the skew), the image of the same
    # rays under K0; reprojection errors are then measured in that frame (A e for a pixel error e)
    Kn = K / K[:, 2:3, 2:3]
    K0 = Kn.copy()
    K0[:, 0, 1] = 0.0
    A = np.einsum("cij,cjk->cik", K0, np.linalg.inv(Kn))[:, :2, :]
    uvw = np.c_[obs[:, 2:4], np.ones(len(obs))]
    xy = np.einsum("mij,mj->mi", A[cam], uvw)  # observations in the written frame
    # cameras: one PINHOLE camera per image (fx fy cx cy)
    cam_lines = ["# Camera list with one line of data per camera:",
                 "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]", f"# Number of cameras: {C}"]
    for c in range(C):
        k = K0[c]
        cam_lines.append(f"{c + 1} PINHOLE {w} {h} {k[0, 0]:.17g} {k[1, 1]:.17g} {k[0, 2] + 0.5:.17g} "
                         f"{k[1, 2] + 0.5:.17g}")
    # point ids 1..; 2-D point index of each kept observation within its image
    kept_pts = np.flatnonzero(np.bincount(pt[keep], minlength=len(X)) > 0)
    pid = np.full(len(X), -1, np.int64)
    pid[kept_pts] = np.arange(1, len(kept_pts) + 1)
    idx2d = np.full(len(obs), -1, np.int64)
    img_lines = ["# Image list with two lines of data per image:",
                 "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
                 "#   POINTS2D[] as (X, Y, POINT3D_ID)", f"# Number of images: {C}"]
    for c in range(C):
        rows = np.flatnonzero(keep & (cam == c))
        idx2d[rows] = np.arange(len(rows))
        q = _rotmat_to_qvec(R[c])
        t = T[c]
        img_lines.append(f"{c + 1} {q[0]:.17g} {q[1]:.17g} {q[2]:.17g} {q[3]:.17g} {t[0]:.17g} {t[1]:.17g} "
                         f"{t[2]:.17g} {c + 1} {names[c]}")
        img_lines.append(" ".join(f"{xy[m, 0] + 0.5:.17g} {xy[m, 1] + 0.5:.17g} {pid[pt[m]]}" for m in rows))
    # reprojection error of the written observations (Euclidean, px)
    rows = np.flatnonzero(keep)
    Xc = np.einsum("mij,mj->mi", R[cam[rows]], X[pt[rows]]) + T[cam[rows]]
    hx = np.einsum("mij,mj->mi", K0[cam[rows]], Xc)
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.linalg.norm(hx[:, :2] / hx[:, 2:3] - xy[rows], axis=1)
    pt_err = np.zeros(len(X))
    np.add.at(pt_err, pt[rows], err)
    pt_err = pt_err / np.maximum(np.bincount(pt[rows], minlength=len(X)), 1)
    track = {p: [] for p in kept_pts.tolist()}
    for m in rows.tolist():
        track[int(pt[m])].append(f"{cam[m] + 1} {idx2d[m]}")
    pts_lines = ["# 3D point list with one line of data per point:",
                 "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
                 f"# Number of points: {len(kept_pts)}, mean track length: "
                 f"{len(rows) / max(len(kept_pts), 1):.6g}"]
    for p in kept_pts.tolist():
        x = X[p]
        pts_lines.append(f"{pid[p]} {x[0]:.17g} {x[1]:.17g} {x[2]:.17g} 128 128 128 {pt_err[p]:.17g} "
                         + " ".join(track[p]))
    files = {}
    for fname, lines in (("cameras.txt", cam_lines), ("images.txt", img_lines), ("points3D.txt", pts_lines)):
        (d / fname).write_text("\n".join(lines) + "\n")
        files[fname] = str(d / fname)
    files["points.ply"] = str(write_ply(d / "points.ply", X[kept_pts]))
    return {"n_images": C, "n_points": int(len(kept_pts)), "n_observations": int(len(rows)),
            "mean_reprojection_error": float(pt_err[kept_pts].mean()) if len(kept_pts) else float("nan"),
            "mean_observation_error": float(err.mean()) if len(err) else float("nan"),
            "n_skewed": int(np.sum(np.abs(Kn[:, 0, 1]) > 1e-9 * np.abs(Kn[:, 0, 0]))), "files": files}

