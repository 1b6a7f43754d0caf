"""The assignment engine of a git revision against the working tree's, in one process.

    PYTHONPATH=src python benchmarks/assignment_ab.py [--rev 8a8b73b] [--aa] [--quick] [--out PATH]

For refactorings of ``src/fitmatch/engines/assignment.py`` that must not change behaviour or
speed. ``--rev``'s file (``git show REV:src/fitmatch/engines/assignment.py``) is imported as a
separate module ("old"), the working tree's as "new" (``--aa``: a second copy of the old one,
the A/A control that shows the timing noise of the machine). Then:

1. equivalence: the same random sequence of ``update_left`` / ``update_right`` calls and
   solves on both; every internal adjacency array, every cost and both matchings must be
   identical (asserted);
2. list replacement only: ``update_left_many`` / ``update_right_many`` of every feature on an
   unsolved instance (the update kernels then only replace candidate lists), interleaved;
3. recycled update + solve: ``recycled`` of ``benchmarks/assignment_engine.py`` (left and right), n = 5000, m = 1 / 10 / 100 features, interleaved
   old/new with the same updates; medians; new/old ratio in the same run.

Writes benchmarks/results/assignment_ab.json.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import assignment_engine as B  # noqa: E402


def load_rev(rev: str, name: str, tmp: str):
    src = subprocess.run(["git", "show", f"{rev}:src/fitmatch/engines/assignment.py"], cwd=HERE.parent,
                         capture_output=True, text=True, check=True).stdout
    path = os.path.join(tmp, f"{name}.py")
    with open(path, "w") as fh:
        fh.write(src)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


STATE = ("_r_col", "_r_cost", "_r_start", "_r_len", "_r_cap", "_c_row", "_c_start", "_c_len", "_c_cap")


def equivalence(OLD, NEW, trials):
    rng = np.random.default_rng(1)
    n_checks = 0
    for trial in range(trials):
        n = int(rng.integers(25, 80))
        inst = B.random_graph(n, rng) if trial % 2 else B.geometric(n, rng)
        a = OLD.SparseAssignment(n, n, inst["li"], inst["ri"], inst["c"], outlier_cost=inst["T"])
        b = NEW.SparseAssignment(n, n, inst["li"], inst["ri"], inst["c"], outlier_cost=inst["T"])
        assert a.solve() == b.solve()
        for step in range(40):
            left = bool(rng.integers(0, 2))
            o = int(rng.integers(0, n))
            m = int(rng.integers(0, min(n, 25)))
            idx = rng.choice(n, m, replace=False)
            c = rng.uniform(0, 1, m)
            for x in (a, b):
                (x.update_left if left else x.update_right)(o, idx, c)
            if step % 3 == 0:
                assert a.solve() == b.solve()
                assert np.array_equal(a.match_left, b.match_left)
                assert np.array_equal(a.match_right, b.match_right)
            for nm in STATE:
                assert np.array_equal(getattr(a, nm), getattr(b, nm)), nm
            n_checks += 1
    return n_checks


def replace_only(OLD, NEW, n, reps):
    inst = B.random_graph(n, np.random.default_rng(0))
    objs = {k: M.SparseAssignment(n, n, inst["li"], inst["ri"], inst["c"], outlier_cost=inst["T"])
            for k, M in (("old", OLD), ("new", NEW))}
    out = {}
    for side in ("left", "right"):
        t = {"old": [], "new": []}
        for rep in range(reps):
            r = np.random.default_rng(rep)
            owners = np.arange(n)
            idx = np.concatenate([r.choice(n, B.K, replace=False) for _ in owners])
            c = r.uniform(0, 1, idx.size)
            ptr = np.arange(0, idx.size + 1, B.K)
            for k in (("old", "new") if rep % 2 == 0 else ("new", "old")):
                a = objs[k]
                t0 = time.perf_counter()
                (a.update_left_many if side == "left" else a.update_right_many)(owners, ptr, idx, c)
                t[k].append(time.perf_counter() - t0)
        for x, y in zip(objs["old"].candidates(), objs["new"].candidates()):
            assert np.array_equal(x, y)
        mo, mn = float(np.median(t["old"][2:])), float(np.median(t["new"][2:]))
        out[side] = dict(old_ms=1e3 * mo, new_ms=1e3 * mn, new_over_old=mn / mo)
        print(f"replace all {n} lists of {B.K} ({side}): old {1e3 * mo:.2f} ms, new {1e3 * mn:.2f} ms, "
              f"new/old {mn / mo:.3f}", flush=True)
    assert objs["old"].solve() == objs["new"].solve()
    return out


def recycled(OLD, NEW, n, reps):
    out = {}
    for kind in ("geometric", "random"):
        inst = (B.geometric if kind == "geometric" else B.random_graph)(n, np.random.default_rng(0))
        objs = {k: M.SparseAssignment(n, n, inst["li"], inst["ri"], inst["c"], outlier_cost=inst["T"])
                for k, M in (("old", OLD), ("new", NEW))}
        for o in objs.values():
            o.solve()
        for m in (1, 10, 100):
            for side in ("left", "right"):
                t = {"old": [], "new": []}
                for rep in range(reps):
                    for k in (("old", "new") if rep % 2 == 0 else ("new", "old")):
                        r = np.random.default_rng(100 + rep)      # the same updates for both
                        inner = 20 if m == 1 else 6
                        t[k].append(B.recycled(objs[k], inst, m, r, inner, kind, side)[0])
                mo, mn = float(np.median(t["old"])), float(np.median(t["new"]))
                out[f"{kind} n={n} m={m} {side}"] = dict(old_ms=1e3 * mo, new_ms=1e3 * mn, new_over_old=mn / mo)
                print(f"recycled {kind:9} n={n} m={m:3d} {side:5}: old {1e3 * mo:8.3f} ms, new {1e3 * mn:8.3f} ms, "
                      f"new/old {mn / mo:.3f}", flush=True)
        assert abs(objs["old"].solve() - objs["new"].solve()) < 1e-9
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="8a8b73b")
    ap.add_argument("--aa", action="store_true", help="A/A control: the revision against a copy of itself")
    ap.add_argument("--quick", action="store_true", help="n = 1000, fewer repetitions")
    ap.add_argument("--out", default=str(HERE / "results" / "assignment_ab.json"))
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        OLD = load_rev(a.rev, "assignment_old", tmp)
        if a.aa:
            NEW = load_rev(a.rev, "assignment_old_copy", tmp)
        else:
            import fitmatch.engines.assignment as NEW
        n = 1000 if a.quick else 5000
        checks = equivalence(OLD, NEW, 6 if a.quick else 30)
        print(f"equivalence: identical adjacency arrays after {checks} updates, identical costs and matchings")
        res = dict(rev=a.rev, aa=a.aa, n=n, equivalence_updates=checks,
                   replace_only=replace_only(OLD, NEW, n, 8 if a.quick else 16),
                   recycled=recycled(OLD, NEW, n, 2 if a.quick else 6))
    ratios = [v["new_over_old"] for v in res["recycled"].values()]
    res["recycled_median_ratio"] = float(np.median(ratios))
    print(f"recycled: median new/old {res['recycled_median_ratio']:.3f} (range {min(ratios):.2f}-{max(ratios):.2f})")
    path = Path(a.out)
    results = json.loads(path.read_text()) if path.exists() else {}
    results["aa" if a.aa else "ab"] = res
    path.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
