"""One self-contained HTML page (plus PNGs) of every benchmark table beside the papers' numbers.

:func:`build_report` reads results folders written by :func:`fitmatch.bench.runner.run_grid`
(or a folder holding several) and writes ``index.html`` and its PNGs into one folder: inline
CSS, no scripts, no network, images referenced relatively (copy the folder as a whole).

What a grid's ``[report]`` table controls (all optional)::

    [report]
    order = 10                       # sections sorted by order, then grid name
    paper_table = "kslack_table2"    # a key of fitmatch.bench.paper.TABLES: side-by-side table
    [report.datasets."dino"]         # our dataset (the `dataset` column) -> the paper's data row
    paper = "Dino"
    [report.datasets."lund_door"]
    paper = "House"
    stand_in = "Olsson's Lund Door (12 cameras) stands in for House, which is not available"
    [report.methods]                 # our experiment label -> the paper's method row
    "K-slack 10%" = "K-slack"
    "RANSAC 0.8" = { paper = "EF SBR=0.8", stand_in = "RANSAC instead of PEARL" }
    data_from_param = { param = "T", format = "T<={:g}" }   # paper data row named by a parameter
    [report.missing]                 # paper rows we could not run, and why ("data" or "data / method")
    UWO = "Olsson's UWO set (57 cameras) is not available here"
    [[report.figure]]
    paper_figure = "kslack_fig8"     # a key of fitmatch.bench.paper.FIGURES (caption)
    kind = "line"                    # line (mean +- std over seeds) or hist
    x = "param.K"                    # line: x column; hist: the column
    y = ["cpu_s", "rms"]             # line: one panel per metric
    series = "dataset"               # one line per value (default "label")
    logy = false

Without ``paper_table`` the section shows the mean of every metric per (dataset, label,
parameters). Every section also lists its failures and a wall-time histogram.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> from fitmatch.bench.grid import parse_grid
>>> from fitmatch.bench.runner import run_grid
>>> g = parse_grid('[grid]\\nname="doc"\\nseeds=2\\n[[experiment]]\\nmethod="debug.sleep"\\ndatasets=["none"]')
>>> tmp = Path(tempfile.mkdtemp())
>>> _ = run_grid(g, tmp / "res", scheduler="inprocess", progress=False)
>>> page = build_report([tmp / "res"], tmp / "report")
>>> page.name, "<img" in page.read_text()
('index.html', True)
"""

from __future__ import annotations

import html
import json
import math
import re
import time
from pathlib import Path

import numpy as np

from fitmatch.bench.paper import FIGURES, TABLES, Column
from fitmatch.bench.runner import META, TABLE
from fitmatch.errors import InputError

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;max-width:1400px;
color:#222;line-height:1.35;padding:0 1em}
h1{font-size:1.6em}h2{font-size:1.3em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.6em 0;font-size:.82em}
th,td{border:1px solid #ccc;padding:.2em .45em;text-align:right;white-space:nowrap}
th{background:#f0f0f0}td.l,th.l{text-align:left}
td.used{white-space:normal;min-width:16em;max-width:26em;font-size:.95em}td.paper{background:#f7f7ff;color:#335}td.ours{background:#f4fff4}
tr.standin td.ours{background:#fff6e0}tr.missing td.ours{color:#999}
.badge{display:inline-block;font-size:.75em;padding:0 .4em;border-radius:.5em;background:#f0b429;color:#000}
.badge.none{background:#ddd}.meta{color:#555;font-size:.85em}
figure{display:inline-block;margin:.5em 1em .5em 0}figcaption{font-size:.85em;color:#444;max-width:60em}
img{max-width:100%}.wide{overflow-x:auto}code{background:#f4f4f4;padding:0 .2em}
"""


def find_results(paths) -> list[Path]:
    """Results folders (holding ``metadata.json`` and ``results.csv``) in or under ``paths``."""
    out: list[Path] = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise InputError(f"results path {str(p)!r} does not exist")
        if (p / META).is_file() and (p / TABLE).is_file():
            out.append(p)
            continue
        found = sorted(m.parent for m in p.glob("**/" + META) if (m.parent / TABLE).is_file())
        if not found:
            raise InputError(f"results path {str(p)!r} holds no {META} + {TABLE} (run `fitmatch bench` first)")
        out.extend(found)
    seen, uniq = set(), []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            uniq.append(p)
    return uniq


def _agg(values, how: str) -> float:
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return float("nan")
    if how == "mean":
        return float(v.mean())
    if how == "median":
        return float(np.median(v))
    if how == "var":
        if v.size < 2 or not np.all(np.isfinite(v)):
            return float("nan")  # no variance of a single run, or of runs that found no model (GQ inf)
        return float(v.var(ddof=1))
    raise InputError(f"aggregation must be mean, median or var, got {how!r}")


def _fmt(v, fmt: str = ".4g") -> str:
    if v is None:
        return "—"
    if isinstance(v, str):
        return html.escape(v)
    try:
        f = float(v)
    except (TypeError, ValueError):
        return html.escape(str(v))
    if math.isnan(f):
        return "—"
    if math.isinf(f):
        return "∞" if f > 0 else "−∞"
    return format(f, fmt)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "x"


def _load(folder: Path):
    import pandas as pd

    from fitmatch.bench.runner import LOG, table_frame

    meta = json.loads((folder / META).read_text())
    log = folder / LOG
    try:
        if log.is_file() and log.stat().st_mtime > (folder / TABLE).stat().st_mtime:
            # a run still in progress (or interrupted): the log is ahead of the CSV; round-trip
            # through CSV so that the column types are those of a finished run
            import io

            from fitmatch.bench.grid import Task

            tasks = [Task.from_spec(v["spec"], v.get("label", ""), v.get("experiment", 0))
                     for v in meta.get("tasks", {}).values()] or None
            buf = io.StringIO()
            table_frame(folder, tasks).to_csv(buf, index=False)
            buf.seek(0)
            df = pd.read_csv(buf)
        else:
            df = pd.read_csv(folder / TABLE)
    except pd.errors.EmptyDataError:
        df = pd.DataFrame(columns=["task_id", "label", "dataset", "status", "wall_s"])
    return meta, df


def _paper_section(meta, df, rep) -> str:
    key = rep["paper_table"]
    if key not in TABLES:
        raise InputError(f"grid {meta.get('grid')!r}: report.paper_table {key!r} unknown; known {sorted(TABLES)}")
    table = TABLES[key]
    dsmap = rep.get("datasets", {})
    methods = rep.get("methods", {})
    missing = rep.get("missing", {})
    ok = df[df["status"] == "ok"] if "status" in df else df
    def paper_row(ds, label):
        info = dsmap.get(ds, {})
        m = methods.get(label, label)
        m = m if isinstance(m, dict) else {"paper": m}
        notes = [n for n in (info.get("stand_in"), m.get("stand_in")) if n]
        return (info.get("paper", ds), m.get("paper", label)), notes

    # our groups -> paper rows; report.data_from_param = {param = "T", format = "T<={:g}"} names the
    # paper's data row after a parameter instead of the data set
    dfp = rep.get("data_from_param")
    keys = ["dataset", "label"] + ([f"param.{dfp['param']}"] if dfp else [])
    groups = ok.groupby(keys, sort=False) if len(ok) and all(k in ok.columns for k in keys) else []
    ours: dict[tuple, dict] = {}
    for key, g in groups:
        ds, label = key[0], key[1]
        prow, notes = paper_row(ds, label)
        if dfp:
            prow = (dfp.get("format", "{}").format(key[2]), prow[1])
        entry = ours.setdefault(prow, {"frames": [], "datasets": [], "stand_in": []})
        entry["frames"].append(g)
        entry["datasets"].append(f"{ds} / {label}")
        entry["stand_in"].extend(n for n in notes if n not in entry["stand_in"])
    pend: dict[tuple, list] = {}
    for p in meta.get("pending", []):
        prow, _ = paper_row(p["dataset"], p["label"])
        pend.setdefault(prow, []).append(f"{p['method']} pending: needs {', '.join(p['missing'])}, "
                                         "not in this checkout")
    rows = list(table.rows)
    for r in [r for r in ours if r not in table.rows] + [r for r in pend if r not in table.rows]:
        if r in rows:
            continue
        same = [i for i, x in enumerate(rows) if x[0] == r[0]]  # after the paper's rows of that data
        rows.insert(same[-1] + 1 if same else len(rows), r)
    cols: list[Column] = table.columns
    head = ['<tr><th class="l" rowspan="2">Data</th><th class="l" rowspan="2">Method</th>'
            '<th class="l" rowspan="2">data used here</th><th rowspan="2">runs</th>']
    head += [f'<th colspan="2">{html.escape(c.header)}</th>' for c in cols] + ["</tr><tr>"]
    head += ['<th>paper</th><th>ours</th>' for _ in cols] + ["</tr>"]
    body = []
    for prow in rows:
        paper_vals = table.rows.get(prow, {})
        entry = ours.get(prow)
        if entry:
            import pandas as pd

            g = pd.concat(entry["frames"])
            cls = "standin" if entry["stand_in"] else ""
            used = ", ".join(html.escape(d) for d in entry["datasets"])
            if entry["stand_in"]:
                used = '<span class="badge">stand-in</span> ' + used + ": " + html.escape("; ".join(entry["stand_in"]))
            elif prow not in table.rows:
                used += ' <span class="badge none">not in the paper</span>'
            runs = str(len(g))
        else:
            g, cls, runs = None, "missing", "0"
            if prow in pend:
                used = '<span class="badge none">pending</span> ' + html.escape("; ".join(sorted(set(pend[prow]))))
            else:
                why = missing.get(f"{prow[0]} / {prow[1]}") or missing.get(prow[0]) or "not run"
                used = '<span class="badge none">no data</span> ' + html.escape(why)
        cells = [f'<td class="l">{html.escape(prow[0])}</td><td class="l">{html.escape(prow[1])}</td>'
                 f'<td class="l used">{used}</td><td>{runs}</td>']
        for c in cols:
            pv = _fmt(paper_vals.get(c.header), c.fmt)
            ov = _fmt(_agg(g[c.metric], c.agg), c.fmt) if g is not None and c.metric in g else "—"
            cells.append(f'<td class="paper">{pv}</td><td class="ours">{ov}</td>')
        body.append(f'<tr class="{cls}">' + "".join(cells) + "</tr>")
    agg_note = ", ".join(sorted({f"{c.header}: {c.agg}" for c in cols if c.agg != "mean"})) or "all means"
    return (f"<h3>{html.escape(table.title)}</h3><p class='meta'>{html.escape(table.caption)} "
            f"Ours: aggregated over the runs of each row ({html.escape(agg_note)}, else mean; variance with "
            f"ddof = 1). CPU seconds are this machine's, not comparable in absolute terms.</p>"
            f"<div class='wide'><table>{''.join(head)}{''.join(body)}</table></div>")


def _summary_section(df) -> str:
    ok = df[df["status"] == "ok"] if "status" in df else df
    if ok.empty:
        return "<p>No successful task.</p>"
    params = [c for c in ok.columns if c.startswith("param.")]
    fixed = {"task_id", "experiment", "label", "method", "dataset", "seed", "status", "error", "host", "pid",
             "code_version"}
    metric_cols = [c for c in ok.columns if c not in fixed and not c.startswith(("param.", "dataset."))
                   and ok[c].dtype.kind in "fiub"]
    keys = ["dataset", "label"] + params
    head = "".join(f'<th class="l">{html.escape(k.removeprefix("param."))}'
                   f'{" (param)" if k.startswith("param.") else ""}</th>' for k in keys)
    head += '<th>runs</th>' + "".join(f"<th>{html.escape(m)}</th>" for m in metric_cols)
    body = []
    for key, g in ok.groupby(keys, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        cells = "".join(f'<td class="l">{_fmt(k)}</td>' for k in key) + f"<td>{len(g)}</td>"
        cells += "".join(f"<td>{_fmt(_agg(g[m], 'mean'))}</td>" for m in metric_cols)
        body.append(f"<tr>{cells}</tr>")
    return ("<p class='meta'>Mean over seeds of every metric.</p>"
            f"<div class='wide'><table><tr>{head}</tr>{''.join(body)}</table></div>")


def _figures(meta, df, rep, out: Path, slug: str) -> str:
    from fitmatch.plotting.bench import hist_figure, line_figure

    ok = df[df["status"] == "ok"] if "status" in df else df
    parts = []
    for i, spec in enumerate(rep.get("figure", [])):
        kind = spec.get("kind", "line")
        cap = FIGURES.get(spec.get("paper_figure", ""), spec.get("title", f"figure {i + 1}"))
        title = spec.get("title", spec.get("paper_figure", f"figure {i + 1}"))
        png = out / f"{slug}-fig{i + 1}.png"
        if kind == "line":
            ys = spec["y"] if isinstance(spec["y"], list) else [spec["y"]]
            line_figure(ok, spec["x"], ys, spec.get("series", "label"), title, png, bool(spec.get("logy", False)))
        elif kind == "hist":
            hist_figure(ok, spec["x"], spec.get("series", "label"), title, png)
        else:
            raise InputError(f"grid {meta.get('grid')!r}: report.figure kind must be line or hist, got {kind!r}")
        parts.append(f'<figure><img src="{png.name}" alt="{html.escape(title)}">'
                     f"<figcaption>{html.escape(cap)}</figcaption></figure>")
    if "wall_s" in df and len(df):
        png = out / f"{slug}-walltime.png"
        hist_figure(df.assign(wall_s=df["wall_s"].astype(float)), "wall_s", "label",
                    "wall time per task (s)", png)
        parts.append(f'<figure><img src="{png.name}" alt="wall time per task">'
                     "<figcaption>Wall time per task, by experiment label.</figcaption></figure>")
    return "".join(parts)


def _failures(df) -> str:
    if "status" not in df:
        return ""
    bad = df[df["status"] != "ok"]
    if bad.empty:
        return ""
    items = []
    for err, g in bad.groupby("error", sort=False):
        items.append(f"<li>{len(g)} × <code>{html.escape(str(err))[:400]}</code> "
                     f"(e.g. task {html.escape(str(g['task_id'].iloc[0]))})</li>")
    return f"<p><b>{len(bad)} failed task(s):</b></p><ul>{''.join(items[:20])}</ul>"


def build_report(results, out_dir) -> Path:
    """Write ``index.html`` + PNGs for the results folders in/under ``results`` into ``out_dir``."""
    if isinstance(results, (str, Path)):
        results = [results]
    folders = find_results(results)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loaded = [(f, *_load(f)) for f in folders]
    loaded.sort(key=lambda x: (x[1].get("report", {}).get("order", 100), x[1].get("grid", "")))
    toc, sections, versions = [], [], set()
    for folder, meta, df in loaded:
        rep = meta.get("report", {}) or {}
        name = meta.get("grid", folder.name)
        slug = _slug(name)
        versions.add(meta.get("code_version", "?"))
        n_ok = int((df["status"] == "ok").sum()) if "status" in df else len(df)
        n_bad = len(df) - n_ok
        cpu = float(df["cpu_s"].astype(float).sum()) if "cpu_s" in df and len(df) else 0.0
        started = meta.get("started")
        when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(started)) if started else "?"
        title = meta.get("title", name)
        toc.append(f'<li><a href="#{slug}">{html.escape(title)}</a></li>')
        s = [f'<h2 id="{slug}">{html.escape(title)}</h2>']
        if meta.get("description"):
            s.append(f"<p>{html.escape(meta['description'])}</p>")
        s.append(f"<p class='meta'>grid <code>{html.escape(str(meta.get('source', '')))}</code> · "
                 f"{len(df)} of {meta.get('n_tasks', '?')} tasks recorded, {n_ok} ok, {n_bad} failed · "
                 f"CPU {cpu:.1f} s · run {html.escape(when)} on {html.escape(str(meta.get('executor', '?')))} · "
                 f"code {html.escape(str(meta.get('code_version', '?')))} · results "
                 f"<code>{html.escape(str(folder))}</code></p>")
        if rep.get("note"):
            s.append(f"<p><span class='badge'>note</span> {html.escape(rep['note'])}</p>")
        s.append(_paper_section(meta, df, rep) if rep.get("paper_table") else _summary_section(df))
        if meta.get("pending"):
            items = "".join(f"<li>{p['n_tasks']} × <code>{html.escape(p['method'])}</code> "
                            f"({html.escape(p['label'])}, {html.escape(p['dataset'])}): needs "
                            f"{html.escape(', '.join(p['missing']))}</li>" for p in meta["pending"])
            s.append(f"<p><span class='badge none'>pending</span> tasks not run because their algorithm is "
                     f"not in this checkout:</p><ul>{items}</ul>")
        s.append(_figures(meta, df, rep, out, slug))
        s.append(_failures(df))
        sections.append("\n".join(s))
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>fitmatch benchmark report</title>"
            f"<style>{CSS}</style></head><body><h1>fitmatch benchmark report</h1>"
            f"<p class='meta'>Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} from "
            f"{len(loaded)} results folder(s); code {html.escape(', '.join(sorted(versions)))}. "
            "Paper columns are the published numbers (transcribed from the papers); "
            "<span class='badge'>stand-in</span> marks rows run on other data than the paper's, "
            "<span class='badge none'>no data</span> rows we could not run.</p>"
            f"<ul>{''.join(toc)}</ul>{''.join(sections)}</body></html>\n")
    index = out / "index.html"
    index.write_text(page)
    return index
