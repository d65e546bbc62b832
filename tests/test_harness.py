"""The smoke matrix (every env x every ``modes`` method) and the harness's guarantees."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench import records
from bench.harness import make_specs, run_one
from bench.metrics import METRIC_KEYS
from envs import ENVS
from methods import METHODS

ROOT = Path(__file__).resolve().parent.parent
MODE_METHODS = [m.id for m in METHODS if "modes" in m.capabilities]


@pytest.mark.parametrize("method", MODE_METHODS)
@pytest.mark.parametrize("env", ENVS.ids())
def test_smoke_matrix(env, method):
    spec = make_specs([method], [env], [0], "smoke")[0]
    record = run_one(spec)
    assert record.status == "ok", record.error
    assert set(METRIC_KEYS) <= set(record.metrics)
    assert all(0.0 <= record.metrics[k] <= 1.0 for k in ("levenshtein_accuracy", "accuracy"))
    assert record.params == spec.params and record.protocol == spec.protocol
    json.loads(record.to_json())  # the record serialises
    assert record.metrics["fit_time_s"] >= 0 and record.info["max_rss_mb"] > 0
    if method == "oracle":
        assert record.metrics["levenshtein_accuracy"] == 1.0


def test_same_seed_gives_same_metrics():
    spec = make_specs(["hmm"], ["pointmass"], [1], "smoke")[0]
    first, second = run_one(spec), run_one(spec)
    assert first.status == second.status == "ok"
    assert {k: first.metrics[k] for k in METRIC_KEYS} == {k: second.metrics[k] for k in METRIC_KEYS}


def test_hmm_beats_random_on_pointmass():
    scores = {}
    for method in ("hmm", "random"):
        recs = [run_one(s) for s in make_specs([method], ["pointmass"], [0, 1], "smoke")]
        scores[method] = sum(r.metrics["levenshtein_accuracy"] for r in recs) / len(recs)
    assert scores["hmm"] > scores["random"] + 0.1, scores


def test_a_failing_run_is_recorded_not_raised():
    spec = make_specs(["random"], ["toy-switching"], [0], "smoke", {"stickiness": 1.5})[0]
    record = run_one(spec)
    assert record.status == "failed" and "stickiness" in record.error


def test_time_limit_fails_the_run_with_a_reason():
    spec = make_specs(["hmm"], ["pointmass"], [0], "smoke", {"n_iter": 100000, "tol": 0.0, "n_restarts": 50})[0]
    spec.protocol["fit_time_limit_s"] = 0.5
    record = run_one(spec)
    assert record.status == "failed" and "time limit" in record.error


def _bench(*args: str, results: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "bench.cli", *args, "--results", str(results)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_resume_after_sigkill_loses_and_duplicates_nothing(tmp_path):
    args = ("run", "--method", "hmm", "--method", "random", "--env", "toy-switching", "--profile", "smoke",
            "--seeds", "4", "--workers", "1")
    proc = _bench(*args, results=tmp_path, start_new_session=True)
    path = records.records_path(tmp_path)
    deadline = time.time() + 120
    while time.time() < deadline and len(records.load(tmp_path)) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = records.load(tmp_path)
    assert 2 <= len(before) < 8, "the matrix should be killed part-way"
    out, err = _bench(*args, results=tmp_path).communicate(timeout=300)
    after = records.load(tmp_path)
    ids = [r.run_id for r in after]
    assert len(ids) == len(set(ids)) == 8, (out, err)
    assert [r.run_id for r in after[: len(before)]] == [r.run_id for r in before]
    assert all(r.status == "ok" for r in after)
    assert path.read_text().endswith("\n")


def test_process_pool_gives_the_same_records_as_in_process(tmp_path):
    from bench.executors import execute

    specs = make_specs(["hmm"], ["toy-switching"], [0, 1], "smoke")
    pooled = {r.run_id: r.metrics["levenshtein_accuracy"] for r in execute(specs, "local", 2)}
    serial = {r.run_id: r.metrics["levenshtein_accuracy"] for r in execute(specs, "local", 1)}
    assert pooled == serial


def test_pool_workers_exit_when_the_matrix_process_is_killed(tmp_path):
    args = ("run", "--method", "hmm", "--env", "pointmass", "--profile", "smoke", "--seeds", "4", "--workers", "2",
            "--set", "n_iter=100000", "--set", "tol=0.0")
    proc = _bench(*args, results=tmp_path, start_new_session=True)
    deadline = time.time() + 120
    workers: list[int] = []
    while time.time() < deadline and len(workers) < 2:
        out = subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "spawn_main"], capture_output=True, text=True)
        workers = [int(p) for p in out.stdout.split()]
        time.sleep(0.2)
    assert len(workers) == 2
    os.kill(proc.pid, signal.SIGKILL)  # the matrix process only: its workers must notice
    proc.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(os.path.exists(f"/proc/{w}") for w in workers):
        time.sleep(0.2)
    alive = [w for w in workers if os.path.exists(f"/proc/{w}")]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive


def test_missing_optional_extra_is_a_clear_error_before_anything_runs(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ssm" else real(name, *a))
    with pytest.raises(RuntimeError, match="needs the optional 'ssm' extra.*no-build-isolation"):
        make_specs(["slds"], ["toy-switching"], [0], "smoke")
    make_specs(["hmm"], ["toy-switching"], [0], "smoke")  # methods without the extra are unaffected
