"""The experiment runner: grid expansion, registry, resume, failures, and a real Dask cluster
losing a worker mid-run."""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from fitmatch.bench.grid import Task, expand, parse_grid, task_hash
from fitmatch.bench.runner import LOG, META, TABLE, load_records, run_grid
from fitmatch.bench.tasks import run_task
from fitmatch.errors import InputError


def _grid(text: str):
    return parse_grid(text, source="test")


def test_expand_is_cartesian_and_ids_are_stable():
    g = _grid("""
[grid]
name = "x"
seeds = [5, 7]
[[experiment]]
method = "homography.ransac"
datasets = [{name = "synthetic_homography", n_outliers = [10, 20]}, "synthetic_homography"]
params = { threshold = [1.0, 2.0, 3.0], iterations = 10 }
[[experiment]]
method = "homography.ransac"
dataset = "synthetic_homography"
params = { iterations = 10, threshold = 1.0 }
seeds = [5]
""")
    tasks = expand(g)
    # 3 datasets x 3 thresholds x 2 seeds; the second experiment repeats an existing task
    assert len(tasks) == 18
    assert len({t.task_id for t in tasks}) == 18
    # identity: independent of key order, of label, of the grid it comes from
    t = tasks[0]
    same = Task(t.method, dict(reversed(list(t.dataset.items()))), dict(reversed(list(t.params.items()))),
                t.seed, label="other")
    assert same.task_id == t.task_id
    assert task_hash(t.spec()) == t.task_id
    assert Task(t.method, t.dataset, t.params, t.seed + 1).task_id != t.task_id


@pytest.mark.parametrize("text, word", [
    ("[[experiment]]\ndatasets=['a']", "method"),
    ("[[experiment]]\nmethod='debug.sleep'", "datasets"),
    ("[[experiment]]\nmethod='debug.sleep'\ndatasets=['a']\nseeds=0", "seeds"),
    ("[[experiment]]\nmethod='debug.sleep'\ndatasets=['a']\nparams={x=[]}", "params.x"),
    ("[[experiment]]\nmethod='debug.sleep'\ndatasets=['a']\ncolour=1", "colour"),
    ("[grdi]\nname='a'", "grdi"),
    ("[[experiment]\n", "TOML"),
])
def test_malformed_grids_are_refused(text, word):
    with pytest.raises(InputError, match=word):
        expand(parse_grid(text))


def test_unknown_method_is_refused_before_running(tmp_path):
    g = _grid("[[experiment]]\nmethod='no.such'\ndatasets=['a']")
    with pytest.raises(InputError, match="no.such"):
        run_grid(g, tmp_path, scheduler="inprocess", progress=False)
    assert not (tmp_path / LOG).exists()


def test_select_sees_parameters(tmp_path):
    g = parse_grid("""
[grid]
name = "sel"
seeds = 2
[[experiment]]
label = "nap"
method = "debug.sleep"
datasets = ["none"]
params = { seconds = [0.0, 0.001] }
""")
    texts = sorted({t.select_text() for t in expand(g)})
    assert texts == ["nap debug.sleep none seconds=0.0", "nap debug.sleep none seconds=0.001"]
    s = run_grid(g, tmp_path / "out", scheduler="inprocess", progress=False, select="seconds=0.001")
    assert (s.n_ok, s.n_tasks) == (2, 4)
    table = pd.read_csv(tmp_path / "out" / TABLE)
    assert sorted(table.loc[table.status == "ok", "param.seconds"]) == [0.001, 0.001]


def test_failing_task_is_recorded_not_raised():
    rec = run_task({"method": "debug.fail", "dataset": {"name": "x"}, "params": {}, "seed": 4})
    assert rec["status"] == "error" and "deliberate failure (seed 4)" in rec["error"]
    assert "Traceback" in rec["traceback"] and rec["wall_s"] >= 0


def test_resume_skips_done_tasks_and_retries_failures(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    g = _grid(f"""
[grid]
name = "resume"
seeds = 4
[[experiment]]
method = "debug.sleep"
datasets = ["none"]
params = {{ mark_dir = "{marks}" }}
[[experiment]]
method = "debug.fail"
datasets = ["none"]
seeds = 1
""")
    s0 = run_grid(g, tmp_path / "out", scheduler="inprocess", progress=False, select="debug.fail")
    assert (s0.n_ok, s0.n_failed) == (0, 1)
    (tmp_path / "out" / LOG).unlink()
    s1 = run_grid(g, tmp_path / "out", scheduler="inprocess", progress=False, max_tasks=2)
    assert (s1.n_ok, s1.n_failed, s1.n_skipped) == (2, 0, 0)
    s2 = run_grid(g, tmp_path / "out", scheduler="inprocess", progress=False)
    assert (s2.n_ok, s2.n_failed, s2.n_skipped) == (2, 1, 2)
    assert len(list(marks.iterdir())) == 4          # each sleep task started exactly once
    s3 = run_grid(g, tmp_path / "out", scheduler="inprocess", progress=False, retry_failed=False)
    assert (s3.n_ok, s3.n_failed, s3.n_skipped) == (0, 0, 5)
    s4 = run_grid(g, tmp_path / "out", scheduler="inprocess", progress=False)
    assert (s4.n_ok, s4.n_failed, s4.n_skipped) == (0, 1, 4)   # only the failure is retried
    table = pd.read_csv(tmp_path / "out" / TABLE)
    assert len(table) == 5 and set(table["status"]) == {"ok", "error"}
    assert table.loc[table.status == "error", "error"].str.contains("deliberate").all()
    meta = json.loads((tmp_path / "out" / META).read_text())
    assert meta["n_ok"] == 4 and meta["n_failed"] == 1 and meta["code_version"]
    assert {"host", "python", "cpu_count"} <= set(meta["machine"])
    assert {"wall_s", "cpu_s", "seed", "code_version", "host"} <= set(table.columns)
    s5 = run_grid(g, tmp_path / "out", scheduler="inprocess", progress=False, resume=False)
    assert s5.n_skipped == 0 and s5.n_ok == 4 and len(list(marks.iterdir())) == 4 + 0  # same pid, same names


def test_real_task_scores_planted_truth(tmp_path):
    g = _grid("""
[grid]
name = "ransac"
seeds = 2
[[experiment]]
method = "homography.ransac"
datasets = [{name = "synthetic_homography", n_inliers = 80, n_outliers = 40, noise = 0.3}]
params = { threshold = 3.0, iterations = 300 }
""")
    run_grid(g, tmp_path, scheduler="inprocess", progress=False)
    t = pd.read_csv(tmp_path / TABLE)
    assert (t.status == "ok").all() and (t.n_matches == 120).all()
    # RANSAC on 1/3 outliers with low noise: almost every inlier found, no outlier accepted
    # by chance beyond a few, and the model close to the ground truth
    assert (t.tpr > 0.9).all() and (t.fp <= 3).all() and (t.gq < 1.2).all()


def test_local_cluster_survives_a_killed_worker(tmp_path):
    distributed = pytest.importorskip("distributed")
    marks = tmp_path / "marks"
    marks.mkdir()
    n = 14
    g = _grid(f"""
[grid]
name = "kill"
seeds = {n}
[[experiment]]
method = "debug.sleep"
datasets = ["none"]
params = {{ seconds = 0.4, mark_dir = "{marks}" }}
[[experiment]]
method = "debug.fail"
datasets = ["none"]
seeds = 1
""")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, distributed.Client(cluster) as client:
        pids = set(client.run(os.getpid).values())
        assert len(pids) == 2
        killed = {}
        lock = threading.Lock()

        def on_record(rec):
            with lock:
                if rec["status"] == "ok" and not killed and len(list(marks.iterdir())) >= 3:
                    # kill the *other* worker: it is in the middle of a task
                    victim = next(p for p in pids if p != rec["pid"])
                    os.kill(victim, signal.SIGKILL)
                    killed["pid"] = victim

        s = run_grid(g, tmp_path / "out", scheduler=cluster.scheduler_address, on_record=on_record,
                     progress=False)
    assert killed, "the worker was never killed"
    recs = [json.loads(line) for line in (tmp_path / "out" / LOG).read_text().splitlines()]
    sleep_ids = {t.task_id for t in expand(g) if t.method == "debug.sleep"}
    ok_ids = [r["task_id"] for r in recs if r["status"] == "ok"]
    assert sorted(ok_ids) == sorted(sleep_ids)             # every task once, none twice
    assert s.n_ok == n and s.n_failed == 1
    assert [r["error"] for r in recs if r["status"] == "error"] == ["RuntimeError: debug.fail: deliberate "
                                                                     "failure (seed 0)"]
    # the killed worker had started a task that another process then ran to completion
    started_by_victim = {m.name.split("-")[0] for m in marks.iterdir() if m.name.endswith(f"-{killed['pid']}")}
    finished_elsewhere = {str(r["spec"]["seed"]) for r in recs
                          if r["status"] == "ok" and r["pid"] != killed["pid"]}
    assert started_by_victim & finished_elsewhere
    assert len(list(marks.iterdir())) > n                   # so some task was started twice ...
    assert len(load_records(tmp_path / "out")) == n + 1     # ... but recorded once
    assert len(pd.read_csv(tmp_path / "out" / TABLE)) == n + 1


def test_cli_bench_inprocess(tmp_path):
    from fitmatch.cli import main

    grid = tmp_path / "g.toml"
    grid.write_text("[grid]\nname='cli'\nseeds=3\n[[experiment]]\nmethod='debug.sleep'\ndatasets=['none']\n")
    r = CliRunner().invoke(main, ["bench", str(grid), "--out", str(tmp_path / "o"), "--scheduler", "inprocess",
                                  "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "3 ran ok" in r.output
    r = CliRunner().invoke(main, ["bench", str(grid), "--out", str(tmp_path / "o"), "--no-progress"])
    assert r.exit_code == 0 and "3 already done" in r.output
    r = CliRunner().invoke(main, ["bench", str(grid), "--list"])
    assert r.exit_code == 0 and len(r.output.strip().splitlines()) == 3
    r = CliRunner().invoke(main, ["bench", str(grid), "--scheduler", "udp://x", "--fresh",
                                  "--out", str(tmp_path / "o2")])
    assert r.exit_code != 0 and "udp://x" in r.output


def test_pending_method_is_listed_not_run(tmp_path):
    from fitmatch.bench import tasks

    calls = []

    @tasks.register("test.pending", needs=("no_such_algorithm",))
    def _pending(dataset, params, seed):  # pragma: no cover - must not run
        calls.append(seed)
        return {}

    try:
        assert tasks.get_task("test.pending").missing() == ["no_such_algorithm"]
        assert tasks.get_task("homography.ransac").missing() == []
        g = _grid("[grid]\nname='p'\nseeds=3\n[[experiment]]\nmethod='test.pending'\nlabel='later'\n"
                  "datasets=['d']\n[[experiment]]\nmethod='debug.sleep'\ndatasets=['d']\n")
        s = run_grid(g, tmp_path, scheduler="inprocess", progress=False)
        assert (s.n_tasks, s.n_ok, s.n_pending, calls) == (3, 3, 3, [])
        meta = json.loads((tmp_path / META).read_text())
        assert meta["pending"] == [{"method": "test.pending", "label": "later", "dataset": "d",
                                    "missing": ["fitmatch.no_such_algorithm"], "n_tasks": 3}]
    finally:
        tasks._REGISTRY.pop("test.pending")


def test_cli_bench_several_grids_go_to_subfolders(tmp_path):
    from fitmatch.cli import main

    for name in ("one", "two"):
        (tmp_path / f"{name}.toml").write_text(f"[grid]\nname='{name}'\nseeds=2\n[[experiment]]\n"
                                               "method='debug.sleep'\ndatasets=['none']\n")
    r = CliRunner().invoke(main, ["bench", str(tmp_path / "one.toml"), str(tmp_path / "two.toml"),
                                  "--out", str(tmp_path / "res"), "--scheduler", "inprocess", "--no-progress",
                                  "--seeds", "1"])
    assert r.exit_code == 0, r.output
    for name in ("one", "two"):
        t = pd.read_csv(tmp_path / "res" / name / TABLE)
        assert list(t["seed"]) == [0]          # --seeds 1: the first seed only
    r = CliRunner().invoke(main, ["bench", str(tmp_path / "one.toml"), "--out", str(tmp_path / "res" / "one"),
                                  "--scheduler", "inprocess", "--no-progress"])
    assert r.exit_code == 0 and "1 ran ok" in r.output and "1 already done" in r.output
    r = CliRunner().invoke(main, ["bench", str(tmp_path / "one.toml"), "--out", str(tmp_path / "res" / "one"),
                                  "--scheduler", "inprocess", "--no-progress", "--seeds", "1"])
    # a later quick run still tabulates every recorded task of the grid
    assert r.exit_code == 0 and sorted(pd.read_csv(tmp_path / "res" / "one" / TABLE)["seed"]) == [0, 1]


def test_sigterm_stops_a_run_cleanly(tmp_path):
    """A terminated `fitmatch bench` keeps what it recorded and writes its table."""
    import subprocess
    import sys
    import time

    grid = tmp_path / "g.toml"
    grid.write_text("[grid]\nname='term'\nseeds=40\n[[experiment]]\nmethod='debug.sleep'\ndatasets=['none']\n"
                    "params={seconds=0.5}\n")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
    proc = subprocess.Popen([sys.executable, "-m", "fitmatch.cli", "bench", str(grid), "--out", str(tmp_path / "o"),
                             "--scheduler", "inprocess", "--no-progress"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline and not ((tmp_path / "o" / LOG).exists()
                                          and len((tmp_path / "o" / LOG).read_text().splitlines()) >= 2):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    n = len(load_records(tmp_path / "o"))
    assert 2 <= n < 40
    assert len(pd.read_csv(tmp_path / "o" / TABLE)) == n
    assert json.loads((tmp_path / "o" / META).read_text())["finished"] is not None
