"""PEARL-F on AdelaideRMF-F (or PEARL-H on AdelaideRMF-H, ``--model homography``): K independent runs per seed, then among the first R of them (R = 1..K)
the run of lowest energy, the medoid run (largest summed agreement with the other runs,
:func:`fitmatch.engines.consensus.medoid`) and the vote of the R labellings named by the medoid's
labels (:func:`fitmatch.engines.consensus.vote`: the labels ``pearl(..., consensus_runs=R)``
returns); misclassification of each, time of R runs against sequential OpenCV USAC_MAGSAC on the
same pair (interleaved, same load).

Run j of seed s uses ``np.random.SeedSequence(s).spawn(K)[j]`` -- the runs that
``pearl(..., consensus_runs=R, seed=s)`` makes, so the vote here has its labels.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src FITMATCH_DATA=... python benchmarks/pearl_consensus_runs.py \\
        --seeds 10 --runs 5 --name defaults --config '{}'
    # then leave-one-scene-out over (config, R, rule) from the saved files:
    python benchmarks/pearl_consensus_runs.py --cv defaults np250
    # homographies: the same with --model homography (files under results/pearl_consensus/homography/)
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from adelaide_cv import cross_validate, sequential_usac
from fitmatch.algorithms.pearl import pearl
from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, ADELAIDE_SCENES, adelaide, adelaide_fundamental
from fitmatch.engines.consensus import medoid, vote
from fitmatch.evaluation.misclassification import misclassification

RESULTS = Path(__file__).resolve().parent / "results" / "pearl_consensus"
MODEL, SCENES, LOAD = "fundamental", ADELAIDE_F_SCENES, adelaide_fundamental


def set_model(model):
    """Point the module at one model class: its scenes, loader and results folder."""
    global MODEL, SCENES, LOAD, RESULTS
    MODEL = model
    if model == "homography":
        SCENES, LOAD, RESULTS = ADELAIDE_SCENES, adelaide, RESULTS / "homography"


def collect(cfg, seeds, K, timing_seeds):
    cfg = {**cfg, "consensus_runs": 1}   # each stored run is one PEARL run
    data = {n: LOAD(n) for n in SCENES}
    first = data[SCENES[0]]
    pearl(first.matches[:, :2], first.matches[:, 2:], model=MODEL, seed=99, n_proposals=20)  # compile
    out = {}
    for name, pair in data.items():
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        labels = np.zeros((seeds, K, len(src)), np.int64)
        energy = np.zeros((seeds, K))
        secs = np.zeros((seeds, K))
        cv_secs = []
        for s in range(seeds):
            for j, child in enumerate(np.random.SeedSequence(s).spawn(K)):
                t = time.perf_counter()
                r = pearl(src, dst, model=MODEL, seed=np.random.default_rng(child), **cfg)
                secs[s, j] = time.perf_counter() - t
                labels[s, j], energy[s, j] = r.labels, r.energy
            if s < timing_seeds:
                t = time.perf_counter()
                sequential_usac(src, dst, MODEL, seed=s)
                cv_secs.append(time.perf_counter() - t)
        err = np.array([[100.0 * misclassification(labels[s, j], pair.labels) for j in range(K)]
                        for s in range(seeds)])
        out[name] = dict(labels=labels, energy=energy, seconds=secs, opencv=np.array(cv_secs), error=err)
        print(f"  {name}: single-run mean {err.mean():.2f}% ({secs.mean():.3f} s/run, opencv {np.median(cv_secs):.3f} s)",
              flush=True)
    return out


def choices(d, R, truth):
    """Per seed: the error of the energy choice, the medoid choice among runs 0..R-1 and the vote
    (the labels of ``pearl(..., consensus_runs=R)``)."""
    S = d["labels"].shape[0]
    e_en, e_med, e_vote = [], [], []
    for s in range(S):
        L, E = list(d["labels"][s, :R]), d["energy"][s, :R]
        k = medoid(L, E)
        e_en.append(d["error"][s, int(np.argmin(E))])
        e_med.append(d["error"][s, k])
        e_vote.append(100.0 * misclassification(vote(L, k), truth))
    return np.mean(e_en), np.mean(e_med), np.mean(e_vote)


def summarise(name, data):
    names = list(data)
    K = data[names[0]]["labels"].shape[1]
    rows = {}
    for R in range(1, K + 1):
        en, med, vt = zip(*(choices(data[n], R, LOAD(n).labels) for n in names))
        # time of R runs: per pair median over seeds of the summed R run times, against OpenCV's median
        tp = [float(np.median(data[n]["seconds"][:, :R].sum(axis=1))) for n in names]
        to = [float(np.median(data[n]["opencv"])) for n in names]
        ratio = float(np.median(np.array(tp) / np.array(to)))
        total = float(sum(tp) / sum(to))
        rows[f"{name}|R{R}|energy"] = dict(per_scene=list(en), ratio=ratio, total_ratio=total)
        if R > 1:
            rows[f"{name}|R{R}|medoid"] = dict(per_scene=list(med), ratio=ratio, total_ratio=total)
            if R > 1:
                rows[f"{name}|R{R}|vote"] = dict(per_scene=list(vt), ratio=ratio, total_ratio=total)
    return rows, names


def load(name):
    z = np.load(RESULTS / f"{name}.npz", allow_pickle=False)
    meta = json.loads((RESULTS / f"{name}.json").read_text())
    data = {n: {k: z[f"{n}.{k}"] for k in ("labels", "energy", "seconds", "opencv", "error")} for n in meta["scenes"]}
    return data, meta


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="fundamental", choices=("fundamental", "homography"))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--timing-seeds", type=int, default=3)
    ap.add_argument("--name", default="defaults")
    ap.add_argument("--config", default="{}", help="pearl keywords (JSON) for every run")
    ap.add_argument("--cv", nargs="*", default=None, help="saved names: table and leave-one-scene-out only")
    ap.add_argument("--max-ratio", type=float, default=None, help="--cv: only candidates within this median ratio")
    ap.add_argument("--ratios", default=None, help="--cv: only the candidates of this file of pearl_consensus_cost.py, "
                    "with its same-run CPU ratios (median over pairs) in place of the runs' own")
    a = ap.parse_args()
    set_model(a.model)
    RESULTS.mkdir(parents=True, exist_ok=True)
    if a.cv is None:
        load0 = os.getloadavg()
        cfg = json.loads(a.config)
        data = collect(cfg, a.seeds, a.runs, a.timing_seeds)
        np.savez_compressed(RESULTS / f"{a.name}.npz", **{f"{n}.{k}": v for n, d in data.items() for k, v in d.items()})
        meta = dict(model=a.model, config=cfg, seeds=a.seeds, runs=a.runs, timing_seeds=a.timing_seeds, scenes=list(data),
                    loadavg_before=load0, loadavg_after=os.getloadavg())
        (RESULTS / f"{a.name}.json").write_text(json.dumps(meta, indent=1) + "\n")
        names = [a.name]
    else:
        names = a.cv
    allrows, scenes = {}, None
    for nm in names:
        data, meta = load(nm)
        rows, scenes = summarise(nm, data)
        allrows.update(rows)
    print("| candidate | mean % | median % | ratio (median) | ratio (total) |\n|---|---|---|---|---|")
    for k, v in allrows.items():
        print(f"| {k} | {np.mean(v['per_scene']):.2f} | {np.median(v['per_scene']):.2f} | {v['ratio']:.2f} | "
              f"{v['total_ratio']:.2f} |")
    if a.ratios is not None:
        measured = json.loads(Path(a.ratios).read_text())["summary"]
        allrows = {k: dict(v, ratio=measured[k]["median_ratio"], total_ratio=measured[k]["total_ratio"])
                   for k, v in allrows.items() if k in measured}
        print("same-run CPU ratios from", a.ratios)
        for k, v in allrows.items():
            print(f"| {k} | {np.mean(v['per_scene']):.2f} | {np.median(v['per_scene']):.2f} | {v['ratio']:.2f} | "
                  f"{v['total_ratio']:.2f} |")
    keys = [k for k, v in allrows.items() if a.max_ratio is None or v["ratio"] <= a.max_ratio]
    E = np.array([allrows[k]["per_scene"] for k in keys])
    best, cv, chosen = cross_validate(E)
    print(f"in-sample best {keys[best]}: {E[best].mean():.2f}% mean; leave-one-scene-out {cv.mean():.2f}% mean, "
          f"{np.median(cv):.2f}% median; chosen per held-out pair: {[keys[c] for c in chosen]}")
    if a.cv is not None:
        out = dict(names=names, candidates=keys, per_scene=E.tolist(), scenes=scenes, in_sample=keys[best],
                   in_sample_mean=float(E[best].mean()), cv=cv.tolist(), cv_mean=float(cv.mean()),
                   chosen=[keys[c] for c in chosen], max_ratio=a.max_ratio,
                   ratios={k: allrows[k]["ratio"] for k in keys}, loadavg=os.getloadavg())
        tag = ('' if a.max_ratio is None else f'_r{a.max_ratio}') + ('' if a.ratios is None else '_cpu')
        (RESULTS / f"cv_{'_'.join(names)}{tag}.json").write_text(
            json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
