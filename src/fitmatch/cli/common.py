"""Helpers shared by the CLI commands: reading match files, writing JSON, progress."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np


def read_matches(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``x1 y1 x2 y2`` columns from a text file (whitespace or comma separated,
    ``#`` comments) or an ``.npz`` with ``src``/``dst`` or ``matches`` arrays."""
    path = Path(path)
    if not path.is_file():
        raise click.BadParameter(f"{str(path)!r} does not exist", param_hint="MATCHES")
    if path.suffix == ".npz":
        with np.load(path) as z:
            if "src" in z and "dst" in z:
                return np.asarray(z["src"], float), np.asarray(z["dst"], float)
            if "matches" in z:
                m = np.asarray(z["matches"], float)
            else:
                raise click.BadParameter(f"{path}: .npz needs 'src' and 'dst' or 'matches'", param_hint="MATCHES")
    else:
        text = path.read_text().replace(",", " ")
        rows = [ln.split() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        try:
            m = np.array(rows, dtype=float)
        except ValueError as exc:
            raise click.BadParameter(f"{path}: not a numeric table ({exc})", param_hint="MATCHES") from exc
    if m.ndim != 2 or m.shape[1] < 4:
        raise click.BadParameter(f"{path}: need at least 4 columns x1 y1 x2 y2, got shape {m.shape}",
                                 param_hint="MATCHES")
    return m[:, 0:2].copy(), m[:, 2:4].copy()


def to_jsonable(obj):
    """Convert numpy scalars/arrays (recursively) to plain Python for json."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def write_json(data, out: str | None) -> None:
    """Write ``data`` as JSON to the file ``out``, or to stdout when ``out`` is None or '-'."""
    text = json.dumps(to_jsonable(data), indent=2)
    if out in (None, "-"):
        sys.stdout.write(text + "\n")
    else:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text + "\n")
        click.echo(f"wrote {out}", err=True)
