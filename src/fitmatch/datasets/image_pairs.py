"""Two-view data: Oxford Graffiti, CMP homogr (Lebeda/Matas), AdelaideRMF (homography and
fundamental-matrix sets), Keble.

All coordinates are pixels of the stored images; every homography returned maps image A
(the first image) to image B, OpenCV's convention, whatever the source file stores.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fitmatch.datasets import require
from fitmatch.errors import DataNotFoundError

CMP_PAIRS = ("Boston", "BostonLib", "BruggeSquare", "BruggeTower", "LePoint1", "LePoint3", "boat", "graf")
ADELAIDE_SCENES = ("barrsmith", "bonython", "elderhalla", "johnssona", "johnssonb", "ladysymon",
                   "library", "napiera", "nese", "oldclassicswing", "unihouse")
ADELAIDE_F_SCENES = ("biscuit", "biscuitbook", "boardgame", "book", "breadcartoychips", "breadcube",
                     "breadcubechips", "breadtoycar", "carchipscube", "cubechips", "toycubecar")
GRAF_TARGETS = (2, 3, 4, 5, 6)


@dataclass(frozen=True)
class ImagePair:
    """One two-view data item.

    Attributes
    ----------
    name : str
    image_a, image_b : Path
    H : ndarray (3, 3) or None
        Ground-truth homography A -> B where the source has one.
    matches : ndarray (n, 4) or None
        Tentative matches ``xA yA xB yB`` shipped with the source (not our own SIFT).
    gt_points : ndarray (k, 4) or None
        Hand-checked correspondences ``xA yA xB yB`` (CMP flag 1).
    labels : ndarray (n,) int or None
        AdelaideRMF structure labels of ``matches`` (0 = outlier).
    """

    name: str
    image_a: Path
    image_b: Path
    H: np.ndarray | None = None
    matches: np.ndarray | None = None
    gt_points: np.ndarray | None = None
    labels: np.ndarray | None = None


def _existing(folder: Path, stem: str) -> Path:
    for ext in (".png", ".jpg", ".ppm"):
        p = folder / f"{stem}{ext}"
        if p.exists():
            return p
    raise DataNotFoundError(f"no image {stem}.(png|jpg|ppm) in {folder}")


def oxford_graf(target: int = 3) -> ImagePair:
    """Oxford Graffiti img1 -> img``target`` (2..6) with ground truth ``H1to{target}p``.

    Examples
    --------
    >>> pair = oxford_graf(3)                     # needs FITMATCH_DATA  # doctest: +SKIP
    >>> pair.name, pair.H.shape                   # doctest: +SKIP
    ('graf1-3', (3, 3))
    """
    if target not in GRAF_TARGETS:
        raise ValueError(f"target must be one of {GRAF_TARGETS}, got {target!r}")
    d = require("oxford_graf")
    return ImagePair(name=f"graf1-{target}", image_a=d / "img1.png", image_b=d / f"img{target}.png",
                     H=np.loadtxt(d / f"H1to{target}p"))


def cmp_homogr(name: str) -> ImagePair:
    """A CMP homogr pair; ``H`` is the inverse of the stored B->A model, so it maps A -> B.

    Examples
    --------
    >>> pair = cmp_homogr("Boston")               # needs FITMATCH_DATA  # doctest: +SKIP
    >>> pair.matches.shape[1], pair.gt_points.shape[1]   # doctest: +SKIP
    (4, 4)
    """
    if name not in CMP_PAIRS:
        raise ValueError(f"name must be one of {CMP_PAIRS}, got {name!r}")
    d = require("homogr_lebeda_matas")
    pts = np.loadtxt(d / f"{name}_pts.txt")
    M = np.loadtxt(d / f"{name}_model.txt")  # x_A ~ M x_B
    H = np.linalg.inv(M)
    H = H / H[2, 2]
    flag = pts[:, 6].astype(int)
    xy = pts[:, [0, 1, 3, 4]]
    return ImagePair(name=name, image_a=_existing(d, f"{name}A"), image_b=_existing(d, f"{name}B"),
                     H=H, matches=xy[flag == 0], gt_points=xy[flag == 1])


def adelaide(scene: str) -> ImagePair:
    """An AdelaideRMF homography scene with its labelled matches (johnssona uses the
    johnssonb images, whose frame its coordinates are in; see PROVENANCE.md).

    Examples
    --------
    >>> pair = adelaide("oldclassicswing")        # needs FITMATCH_DATA  # doctest: +SKIP
    >>> pair.matches.shape[1], sorted(set(pair.labels.tolist()))   # doctest: +SKIP
    (4, [0, 1, 2])
    """
    if scene not in ADELAIDE_SCENES:
        raise ValueError(f"scene must be one of {ADELAIDE_SCENES}, got {scene!r}")
    d = require("adelaidermf_homography")
    pts = np.loadtxt(d / f"{scene}_pts.txt")
    img_stem = "johnssonb" if scene == "johnssona" else scene
    return ImagePair(name=scene, image_a=_existing(d, f"{img_stem}A"), image_b=_existing(d, f"{img_stem}B"),
                     matches=pts[:, [0, 1, 3, 4]], labels=pts[:, 6].astype(np.int64))


def adelaide_fundamental(scene: str) -> ImagePair:
    """An AdelaideRMF fundamental-matrix (two-view motion) scene with its labelled matches
    (``labels``: 0 = gross outlier, k >= 1 = the k-th rigid motion; see PROVENANCE.md)."""
    if scene not in ADELAIDE_F_SCENES:
        raise ValueError(f"scene must be one of {ADELAIDE_F_SCENES}, got {scene!r}")
    d = require("adelaidermf_fundamental")
    pts = np.loadtxt(d / f"{scene}_pts.txt")
    return ImagePair(name=scene, image_a=_existing(d, f"{scene}A"), image_b=_existing(d, f"{scene}B"),
                     matches=pts[:, [0, 1, 3, 4]], labels=pts[:, 6].astype(np.int64))


def keble(a: str = "a", b: str = "b") -> ImagePair:
    """VGG Keble College images (no matches or ground truth ship with them).

    Examples
    --------
    >>> pair = keble("a", "b")                    # needs FITMATCH_DATA  # doctest: +SKIP
    >>> pair.image_a.name                         # doctest: +SKIP
    'keble_a.jpg'
    """
    d = require("vgg_keble")
    return ImagePair(name=f"keble_{a}{b}", image_a=d / f"keble_{a}.jpg", image_b=d / f"keble_{b}.jpg")
