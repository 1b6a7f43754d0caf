"""Model classes for multi-model fitting, behind one protocol (:class:`fitmatch.models.base.Model`).

* ``"homography"``: :class:`~fitmatch.models.homography.HomographyModel`
* ``"fundamental"``: :class:`~fitmatch.models.fundamental.FundamentalModel`
"""

from __future__ import annotations

from fitmatch.errors import InputError
from fitmatch.models.base import Model, sample_models
from fitmatch.models.fundamental import FundamentalModel
from fitmatch.models.homography import HomographyModel

MODELS = {"homography": HomographyModel, "fundamental": FundamentalModel}


def get_model(model, name: str = "model") -> Model:
    """A :class:`Model` from a name in :data:`MODELS` (a new instance with default options) or a
    :class:`Model` instance (returned as is); ``InputError`` naming ``name`` otherwise.

    Examples
    --------
    >>> get_model("fundamental").sample_size, get_model("homography").sample_size
    (7, 4)
    """
    if isinstance(model, Model):
        return model
    if isinstance(model, str) and model in MODELS:
        return MODELS[model]()
    raise InputError(f"{name} must be one of {sorted(MODELS)} or a fitmatch.models.base.Model instance, got {model!r}")


__all__ = ["Model", "MODELS", "get_model", "sample_models", "HomographyModel", "FundamentalModel"]
