"""Saving and loading results: ``to_dict()`` / ``from_dict()`` for every result dataclass.

Every result type of fitmatch (:class:`~fitmatch.algorithms.kslack.KSlackResult`, the
``info`` of :func:`fitmatch.find_homography`, ``PearlResult``, ``EFMResult``, the SfM
results, ...) derives from :class:`Result`, which gives it

* ``to_dict()``: a JSON-ready dict: ``{"type": CLASS NAME, FIELD: VALUE, ...}`` with arrays
  as (nested) lists, nested results as their own dicts, NaN as ``null`` and infinities as
  the strings ``"inf"`` / ``"-inf"``;
* ``from_dict(d)``: the result back from such a dict (arrays as float64 / int64 / bool
  ndarrays, lists of matrices as lists of ndarrays);
* ``json_schema()``: the JSON Schema (draft 2020-12) of ``to_dict()``'s output.

:func:`save` / :func:`load` write and read one result (or a CLI document holding one under
``"result"``) as a JSON file.

Examples
--------
>>> import numpy as np, fitmatch
>>> from fitmatch.results import Result
>>> x = np.linspace(0, 1, 20); y = 2 * x + 1; y[3] += 5
>>> res = fitmatch.kslack(fitmatch.LineFit(x, y, eps=0.01))
>>> d = res.to_dict()
>>> d["type"], d["inliers"][3], [round(v, 3) for v in d["model"]]
('KSlackResult', False, [2.0, 1.01])
>>> back = type(res).from_dict(d)
>>> bool(np.array_equal(back.inliers, res.inliers)), back.rounds[0].objective == res.rounds[0].objective
(True, True)
>>> Result.from_dict(d).n_lps == res.n_lps     # the "type" key picks the class
True
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from fitmatch.errors import InputError

__all__ = ["Result", "to_dict", "from_dict", "to_jsonable", "json_schema", "save", "load", "registered_types", "result_class",
           "SCHEMA_VERSION"]

#: version of the layout written by ``to_dict`` (bumped when a field changes meaning)
SCHEMA_VERSION = 1

_REGISTRY: dict[str, type] = {}


def to_jsonable(value):
    """Plain Python (dict, list, float, int, str, bool, None) for numpy values and results, recursively.

    Arrays become (nested) lists, results their ``to_dict()``, NaN ``None`` and infinities the
    strings ``"inf"`` / ``"-inf"`` (strict JSON).

    Examples
    --------
    >>> to_jsonable({"a": np.arange(2), "b": np.float32(0.5), "c": float("inf")})
    {'a': [0, 1], 'b': 0.5, 'c': 'inf'}
    """
    if isinstance(value, Result):
        return value.to_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist()) if value.dtype.kind in "fc" else value.tolist()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if hasattr(value, "to_dict"):
        return to_jsonable(value.to_dict())
    return value


def _is_matrix_list(v) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(e, list) for e in v)


def _float_or_special(v):
    if v is None:
        return float("nan")
    if isinstance(v, str) and v in ("inf", "-inf"):
        return float(v)
    return v


def _array(v):
    if isinstance(v, list) and not v:
        return np.zeros(0)
    a = np.asarray(v)
    if a.dtype == object or a.dtype.kind in "US":  # nulls / "inf" strings among numbers
        a = np.asarray(_map_special(v), dtype=np.float64)
    elif a.dtype.kind == "i":
        a = a.astype(np.int64)
    return a


def _map_special(v):
    if isinstance(v, list):
        return [_map_special(e) for e in v]
    return _float_or_special(v)


def _revive(value, annotation: str):
    """A JSON value back to what a field of this (string) annotation holds."""
    if isinstance(value, dict):
        t = value.get("type")
        if isinstance(t, str) and t in _REGISTRY:
            return _REGISTRY[t].from_dict(value)
        return {k: _revive(v, "") for k, v in value.items()}
    ann = annotation.replace(" ", "")
    if "ndarray" in ann and not ann.startswith(("list", "tuple", "dict")):
        return None if value is None else _array(value)
    if ann.startswith(("list", "tuple")):
        if not isinstance(value, list):
            return value
        items = [_array(v) if _is_matrix_list(v) else _revive(v, "") for v in value]
        return tuple(items) if ann.startswith("tuple") else items
    if ann in ("float", "float|None", "None|float"):
        return _float_or_special(value) if value is not None or ann == "float" else None
    if isinstance(value, list) and ann in ("Any", "object", ""):
        return _array(value) if value and all(isinstance(e, (int, float, bool, list)) for e in value) else value
    return value


class Result:
    """Mixin of the result dataclasses: ``to_dict()``, ``from_dict()``, ``json_schema()``.

    A subclass is registered under its class name, which ``to_dict()`` writes as ``"type"``.
    """

    _result_name: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._result_name = cls.__name__
        _REGISTRY[cls.__name__] = cls

    def to_dict(self) -> dict:
        """JSON-ready dict of every field, with ``"type"`` the class name (see the module docstring)."""
        return to_dict(self)

    @classmethod
    def from_dict(cls, d: dict):
        """The result from :meth:`to_dict`'s output (the ``"type"`` key picks the class when
        called on :class:`Result` itself)."""
        return from_dict(d, cls)

    @classmethod
    def json_schema(cls) -> dict:
        """JSON Schema (draft 2020-12) of :meth:`to_dict`'s output."""
        return json_schema(cls)


def to_dict(result) -> dict:
    """``result.to_dict()`` for any result dataclass (see the module docstring).

    Examples
    --------
    >>> import numpy as np, fitmatch
    >>> x = np.linspace(0, 1, 8); y = 2 * x + 1 + 0.01 * (-1) ** np.arange(8); y[2] += 3
    >>> res = fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), k=1)
    >>> d = to_dict(res)
    >>> d["type"], from_dict(d).inliers.tolist() == res.inliers.tolist()
    ('KSlackResult', True)
    """
    if not dataclasses.is_dataclass(result) or isinstance(result, type):
        raise InputError(f"result must be a result dataclass instance, got {type(result).__name__}")
    out = {"type": type(result).__name__}
    for f in dataclasses.fields(result):
        out[f.name] = to_jsonable(getattr(result, f.name))
    return out


def from_dict(d: dict, cls: type | None = None):
    """The result object of a :func:`to_dict` dict; ``cls`` defaults to the class named by ``"type"``."""
    if not isinstance(d, dict):
        raise InputError(f"d must be a dict from to_dict(), got {type(d).__name__}")
    name = d.get("type")
    if cls is None or cls is Result:
        if name not in _REGISTRY:
            raise InputError(f"d['type'] must name a result class ({sorted(_REGISTRY)}), got {name!r}")
        cls = _REGISTRY[name]
    elif name is not None and name != cls.__name__:
        raise InputError(f"d['type'] is {name!r}, not {cls.__name__!r}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.name not in d:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise InputError(f"d has no {f.name!r} (needed by {cls.__name__})")
            continue
        ann = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        kwargs[f.name] = _revive(d[f.name], ann)
    return cls(**kwargs)


_NUMBER = {"oneOf": [{"type": "number"}, {"type": "null", "description": "NaN"},
                     {"enum": ["inf", "-inf"]}]}


def _schema_of(annotation: str) -> dict:
    ann = annotation.replace(" ", "")
    nullable = "None" in ann.split("|")
    core = "|".join(p for p in ann.split("|") if p != "None") or "None"
    if core in _REGISTRY:
        s = {"$ref": f"#/$defs/{core}"}
    elif "ndarray" in core and not core.startswith(("list", "tuple")):
        s = {"type": "array", "description": "array as nested lists (bool, int or number; NaN as null)"}
    elif core.startswith(("list", "tuple")):
        s = {"type": "array"}
    elif core.startswith("dict"):
        s = {"type": "object"}
    elif core == "float":
        s = dict(_NUMBER)
    elif core == "int":
        s = {"type": "integer"}
    elif core == "bool":
        s = {"type": "boolean"}
    elif core == "str":
        s = {"type": "string"}
    else:
        s = {}
    if nullable and s:
        s = {"anyOf": [s, {"type": "null"}]}
    return s


def json_schema(cls: type) -> dict:
    """JSON Schema (draft 2020-12) of ``cls.to_dict()``'s output.

    Examples
    --------
    >>> from fitmatch.algorithms.kslack import KSlackResult
    >>> s = json_schema(KSlackResult)
    >>> s["properties"]["type"], s["properties"]["n_lps"], "inliers" in s["required"]
    ({'const': 'KSlackResult'}, {'type': 'integer'}, True)
    """
    out = _object_schema(cls)
    defs, todo = {}, [r for r in _refs(out)]
    while todo:
        name = todo.pop()
        if name in defs or name == cls.__name__:
            continue
        defs[name] = _object_schema(_REGISTRY[name])
        todo.extend(_refs(defs[name]))
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema", **out}
    if defs:
        out["$defs"] = defs
    return out


def _object_schema(cls: type) -> dict:
    props = {"type": {"const": cls.__name__}}
    required = ["type"]
    for f in dataclasses.fields(cls):
        ann = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        props[f.name] = _schema_of(ann)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            required.append(f.name)
    doc = (cls.__doc__ or "").strip().splitlines()
    return {"title": cls.__name__, "description": doc[0] if doc else "", "type": "object", "properties": props,
            "required": required}


def _refs(schema) -> list[str]:
    if isinstance(schema, dict):
        own = [schema["$ref"].rsplit("/", 1)[1]] if "$ref" in schema else []
        return own + [r for v in schema.values() for r in _refs(v)]
    if isinstance(schema, list):
        return [r for v in schema for r in _refs(v)]
    return []


def registered_types() -> list[str]:
    """Names of the result classes imported so far."""
    return sorted(_REGISTRY)


def result_class(name: str) -> type:
    """The result class registered under ``name`` (InputError when none is)."""
    if name not in _REGISTRY:
        raise InputError(f"name must be one of the result classes {sorted(_REGISTRY)}, got {name!r}")
    return _REGISTRY[name]


def save(result, path) -> Path:
    """Write ``result.to_dict()`` (or a dict) as JSON to ``path`` (folders created); :func:`load`
    reads it back.

    Examples
    --------
    >>> import os, tempfile, numpy as np, fitmatch
    >>> x = np.arange(6.0); y = 2 * x + 0.01 * (-1) ** np.arange(6)
    >>> res = fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), k=1)
    >>> path = save(res, os.path.join(tempfile.mkdtemp(), "res.json"))
    >>> bool(np.allclose(load(path).model, res.model))
    True
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(to_jsonable(result), indent=2) + "\n")
    return p


def load(path) -> Any:
    """The result saved in ``path`` by :func:`save` or by the CLI (its ``"result"`` entry).

    The module defining the result's class must have been imported (it is when the function
    that returns it was called; otherwise import it first, e.g. ``fitmatch.KSlackResult``).
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"path {str(path)!r}: does not exist")
    try:
        doc = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"path {str(path)!r}: not a JSON document ({exc})") from None
    if isinstance(doc, dict) and "type" not in doc and isinstance(doc.get("result"), dict):
        doc = doc["result"]
    return from_dict(doc)


def dumps(result) -> str:
    """``json.dumps(result.to_dict())``."""
    return json.dumps(to_dict(result))
