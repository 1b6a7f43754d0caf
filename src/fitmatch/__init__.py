"""fitmatch: robust geometric model fitting for multi-view computer vision.

Two published methods and what is built on them:

* K-slack outlier removal (Yu, Eriksson, Chin, Suter, CVPR 2011): :func:`kslack`
  on a problem such as :class:`LineFit`, :class:`Homography`, :class:`KnownRotationSfM`
  or :class:`Triangulation`; :func:`find_homography` for an OpenCV-shaped robust estimator.
* Joint fitting & matching (Isack & Boykov, 2014): :func:`detect`, :func:`pearl`, :func:`efm`;
  :func:`view_proposals` (affine view simulation) for wide viewpoints.

Public names are imported lazily so that ``import fitmatch`` stays cheap (numba kernels
compile only when an engine is first used).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "kslack": "fitmatch.algorithms.kslack",
    "KSlackResult": "fitmatch.algorithms.kslack",
    "LineFit": "fitmatch.problems.line",
    "Homography": "fitmatch.problems.homography",
    "KnownRotationSfM": "fitmatch.problems.sfm",
    "Triangulation": "fitmatch.problems.triangulation",
    "find_homography": "fitmatch.algorithms.robust_homography",
    "pearl": "fitmatch.algorithms.pearl",
    "efm": "fitmatch.algorithms.efm",
    "efm_images": "fitmatch.algorithms.efm.images",
    "detect": "fitmatch.features",
    "view_proposals": "fitmatch.algorithms.view_proposals",
    "detect_affine": "fitmatch.algorithms.view_proposals",
    "Features": "fitmatch.features",
    "InputError": "fitmatch.errors",
    "SolverError": "fitmatch.errors",
    "DataNotFoundError": "fitmatch.errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


# public submodules, imported on first attribute access (``fitmatch.io.read_matches``)
_SUBMODULES = ("io", "results")


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f"fitmatch.{name}")
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'fitmatch' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__ + list(_SUBMODULES)
