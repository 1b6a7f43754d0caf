"""The HTML report: paper numbers beside ours, stand-ins marked, and (in headless Chromium)
the page loads with every image present."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from fitmatch.bench.grid import parse_grid
from fitmatch.bench.paper import TABLES
from fitmatch.bench.report import build_report
from fitmatch.bench.runner import TABLE, run_grid
from fitmatch.errors import InputError

GRID = """
[grid]
name = "fm1-standin"
title = "RANSAC stand-in for fit-&-match Table 1"
seeds = 3
[[experiment]]
method = "homography.ransac"
label = "RANSAC"
datasets = [{name = "synthetic_homography", n_inliers = 60, n_outliers = 30}]
params = { threshold = [2.0, 3.0], iterations = 100 }
[[experiment]]
method = "debug.fail"
label = "broken"
datasets = ["none"]
seeds = 1
[report]
paper_table = "fm_table1"
[report.datasets."synthetic_homography[n_inliers=60,n_outliers=30]"]
paper = "small viewpoint"
stand_in = "synthetic planar scene instead of Graffiti 1-2"
[report.methods]
RANSAC = "EF SBR=0.8"
[report.missing]
"large viewpoint" = "not run in this test"
[[report.figure]]
kind = "line"
x = "param.threshold"
y = ["gq", "tpr"]
[[report.figure]]
paper_figure = "fm_fig5"
kind = "hist"
x = "gq"
"""


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    run_grid(parse_grid(GRID, "test"), tmp / "results" / "fm1", scheduler="inprocess", progress=False)
    # a second results folder without a paper table: the generic summary
    g2 = parse_grid("[grid]\nname='sleepy'\nseeds=2\n[[experiment]]\nmethod='debug.sleep'\ndatasets=['none']")
    run_grid(g2, tmp / "results" / "sleepy", scheduler="inprocess", progress=False)
    r = CliRunner().invoke(__import__("fitmatch.cli", fromlist=["main"]).main,
                           ["report", str(tmp / "results"), "--out", str(tmp / "out")])
    assert r.exit_code == 0, r.output
    return tmp


def _row(page: str, dataset: str, method: str) -> str:
    m = re.search(rf'<tr class="(\w*)"><td class="l">{re.escape(dataset)}</td><td class="l">{re.escape(method)}'
                  rf'</td>(.*?)</tr>', page)
    assert m, (dataset, method)
    return m.group(1), m.group(2)


def test_paper_numbers_beside_ours(report_dir):
    page = (report_dir / "out" / "index.html").read_text()
    df = pd.read_csv(report_dir / "results" / "fm1" / TABLE)
    ok = df[df.status == "ok"]
    cls, cells = _row(page, "small viewpoint", "EF SBR=0.8")
    assert cls == "standin" and "stand-in" in cells and "Graffiti 1-2" in cells
    vals = re.findall(r'<td class="(paper|ours)">([^<]*)</td>', cells)
    paper = [v for k, v in vals if k == "paper"]
    ours = [v for k, v in vals if k == "ours"]
    t = TABLES["fm_table1"]
    assert paper[0] == format(t.value("small viewpoint", "EF SBR=0.8", "GQ median"), ".4g")
    assert paper[3] == "691"
    # ours: independent aggregation of the CSV (GQ median / mean / var ddof=1, TP mean)
    assert ours[0] == format(np.median(ok.gq), ".4g")
    assert ours[1] == format(ok.gq.mean(), ".4g")
    assert ours[2] == format(ok.gq.var(ddof=1), ".4g")
    assert ours[3] == format(ok.tp.mean(), ".0f")
    # a paper row we did not run is marked, with our reason
    cls, cells = _row(page, "large viewpoint", "EFM")
    assert cls == "missing" and "no data" in cells and "not run in this test" in cells
    cls, cells = _row(page, "medium viewpoint", "EFM")
    assert cls == "missing" and "not run" in cells
    # every published row is present
    for ds, m in t.rows:
        _row(page, ds, m)
    assert "1 failed task" in page and "deliberate failure" in page
    # the generic section of the second grid
    assert 'id="sleepy"' in page and "slept_s" in page


def test_images_exist_and_are_relative(report_dir):
    out = report_dir / "out"
    page = (out / "index.html").read_text()
    srcs = re.findall(r'<img src="([^"]+)"', page)
    assert len(srcs) == 4  # 2 figures + 2 wall-time histograms
    for s in srcs:
        assert "/" not in s and (out / s).stat().st_size > 1000
    assert "<script" not in page and "http" not in page.split("</style>")[0]


def test_unknown_paper_table_and_missing_results(tmp_path):
    g = parse_grid("[grid]\nname='x'\n[[experiment]]\nmethod='debug.sleep'\ndatasets=['none']\n"
                   "[report]\npaper_table='table99'")
    run_grid(g, tmp_path / "r", scheduler="inprocess", progress=False)
    with pytest.raises(InputError, match="table99"):
        build_report(tmp_path / "r", tmp_path / "o")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no"):
        build_report(tmp_path / "empty", tmp_path / "o")


CHECK = """
<script>
window.addEventListener('load', function () {
  var out = [];
  document.querySelectorAll('img').forEach(function (im) {
    out.push({src: im.getAttribute('src'), w: im.naturalWidth, done: im.complete});
  });
  var d = document.createElement('pre');
  d.id = 'imgcheck';
  d.textContent = JSON.stringify({title: document.title, images: out});
  document.body.appendChild(d);
});
</script>
"""


def test_page_in_headless_chromium(report_dir, tmp_path):
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("chromium not installed (Debian package `chromium`)")
    out = report_dir / "out"
    page = (out / "index.html").read_text()
    # control: one image that does not exist must be reported broken
    probe = page.replace("</body>", '<img src="no-such-image.png" alt="control">' + CHECK + "</body>")
    check = out / "_check.html"
    check.write_text(probe)
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000", "--dump-dom",
           check.as_uri()]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    finally:
        check.unlink()
    m = re.search(r'<pre id="imgcheck">(.*?)</pre>', res.stdout, re.S)
    assert m, f"no check output; rc={res.returncode} stderr={res.stderr[-2000:]}"
    info = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert info["title"] == "fitmatch benchmark report"
    imgs = {i["src"]: i for i in info["images"]}
    assert imgs.pop("no-such-image.png")["w"] == 0
    assert len(imgs) == 4
    for src, i in imgs.items():
        assert i["w"] > 0, src


@pytest.mark.skipif(__import__("fitmatch.bench.tasks", fromlist=["get_task"]).get_task("pearl.homography").missing(),
                    reason="fitmatch.efm not in this checkout")
def test_fm_table2_second_model_columns(tmp_path):
    """A two-model scene fills the paper table's #2 columns (GQ of ground-truth model 2)."""
    g = parse_grid("""
[grid]
name = "fm2-two-planes"
seeds = 2
[[experiment]]
label = "EF SBR=0.7"
method = "pearl.homography"
datasets = [{ name = "synthetic_planes", per_plane = 25, n_outliers = 10 }]
params = { T = [2.0], ratio = 0.7, n_proposals = 50, gt_restarts = 1 }
[report]
paper_table = "fm_table2"
data_from_param = { param = "T", format = "T<={:g}" }
""", "test")
    run_grid(g, tmp_path / "res", scheduler="inprocess", progress=False)
    page = build_report(tmp_path / "res", tmp_path / "out").read_text()
    ok = pd.read_csv(tmp_path / "res" / TABLE)
    assert (ok.status == "ok").all() and len(ok) == 2
    cls, cells = _row(page, "T&lt;=2", "EF SBR=0.7")
    assert cls == "" and "synthetic_planes" in cells
    vals = re.findall(r'<td class="(paper|ours)">([^<]*)</td>', cells)
    ours = [v for k, v in vals if k == "ours"]
    headers = [c.header for c in TABLES["fm_table2"].columns]
    i = headers.index("GQ#2 median")
    assert ours[i] == format(np.median(ok.gq_2), ".4g") and ours[i + 1] == format(ok.gq_2.mean(), ".4g")
    assert ours[i + 2] == format(ok.gq_2.var(ddof=1), ".4g")
    assert ours[headers.index("GQ median")] == format(np.median(ok.gq), ".4g")
    assert all(v != "—" for v in ours[i:i + 2])
    # rows without a run stay marked
    cls, _ = _row(page, "T&lt;=1", "EFM")
    assert cls == "missing"
