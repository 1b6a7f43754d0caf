"""Is an AdelaideRMF-F miss a search failure or the energy's choice? After the default EFM-F run on
one pair, LS-GAP (at the run's T, β and descriptor rank) over EFM's models *plus* every labelled
motion's own F (8-point + LM on its labelled matches), and over those labelled F alone: the E1
reached, the models kept and the motions they find.

    PYTHONPATH=src python benchmarks/efm_fundamental_energy_check.py [--scene breadcartoychips] [--label-cost B]
        [--threshold T] [--descriptor-rank k]

Writes benchmarks/results/efm_fundamental_energy_check.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from efm_fundamental import load, score  # noqa: E402


def main(argv=None):
    from fitmatch import efm
    from fitmatch.algorithms.efm.problem import Problem, State
    from fitmatch.algorithms.efm.steps import ls_gap_step
    from fitmatch.features import detect
    from fitmatch.models.fundamental import eight_point, refine_fundamental

    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="breadcartoychips")
    ap.add_argument("--label-cost", type=float, default=None, help="efm's β; default: efm's default for F")
    ap.add_argument("--threshold", type=float, default=None, help="efm's T; default: efm's default for F")
    ap.add_argument("--descriptor-rank", type=int, default=None, help="efm's descriptor_rank; default: efm's default for F")
    ap.add_argument("--out", default="benchmarks/results/efm_fundamental_energy_check.json")
    args = ap.parse_args(argv)
    ia, ib, src, dst, gt = load(args.scene)
    f1, f2 = detect(ia), detect(ib)
    kw = {k: v for k, v in (("label_cost", args.label_cost), ("threshold", args.threshold),
                            ("descriptor_rank", args.descriptor_rank)) if v is not None}
    res = efm(f1, f2, model="fundamental", seed=0, **kw)
    p = res.parameters
    P = Problem(f1, f2, p["threshold"], p["label_cost"], p["smoothness"], 0, model="fundamental",
                descriptor_rank=p["descriptor_rank"])
    ml, lab = np.full(P.n1, -1, np.int64), np.full(P.n1, -1, np.int64)
    ml[res.matches[:, 0]] = res.matches[:, 1]
    lab[res.matches[:, 0]] = res.labels
    cur = State(ml, lab, list(res.models))
    Fs = [refine_fundamental(eight_point(src[gt == k], dst[gt == k]), src[gt == k], dst[gt == k])
          for k in sorted(set(gt[gt > 0].tolist()))]
    out = {"command": " ".join(sys.argv), "scene": args.scene, "loadavg": os.getloadavg(), "cases": []}
    for name, start, label_set in (("efm", cur, None), ("efm + labelled", cur, list(res.models) + Fs),
                                   ("labelled alone", State(ml, np.full(P.n1, -1, np.int64), list(Fs)), list(Fs))):
        st = start if label_set is None else ls_gap_step(P, start, P.candidates(label_set), label_set)
        e = P.energy(st, False)
        per = score(st.models, np.zeros(0), src, dst, gt)
        out["cases"].append({"case": name, "E1": e["energy"], "n_models": len(st.models), "motions": per})
        print(f"{name:15s} E1 {e['energy']:9.2f}  models {len(st.models)}  " +
              " ".join(f"m{m['motion']}: {m['median']:.2f}px{'*' if m['found'] else ''}" for m in per), flush=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
