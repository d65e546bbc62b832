from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)


def test_list_json():
    envs = json.loads(bench("list", "envs", "--json").stdout)
    pm = next(e for e in envs if e["id"] == "pointmass")
    assert pm["gym_id"] == "modebench/PointMass-v0" and pm["modes"] == ["land", "water", "ice"]
    methods = json.loads(bench("list", "methods", "--json").stdout)
    oracle = next(m for m in methods if m["id"] == "oracle")
    assert oracle["capabilities"] == ["modes"] and oracle["sees_labels"]


@pytest.mark.parametrize("args, needle", [
    (["run", "--method", "hmm", "--env", "pointmas"], "did you mean 'pointmass'"),
    (["run", "--method", "hmmm", "--env", "pointmass"], "did you mean 'hmm'"),
    (["run", "--method", "hmm", "--env", "pointmass", "--set", "n_iter=lots"], "n_iter must be int"),
    (["run", "--method", "hmm", "--env", "pointmass", "--set", "bogus=1"], "unknown hyperparameter"),
    (["run", "--method", "hmm", "--env", "pointmass", "--set", "noequals"], "key=value"),
    (["run", "--method", "hmm", "--env", "pointmass", "--seed", "-1"], "non-negative"),
    (["run", "--method", "hmm", "--env", "pointmass", "--seeds", "x"], "invalid int"),
    (["run", "--method", "hmm", "--env", "pointmass", "--profile", "huge"], "unknown profile"),
    (["run", "--method", "hmm", "--env", "pointmass", "--workers", "0"], "--workers"),
    (["collect", "--env", "nope"], "unknown env"),
    (["show", "no-such-run"], "no run"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, needle):
    results = tmp_path / "results"
    cmd = [*args, "--results", str(results)] if args[0] in ("run", "show") else args
    proc = bench(*cmd)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert not results.exists()


def test_run_leaderboard_show_end_to_end(tmp_path):
    results, out = tmp_path / "results", tmp_path / "boards"
    proc = bench("run", "--method", "oracle", "--method", "random", "--env", "pointmass", "--profile", "smoke",
                 "--seed", "0", "--results", str(results), "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(line) for line in (results / "records.jsonl").read_text().splitlines()]
    assert {r["method"] for r in lines} == {"oracle", "random"}
    for key in ("run_id", "method", "env", "seed", "profile", "status", "error", "metrics", "params",
                "wall_time_s", "started_at", "version", "git_commit"):
        assert key in lines[0]
    oracle = next(r for r in lines if r["method"] == "oracle")
    assert oracle["metrics"]["levenshtein_accuracy"] == 1.0
    proc = bench("leaderboard", "--results", str(results), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader((out / "mode_id.csv").open()))
    assert {r["method"] for r in rows} == {"oracle", "random"}
    assert {"env", "method", "profile", "n_seeds", "levenshtein_accuracy_mean",
            "levenshtein_accuracy_std"} <= set(rows[0])
    show = bench("show", oracle["run_id"], "--results", str(results))
    assert show.returncode == 0 and oracle["run_id"] in show.stdout
