"""CLI: fitmatch kslack line/homography and fitmatch demo."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner

from fitmatch.cli import main
from fitmatch.cli.demo import fig1_line_data, synthetic_homography


def test_kslack_homography_json_and_plot(tmp_path):
    src, dst, out, H = synthetic_homography(n=60)
    np.savetxt(tmp_path / "m.txt", np.c_[src, dst])
    r = CliRunner().invoke(main, ["kslack", "homography", str(tmp_path / "m.txt"), "--eps", "2", "--k", "10%",
                                  "--quiet", "--plot", str(tmp_path / "p.png")])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    assert doc["k"] == 6 and doc["n_lps"] == len(doc["rounds"])
    H_cli = np.array(doc["model"])
    assert H_cli.shape == (3, 3) and H_cli[2, 2] == 1.0
    assert set(doc["inliers"]) | set(doc["removed"]) == set(range(60))
    assert set(np.flatnonzero(out)) <= set(doc["removed"])
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_kslack_line_and_bad_eps(tmp_path):
    x, y, out = fig1_line_data()
    np.savetxt(tmp_path / "l.txt", np.c_[x, y])
    r = CliRunner().invoke(main, ["kslack", "line", str(tmp_path / "l.txt"), "--eps", "0.05", "--k", "all",
                                  "--out", str(tmp_path / "o.json")])
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["k"] == 38 and len(doc["model"]) == 2
    r = CliRunner().invoke(main, ["kslack", "line", str(tmp_path / "l.txt"), "--eps", "-1", "--quiet"])
    assert r.exit_code != 0 and "eps" in r.output
    r = CliRunner().invoke(main, ["kslack", "line", str(tmp_path / "l.txt"), "--eps", "0.05", "--k", "x%"])
    assert r.exit_code != 0 and "--k" in r.output


def test_demo_runs(tmp_path):
    r = CliRunner().invoke(main, ["demo", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    for name in ("line_k_panels.png", "homography_k10.png", "homography_kN.png", "pearl_planes.png",
                 "efm_pair.png"):
        assert (tmp_path / name).stat().st_size > 1000
    assert "K=5" in r.output and "find_homography" in r.output and "EFM2" in r.output


def test_sfm_subcommand_registered_lazily(monkeypatch):
    import importlib.machinery
    import sys
    import types

    import click

    mod = types.ModuleType("fitmatch.cli.kslack_sfm")
    mod.__spec__ = importlib.machinery.ModuleSpec("fitmatch.cli.kslack_sfm", None)

    @click.command()
    def sfm():
        click.echo("sfm ran")

    mod.sfm = sfm
    monkeypatch.setitem(sys.modules, "fitmatch.cli.kslack_sfm", mod)
    r = CliRunner().invoke(main, ["kslack", "--help"])
    assert "sfm" in r.output
    r = CliRunner().invoke(main, ["kslack", "sfm"])
    assert r.exit_code == 0 and "sfm ran" in r.output
