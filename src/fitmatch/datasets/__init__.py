"""Loaders for the third-party data in ``FITMATCH_DATA`` (default: ``../shared/data``).

Nothing here is shipped with fitmatch; :func:`data_root` finds the folder and
:func:`require` raises :class:`fitmatch.errors.DataNotFoundError` with a clear message
when a data set is absent. One module per source format.
"""

from __future__ import annotations

import os
from pathlib import Path

from fitmatch.errors import DataNotFoundError

ENV_VAR = "FITMATCH_DATA"


def _candidates() -> list[Path]:
    out = []
    here = Path(__file__).resolve()
    for base in [Path.cwd().resolve(), *Path.cwd().resolve().parents, *here.parents]:
        out.append(base / "shared" / "data")
        out.append(base.parent / "shared" / "data")
    return out


def data_root() -> Path | None:
    """The data folder: ``$FITMATCH_DATA`` if set, else the first ``shared/data`` found beside
    the working directory or the package (``../shared/data`` of a checkout). ``None`` if none.

    Examples
    --------
    >>> import os
    >>> root = data_root()
    >>> root is None or root.is_dir()
    True
    """
    env = os.environ.get(ENV_VAR)
    if env:
        p = Path(env).expanduser()
        return p if p.is_dir() else None
    for c in _candidates():
        if c.is_dir():
            return c
    return None


def require(subdir: str) -> Path:
    """Path of data set ``subdir`` (e.g. ``"oxford_graf"``), or DataNotFoundError.

    Examples
    --------
    >>> try:
    ...     require("no_such_set")
    ... except DataNotFoundError as exc:
    ...     print(type(exc).__name__)
    DataNotFoundError
    """
    root = data_root()
    if root is None:
        env = os.environ.get(ENV_VAR)
        where = f"{ENV_VAR}={env!r} is not a folder" if env else \
            f"no shared/data folder found and {ENV_VAR} is not set"
        raise DataNotFoundError(f"data set {subdir!r} not available: {where}")
    p = root / subdir
    if not p.is_dir():
        raise DataNotFoundError(f"data set {subdir!r} not found under {root}")
    return p
