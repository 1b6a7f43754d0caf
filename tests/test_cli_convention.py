"""The CLI convention: the same options on every command, one Error line and exit 2 for every bad input,
the JSON document (with its result) on stdout or --out, progress on stderr only without --quiet."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import click
import numpy as np
import pytest
from click.testing import CliRunner

from fitmatch.cli import main
from fitmatch.cli.demo import synthetic_homography

# commands whose --out is a folder (they write several files) and that take their seeds from elsewhere,
# and `schema`, which computes nothing
FOLDER_COMMANDS = {"demo", "bench", "report", "schema"}


def _leaf_commands():
    ctx = click.Context(main)
    out = []
    for name in main.list_commands(ctx):
        cmd = main.get_command(ctx, name)
        if isinstance(cmd, click.Group):
            sub = click.Context(cmd, parent=ctx)
            out += [(f"{name} {s}", cmd.get_command(sub, s)) for s in cmd.list_commands(sub)]
        else:
            out.append((name, cmd))
    return out


def test_every_command_has_the_standard_options():
    leaves = dict(_leaf_commands())
    assert {"kslack homography", "kslack line", "kslack sfm", "homography", "fit homographies", "match"} <= set(leaves)
    for name, cmd in leaves.items():
        opts = {o for p in cmd.params for o in getattr(p, "opts", [])}
        assert "--out" in opts and "--quiet" in opts, name
        if name.split()[0] not in FOLDER_COMMANDS:
            assert {"--plot", "--seed"} <= opts, name


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    src, dst, out, H = synthetic_homography(n=40)
    np.savetxt(d / "m.txt", np.c_[src, dst])
    lab = (~out).astype(int)
    one = np.ones((len(src), 1))
    np.savetxt(d / "m7.txt", np.c_[src, one, dst, one, lab], fmt="%.6f %.6f %d %.6f %.6f %d %d")
    (d / "img.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 64)
    (d / "text.npz").write_text("1 2 3 4\n")
    (d / "notimage.png").write_text("not an image\n")
    (d / "file").write_text("a regular file\n")
    (d / "few.txt").write_text("1 2 3 4\n5 6 7 8\n")
    (d / "line.txt").write_text("0 1\n1 3\n2 5\n3 7\n4 30\n")
    return d


def _bad(args):
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, (args, r.exit_code, r.output, r.exception)
    assert r.exception is None or isinstance(r.exception, SystemExit), (args, r.exception)
    assert "Traceback" not in r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: "), (args, r.stderr)
    assert r.stdout == ""
    return lines[0]


def test_bad_inputs_give_one_error_line(files):
    d = str(files)
    cases = {
        "png as MATCHES": (["kslack", "homography", f"{d}/img.png", "--eps", "2"], "is an image"),
        "text named .npz": (["kslack", "homography", f"{d}/text.npz", "--eps", "2"], "not a numpy .npz"),
        "missing file": (["fit", "homographies", f"{d}/nope.txt"], "does not exist"),
        "not an image": (["homography", f"{d}/notimage.png", f"{d}/notimage.png"], "IMG1"),
        "match on non-images": (["match", f"{d}/m.txt", f"{d}/m.txt"], "not an image OpenCV can read"),
        "--out under a file": (["kslack", "homography", f"{d}/m.txt", "--eps", "2", "--out", f"{d}/file/o.json"],
                               "is a file, not a folder"),
        "--plot under a file": (["fit", "homographies", f"{d}/m.txt", "--plot", f"{d}/file/p.png"], "is a file"),
        "--out is a folder": (["homography", f"{d}/m.txt", "--out", d], "is a folder"),
        "bad number": (["kslack", "homography", f"{d}/m.txt", "--eps", "two"], "not a valid float"),
        "negative eps": (["kslack", "homography", f"{d}/m.txt", "--eps", "-1"], "eps"),
        "bad --k": (["kslack", "line", f"{d}/line.txt", "--eps", "1", "--k", "150%"], "--k"),
        "negative seed": (["fit", "homographies", f"{d}/m.txt", "--seed", "-3"], "--seed"),
        "float seed": (["homography", f"{d}/m.txt", "--seed", "1.5"], "--seed"),
        "too few matches": (["homography", f"{d}/few.txt"], "at least 4 matches"),
        "too few for F": (["fit", "fundamentals", f"{d}/few.txt"], "at least 8 matches"),
        "unknown data set": (["kslack", "homography", "adelaide:nope", "--eps", "2"], "AdelaideRMF scene"),
        "unknown sfm set": (["kslack", "sfm", "nonexistent-set"], "DATASET"),
        "bad --perturb": (["kslack", "sfm", "dino", "--perturb", "x"], "FRACTION:PIXELS"),
        "--export under a file": (["kslack", "sfm", "dino", "--export", f"{d}/file/x"], "is a file"),
        "wrong input count": (["match", f"{d}/m.txt"], "two images"),
        "negative --max-features": (["match", "a.png", "b.png", "--max-features", "-1"], "--max-features"),
        "line DATA not numeric": (["kslack", "line", f"{d}/img.png", "--eps", "1"], "DATA"),
    }
    if os.path.isdir("/proc/self"):  # a folder nobody can create files in, root included
        cases["unwritable --out"] = (["kslack", "line", f"{d}/line.txt", "--eps", "1", "--out", "/proc/x.json"],
                                     "not writable")
    for what, (args, needle) in cases.items():
        line = _bad(args)
        assert needle in line, (what, line)


def test_same_bad_file_same_wording_everywhere(files):
    d = str(files)
    for f in ("img.png", "text.npz", "few.txt"):
        msgs = {_bad(["kslack", "homography", f"{d}/{f}", "--eps", "2"]), _bad(["fit", "homographies", f"{d}/{f}"]),
                _bad(["homography", f"{d}/{f}"])}
        assert len(msgs) == 1, msgs


def test_json_on_stdout_or_out_and_quiet(files, tmp_path):
    d = str(files)
    r = CliRunner().invoke(main, ["kslack", "homography", f"{d}/m7.txt", "--eps", "2", "--quiet"])
    assert r.exit_code == 0 and r.stderr == ""
    doc = json.loads(r.stdout)
    assert doc["command"] == "kslack homography" and doc["result"]["type"] == "KSlackResult"
    assert doc["parameters"]["seed"] == 0 and doc["input"]["n_matches"] == 40
    # the label column of the 7-column layout is kept and reported
    assert doc["labels"] == {"0": 8, "1": 32} and set(doc["kept_per_label"]) == {"0", "1"}
    out = tmp_path / "sub" / "o.json"
    r = CliRunner().invoke(main, ["kslack", "homography", f"{d}/m7.txt", "--eps", "2", "--out", str(out)])
    assert r.exit_code == 0 and r.stdout == ""
    assert json.loads(out.read_text())["result"]["inliers"] == doc["result"]["inliers"]
    assert "K-slack" in r.stderr and "wrote" in r.stderr       # progress and messages go to stderr


def test_fit_reports_misclassification_against_file_labels(files):
    r = CliRunner().invoke(main, ["fit", "homographies", f"{files}/m7.txt", "--threshold", "6", "--label-cost", "20",
                                  "--proposals", "50", "--quiet"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["input_labels"] == {"0": 8, "1": 32} and 0 <= doc["misclassification"] <= 0.1
    assert doc["result"]["type"] == "PearlResult" and doc["parameters"]["label_cost"] == 20.0


def test_match_json_stores_the_beta_of_the_rule(tmp_path):
    import cv2

    from fitmatch.datasets.synthetic import textured_plane_pair

    img1, img2, H = textured_plane_pair(seed=1)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    cv2.imwrite(str(a), img1)
    cv2.imwrite(str(b), img2)
    r = CliRunner().invoke(main, ["match", str(a), str(b), "--max-features", "400", "--proposals", "50",
                                  "--restarts", "1", "--quiet"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    p = doc["parameters"]
    assert p["label_cost_rule"] == "support" and isinstance(p["label_cost"], float) and p["label_cost"] > 0
    assert p["smoothness"] == 0.5 and p["restarts"] == 1 and doc["result"]["parameters"] == {
        k: v for k, v in p.items() if k in doc["result"]["parameters"]}


def test_sfm_export_and_progress(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    from fitmatch.datasets.sfm import synthetic_scene

    scene, _ = synthetic_scene(4, 25, noise=0.3, outlier_fraction=0.1, seed=2)
    path = tmp_path / "scene.npz"
    np.savez(path, obs=scene.obs, K=scene.K, R=scene.R)
    r = CliRunner().invoke(main, ["kslack", "sfm", str(path), "--eps", "1", "--restore", "--backend", "highs-simplex",
                                  "--export", str(tmp_path / "colmap"), "--out", str(tmp_path / "o.json")])
    assert r.exit_code == 0, r.output
    assert "restoration" in r.stderr and "refinement" in r.stderr and "K-slack" in r.stderr
    doc = json.loads((tmp_path / "o.json").read_text())
    rec = pycolmap.Reconstruction(str(tmp_path / "colmap"))
    assert rec.num_reg_images() == 4 and rec.num_points3D() == doc["export"]["n_points"]
    inl = np.zeros(scene.n_obs, bool)
    inl[doc["inliers"]] = True
    assert sum(len(p.track.elements) for p in rec.points3D.values()) == doc["export"]["n_observations"] <= inl.sum()
    rec.update_point_3d_errors()
    assert abs(rec.compute_mean_reprojection_error() - doc["export"]["mean_reprojection_error"]) < 1e-6
    assert doc["result"]["type"] == "SfMRun"
    r = CliRunner().invoke(main, ["kslack", "sfm", str(path), "--eps", "1", "--backend", "highs-simplex", "--quiet"])
    assert r.exit_code == 0 and r.stderr == "" and json.loads(r.stdout)["summary"]["lps"] >= 1


def test_sfm_stage_progress_is_called():
    import fitmatch
    from fitmatch.algorithms.sfm import kslack_sfm
    from fitmatch.datasets.sfm import synthetic_scene

    scene, _ = synthetic_scene(4, 25, noise=0.3, outlier_fraction=0.15, seed=4)
    calls = []
    run = kslack_sfm(fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0), k=0.1, restore=True, refine=True,
                     backend="highs-simplex", stage_progress=lambda *a: calls.append(a))
    stages = [c[0] for c in calls]
    assert stages.index("restore") < stages.index("refine") and stages[-1] == "refine"
    assert calls[-1][1] == calls[-1][2]  # the last call of a stage: done == total
    ref = [c for c in calls if c[0] == "refine" and c[2] != 1]
    assert ref and all(1 <= c[1] <= c[2] for c in ref) and run.rms_refined is not None


def test_bench_without_the_dask_extra_names_it(monkeypatch, tmp_path):
    import importlib.util

    grid = tmp_path / "g.toml"
    grid.write_text("[grid]\nname='cli'\nseeds=3\n[[experiment]]\nmethod='debug.sleep'\ndatasets=['none']\n")
    # no Dask: a local cluster is refused with the install command; --scheduler inprocess still runs
    monkeypatch.setitem(sys.modules, "distributed", None)
    line = _bad(["bench", str(grid), "--out", str(tmp_path / "o"), "--quiet"])
    assert "pip install 'fitmatch[dask]'" in line and "inprocess" in line
    r = CliRunner().invoke(main, ["bench", str(grid), "--out", str(tmp_path / "o"), "--scheduler", "inprocess", "-q"])
    assert r.exit_code == 0 and "3 ran ok" in r.output
    # no pandas (the results table): refused before any work, also in process
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pandas" else real(name, *a))
    line = _bad(["bench", str(grid), "--scheduler", "inprocess", "--out", str(tmp_path / "o2")])
    assert "pip install 'fitmatch[dask]'" in line and not (tmp_path / "o2").exists()


def test_real_process_error_line(files):
    """Outside CliRunner: the installed entry point's stderr is exactly one line, no traceback."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p.endswith("src"))
           or os.environ.get("PYTHONPATH", "")}
    p = subprocess.run([sys.executable, "-m", "fitmatch.cli", "fit", "homographies", f"{files}/img.png"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("Error: MATCHES") and "Traceback" not in p.stderr


def test_schema_command_lists_every_command_result():
    from fitmatch.cli.schema import COMMAND_RESULTS

    r = CliRunner().invoke(main, ["schema"])
    assert r.exit_code == 0
    listed = {ln.split()[0] for ln in r.stdout.splitlines()}
    assert set(COMMAND_RESULTS.values()) <= listed
    r = CliRunner().invoke(main, ["schema", "PearlResult"])
    s = json.loads(r.stdout)
    assert s["title"] == "PearlResult" and {"models", "labels", "energy"} <= set(s["required"])
    assert "TYPE 'Nope'" in _bad(["schema", "Nope"])


def test_unexpected_errors_are_one_line_with_exit_1(monkeypatch, files):
    import fitmatch

    def boom(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(fitmatch, "find_homography", boom)
    monkeypatch.delenv("FITMATCH_DEBUG", raising=False)
    r = CliRunner().invoke(main, ["homography", f"{files}/m.txt", "--quiet"])
    assert r.exit_code == 1 and r.stderr.strip().splitlines() == [
        "Error: unexpected ZeroDivisionError: a bug (FITMATCH_DEBUG=1 shows the traceback; please report it)"]
    monkeypatch.setenv("FITMATCH_DEBUG", "1")
    r = CliRunner().invoke(main, ["homography", f"{files}/m.txt", "--quiet"])
    assert isinstance(r.exception, ZeroDivisionError)


def test_homography_input_forms(files, tmp_path):
    """MATCHES alone, IMG1 IMG2 MATCHES (images for the plot): the same H; --matches kept as an alias."""
    import cv2

    d = str(files)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    cv2.imwrite(str(a), np.full((480, 640), 128, np.uint8))
    cv2.imwrite(str(b), np.full((480, 640), 128, np.uint8))
    docs = []
    for args in ([f"{d}/m7.txt"], [str(a), str(b), f"{d}/m7.txt"], ["--matches", f"{d}/m7.txt"]):
        r = CliRunner().invoke(main, ["homography", *args, "-q", "--plot", str(tmp_path / "p.png")])
        assert r.exit_code == 0, r.output
        docs.append(json.loads(r.stdout))
    assert docs[0]["H"] == docs[1]["H"] == docs[2]["H"] and docs[1]["input"]["image_1"] == str(a)
    assert docs[0]["result"]["type"] == "RobustHomographyInfo" and docs[0]["parameters"]["eps"] == 2.0
    assert "IMG2" in _bad(["homography", str(a), f"{d}/m7.txt", f"{d}/m7.txt"])


def test_group_alone_shows_help_and_version_works():
    r = CliRunner().invoke(main, [])
    assert "Usage:" in r.output and "kslack" in r.output and "Error" not in r.output
    r = CliRunner().invoke(main, ["kslack"])
    assert "homography" in r.output and "sfm" in r.output and "Error" not in r.output
    r = CliRunner().invoke(main, ["--version"])
    assert r.exit_code == 0 and "0.1.0" in r.output
    assert "No such command 'nope'" in _bad(["nope"])


def test_match_model_option(data_dir, tmp_path):
    """``fitmatch match --model fundamental`` fits fundamental matrices (checked on the labelled matches of an
    AdelaideRMF-F pair); a bad --model value, --views or a label-cost rule with F: one Error line, exit 2."""
    from fitmatch.algorithms.efm.driver import EFM_DEFAULTS
    from fitmatch.models.fundamental import sampson_distance

    d = data_dir / "adelaidermf_fundamental"
    a, b = str(d / "bookA.png"), str(d / "bookB.png")
    assert "--model" in _bad(["match", a, b, "--model", "affine"])
    assert "--views" in _bad(["match", a, b, "--model", "fundamental", "--views"])
    assert "--label-cost" in _bad(["match", a, b, "--model", "fundamental", "--label-cost", "support"])
    assert "noinit" in _bad(["match", a, b, "--model", "fundamental", "--variant", "noinit"])
    r = CliRunner().invoke(main, ["match", a, b, "--model", "fundamental", "--proposals", "100", "--quiet"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["parameters"]["model"] == "fundamental"
    assert doc["parameters"]["label_cost"] == EFM_DEFAULTS["fundamental"]["label_cost"]
    assert doc["parameters"]["threshold"] == EFM_DEFAULTS["fundamental"]["threshold"]
    pts = np.loadtxt(d / "book_pts.txt")
    src, dst = pts[pts[:, 6] == 1][:, [0, 1]], pts[pts[:, 6] == 1][:, [3, 4]]
    err = sampson_distance([np.asarray(F, float) for F in doc["models"]], src, dst)
    assert np.median(err.min(axis=1)) < 1.0   # the book's motion, within 1 px of its labelled matches
    for F in doc["models"]:
        assert np.linalg.matrix_rank(np.asarray(F), tol=1e-9 * np.abs(F).max()) == 2
