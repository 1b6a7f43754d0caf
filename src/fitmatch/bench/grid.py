"""Grids: a TOML file expanded into tasks (dataset x method x parameters x seeds).

A grid file has a ``[grid]`` table (name, title, seeds) and one or more ``[[experiment]]``
tables, each naming a registered ``method`` (see :mod:`fitmatch.bench.tasks`), its
``datasets`` (names, or tables ``{name = "graf", target = [2, 3]}``) and its ``params``.
A list-valued parameter or dataset argument is a sweep (the cartesian product
of all sweeps is taken); a scalar is fixed. ``seeds`` is a list or an integer n (seeds
0..n-1). An optional ``[report]`` table says how :mod:`fitmatch.bench.report` presents the
results (paper table, figures, stand-in data); it does not affect the tasks.

A task's identity is a stable hash of its spec (method, dataset, params, seed), so the same
experiment in two grids, or a grid rerun, maps to the same ``task_id``.

Examples
--------
>>> grid = parse_grid('''
... [grid]
... name = "demo"
... seeds = 2
... [[experiment]]
... method = "debug.sleep"
... datasets = ["none"]
... params = { seconds = [0.0, 0.01] }
... ''')
>>> tasks = expand(grid)
>>> len(tasks), sorted({t.seed for t in tasks})
(4, [0, 1])
>>> tasks[0].task_id == Task.from_spec(tasks[0].spec()).task_id
True
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fitmatch.errors import InputError


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def task_hash(spec: dict) -> str:
    """16 hex digits of SHA-256 of the canonical JSON of ``spec`` (keys sorted).

    Examples
    --------
    >>> task_hash({"a": 1, "b": [1, 2]}) == task_hash({"b": [1, 2], "a": 1})
    True
    """
    return hashlib.sha256(_canonical(spec).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Task:
    """One unit of work: run ``method`` on ``dataset`` with ``params`` and ``seed``.

    ``label`` and ``experiment`` only say how the report names the row; they are not part of
    the identity (``task_id``), which hashes ``spec()``.
    """

    method: str
    dataset: dict
    params: dict
    seed: int
    label: str = ""
    experiment: int = 0
    task_id: str = field(default="", compare=False)

    def __post_init__(self):
        if not self.task_id:
            object.__setattr__(self, "task_id", task_hash(self.spec()))

    def spec(self) -> dict:
        """The identity of the task: plain JSON-able dict."""
        return {"method": self.method, "dataset": self.dataset, "params": self.params, "seed": self.seed}

    @classmethod
    def from_spec(cls, spec: dict, label: str = "", experiment: int = 0) -> "Task":
        return cls(spec["method"], dict(spec["dataset"]), dict(spec["params"]), int(spec["seed"]),
                   label, experiment)

    def dataset_name(self) -> str:
        d = self.dataset
        args = ",".join(f"{k}={d[k]}" for k in sorted(d) if k != "name")
        return d["name"] + (f"[{args}]" if args else "")

    def select_text(self) -> str:
        """What ``--select`` searches: ``"<label> <method> <dataset> <param>=<value> ..."``
        (params sorted by name, e.g. ``"EFM efm.homography merton[a=1,b=2] T=2.0"``)."""
        params = " ".join(f"{k}={self.params[k]}" for k in sorted(self.params))
        return f"{self.label} {self.method} {self.dataset_name()} {params}".rstrip()


@dataclass
class Grid:
    """A parsed grid file: ``meta`` is the ``[grid]`` table, ``experiments`` the list of
    ``[[experiment]]`` tables, ``report`` the ``[report]`` table (may be empty)."""

    meta: dict
    experiments: list
    report: dict
    source: str = ""

    @property
    def name(self) -> str:
        return self.meta.get("name", "grid")


def _check_plain(value, where: str):
    if isinstance(value, dict):
        for k, v in value.items():
            _check_plain(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
    elif not isinstance(value, (str, int, float, bool)):
        raise InputError(f"{where} must be a string, number, boolean, list or table, got {value!r}")


def parse_grid(text: str, source: str = "<string>") -> Grid:
    """Parse grid TOML text (see the module docstring); InputError on a malformed grid."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"grid {source}: not valid TOML ({exc})") from exc
    unknown = set(data) - {"grid", "experiment", "report"}
    if unknown:
        raise InputError(f"grid {source}: unknown top-level tables {sorted(unknown)}; "
                         "expected [grid], [[experiment]], [report]")
    experiments = data.get("experiment", [])
    if not isinstance(experiments, list) or not experiments:
        raise InputError(f"grid {source}: needs at least one [[experiment]] table")
    for i, exp in enumerate(experiments):
        if "method" not in exp or not isinstance(exp["method"], str):
            raise InputError(f"grid {source}: experiment {i} needs method = \"NAME\", got {exp.get('method')!r}")
        allowed = {"method", "datasets", "dataset", "params", "seeds", "label"}
        if set(exp) - allowed:
            raise InputError(f"grid {source}: experiment {i} has unknown keys {sorted(set(exp) - allowed)}")
        _check_plain(exp, f"experiment[{i}]")
    return Grid(meta=dict(data.get("grid", {})), experiments=experiments,
                report=dict(data.get("report", {})), source=source)


def load_grid(path) -> Grid:
    """Read and parse a grid file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"grid file {str(path)!r} does not exist")
    return parse_grid(path.read_text(), source=str(path))


def _seeds(value, where: str) -> list[int]:
    if isinstance(value, bool):
        raise InputError(f"{where}: seeds must be an integer count or a list of integers, got {value!r}")
    if isinstance(value, int):
        if value < 1:
            raise InputError(f"{where}: seeds count must be >= 1, got {value!r}")
        return list(range(value))
    if isinstance(value, list) and value and all(isinstance(s, int) and not isinstance(s, bool) for s in value):
        return list(value)
    raise InputError(f"{where}: seeds must be an integer count or a non-empty list of integers, got {value!r}")


def _datasets(value, where: str) -> list[dict]:
    if isinstance(value, str):
        return [{"name": value}]
    if isinstance(value, dict) and isinstance(value.get("name"), str):
        keys = sorted(k for k in value if k != "name")
        for k in keys:
            if isinstance(value[k], list) and not value[k]:
                raise InputError(f"{where}: dataset {value['name']!r} argument {k} is an empty sweep")
        vals = [value[k] if isinstance(value[k], list) else [value[k]] for k in keys]
        return [{"name": value["name"], **dict(zip(keys, combo))} for combo in itertools.product(*vals)]
    raise InputError(f"{where}: a dataset is a name or a table with name = \"...\", got {value!r}")


def expand(grid: Grid, max_seeds: int | None = None) -> list[Task]:
    """All tasks of ``grid``, in file order, without duplicates (same ``task_id`` kept once).

    ``max_seeds`` keeps only the first that many seeds of every experiment (a quick run whose
    tasks are a subset of the full grid's, so a later full run resumes from it)."""
    out: list[Task] = []
    seen: set[str] = set()
    default_seeds = grid.meta.get("seeds", 1)
    for i, exp in enumerate(grid.experiments):
        where = f"grid {grid.source}: experiment {i} ({exp['method']})"
        seeds = _seeds(exp.get("seeds", default_seeds), where)
        if max_seeds is not None:
            seeds = seeds[:max(1, int(max_seeds))]
        if "dataset" in exp and "datasets" in exp:
            raise InputError(f"{where}: give dataset or datasets, not both")
        raw = exp.get("datasets", [exp["dataset"]] if "dataset" in exp else None)
        if raw is None:
            raise InputError(f"{where}: needs datasets = [...]")
        if not isinstance(raw, list) or not raw:
            raise InputError(f"{where}: datasets must be a non-empty list, got {raw!r}")
        datasets = [d for item in raw for d in _datasets(item, where)]
        params = exp.get("params", {})
        if not isinstance(params, dict):
            raise InputError(f"{where}: params must be a table, got {params!r}")
        keys = sorted(params)
        for k in keys:
            if isinstance(params[k], list) and not params[k]:
                raise InputError(f"{where}: params.{k} is an empty sweep")
        values = [params[k] if isinstance(params[k], list) else [params[k]] for k in keys]
        for ds in datasets:
            for combo in itertools.product(*values):
                p = dict(zip(keys, combo))
                for seed in seeds:
                    t = Task(exp["method"], ds, p, seed, label=exp.get("label", exp["method"]), experiment=i)
                    if t.task_id not in seen:
                        seen.add(t.task_id)
                        out.append(t)
    return out
