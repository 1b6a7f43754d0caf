"""Per-run time of EFM (default call, seed 0) with its time split (``res.timings``), against a
baseline revision of the library measured in the same run (interleaved), with the load average
beside each run.

    PYTHONPATH=src python benchmarks/efm_speed.py [--scenes graf2 graf3 graf4 merton] [--reps 3]
                                                  [--baseline REV] [--also NAME=REV ...] [--quick]

Scenes: ``grafK`` is Oxford Graffiti 1->K, ``merton`` Merton College I views 1, 2 (all SIFT
features). With ``--baseline REV`` (a git revision) the ``src/`` of ``REV`` is exported to a
temporary folder and every scene is run alternately by a worker process on that tree and one on
the working tree (each warmed up by one run with seed 1 first) on the same features (detected
once by the working tree), so the ratio new / old is measured under the same machine load; the outputs of the two trees (energy trace, models,
matches) are compared for bit identity. ``--also NAME=REV`` adds further trees (a revision or a
``src/`` folder) to the same interleaved rotation. Each run records its wall time and the process
CPU time (``cpu_seconds``, less sensitive to the machine's load than wall time; it includes BLAS
worker threads), the calling thread's CPU time (``thread_cpu_seconds``) and the one-minute load
average. Writes benchmarks/results/efm_speed.json.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_scene(name):
    from fitmatch.features import detect

    if name.startswith("graf"):
        from fitmatch.datasets.image_pairs import oxford_graf

        p = oxford_graf(int(name[4:]))
        return detect(p.image_a), detect(p.image_b)
    if name == "merton":
        from fitmatch.evaluation.multi_model import merton_scene

        s = merton_scene((1, 2))
        return s.f1, s.f2
    raise SystemExit(f"unknown scene {name!r}")


def digest(r) -> str:
    """Hash of the run's exact outputs: energy trace, models, matches, labels, β."""
    import numpy as np

    h = hashlib.sha256()
    h.update(np.asarray([t["energy"] for t in r.energy_trace], np.float64).tobytes())
    for M in r.models:
        h.update(np.asarray(M, np.float64).tobytes())
    h.update(np.asarray(r.matches, np.int64).tobytes())
    h.update(np.asarray(r.labels, np.int64).tobytes())
    h.update(np.float64(r.parameters["label_cost"]).tobytes())
    return h.hexdigest()[:16]


def save_features(scene, path):
    """Detect ``scene``'s features with this tree and store them (both trees run on the same ones)."""
    import numpy as np

    f1, f2 = load_scene(scene)
    np.savez(path, xy1=f1.xy, d1=f1.descriptors, s1=f1.image_shape, xy2=f2.xy, d2=f2.descriptors,
             s2=f2.image_shape)


def worker(path):
    """Load the features of ``path``, warm up, then one timed run per line read from stdin (JSON per
    run on stdout)."""
    import numpy as np

    from fitmatch import efm
    from fitmatch.features import Features

    z = np.load(path)
    f1 = Features(z["xy1"], z["d1"], tuple(z["s1"]))
    f2 = Features(z["xy2"], z["d2"], tuple(z["s2"]))
    efm(f1, f2, seed=1)  # compilation and caches
    print(json.dumps({"ready": True, "n_features": [len(f1), len(f2)]}), flush=True)
    for _ in sys.stdin:
        t, c, th = time.perf_counter(), time.process_time(), time.thread_time()
        r = efm(f1, f2, seed=0)
        s, cpu, tcpu = time.perf_counter() - t, time.process_time() - c, time.thread_time() - th
        print(json.dumps({"seconds": s, "cpu_seconds": cpu, "thread_cpu_seconds": tcpu, "loadavg": os.getloadavg()[0],
                          "timings": r.timings,
                          "energy": r.energy, "n_matches": len(r.matches), "digest": digest(r)}), flush=True)


class Worker:
    def __init__(self, src, scene):
        env = dict(os.environ, PYTHONPATH=str(src))
        self.p = subprocess.Popen([sys.executable, __file__, "--worker", scene], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
        self.info = json.loads(self.p.stdout.readline())

    def run(self):
        self.p.stdin.write("run\n")
        self.p.stdin.flush()
        return json.loads(self.p.stdout.readline())

    def close(self):
        self.p.stdin.close()
        self.p.wait()


def export_src(rev, folder):
    if (Path(rev) / "fitmatch").is_dir():  # a src/ folder given as is
        return Path(rev)
    Path(folder).mkdir(parents=True, exist_ok=True)
    tar = subprocess.run(["git", "archive", rev, "src"], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", folder], input=tar, check=True)
    return Path(folder) / "src"


def split(row):
    t = row["timings"]
    return " ".join(f"{k} {v:.2f}" for k, v in t.items() if v >= 0.005)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", nargs="+", default=["graf2", "graf3", "graf4", "merton"])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--baseline", default=None, help="git revision (or a src/ folder) to compare with (interleaved)")
    ap.add_argument("--also", nargs="*", default=[], metavar="NAME=REV",
                    help="further trees (git revision or src/ folder) run in the same rotation")
    ap.add_argument("--quick", action="store_true", help="graf2 only, 1 repetition")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default="benchmarks/results/efm_speed.json")
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args.worker)
    if args.quick:
        args.scenes, args.reps = ["graf2"], 1
    report = {"command": " ".join(sys.argv), "baseline": args.baseline, "also": args.also,
              "loadavg_start": os.getloadavg(), "scenes": {}}
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"new": ROOT / "src"}
        if args.baseline:
            trees = {"old": export_src(args.baseline, tmp), **trees}
        for spec in args.also:
            name, _, rev = spec.partition("=")
            trees[name] = export_src(rev, str(Path(tmp) / name))
        for scene in args.scenes:
            feats = str(Path(tmp) / f"{scene}.npz")
            save_features(scene, feats)
            workers = {k: Worker(src, feats) for k, src in trees.items()}
            rows = {k: [] for k in trees}
            for _ in range(args.reps):
                for k, w in workers.items():
                    row = w.run()
                    rows[k].append(row)
                    print(f"{scene:7s} {k}: {row['seconds']:6.2f} s, cpu {row['cpu_seconds']:6.2f} s, thread cpu "
                          f"{row['thread_cpu_seconds']:6.2f} s (load "
                          f"{row['loadavg']:4.1f})  {split(row)}  "
                          f"E {row['energy']:.3f} #m {row['n_matches']} [{row['digest']}]", flush=True)
            for w in workers.values():
                w.close()
            med = {k: statistics.median(r["seconds"] for r in v) for k, v in rows.items()}
            med_cpu = {k: statistics.median(r["cpu_seconds"] for r in v) for k, v in rows.items()}
            med_thread = {k: statistics.median(r["thread_cpu_seconds"] for r in v) for k, v in rows.items()}
            entry = {"n_features": workers["new"].info["n_features"], "rows": rows, "median_seconds": med,
                     "median_cpu_seconds": med_cpu, "median_thread_cpu_seconds": med_thread}
            if "old" in rows:
                for k in rows:
                    if k == "old":
                        continue
                    tag = "new_old" if k == "new" else f"{k}_old"
                    entry[f"ratio_{tag}"] = statistics.median(n["seconds"] / o["seconds"]
                                                              for n, o in zip(rows[k], rows["old"]))
                    entry[f"cpu_ratio_{tag}"] = statistics.median(n["cpu_seconds"] / o["cpu_seconds"]
                                                                  for n, o in zip(rows[k], rows["old"]))
                    entry[f"thread_cpu_ratio_{tag}"] = statistics.median(
                        n["thread_cpu_seconds"] / o["thread_cpu_seconds"] for n, o in zip(rows[k], rows["old"]))
                    same = all(n["digest"] == o["digest"] for n, o in zip(rows[k], rows["old"]))
                    entry["identical" if k == "new" else f"identical_{k}"] = same
                    print(f"{scene}: {k}/old median wall {entry[f'ratio_{tag}']:.2f} ({med['old']:.2f} -> "
                          f"{med[k]:.2f} s), cpu {entry[f'cpu_ratio_{tag}']:.2f} ({med_cpu['old']:.2f} -> "
                          f"{med_cpu[k]:.2f} s), thread cpu {entry[f'thread_cpu_ratio_{tag}']:.2f} ({med_thread['old']:.2f} -> "
                          f"{med_thread[k]:.2f} s), outputs identical: {same}", flush=True)
            report["scenes"][scene] = entry
    report["loadavg_end"] = os.getloadavg()
    out = ROOT / args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
