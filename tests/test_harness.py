"""The smoke matrix (every env x every ``modes`` method) and the harness's guarantees."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tiers

from bench import records, suite
from bench.harness import make_specs, run_one
from bench.hparams import HParamError, run_params
from bench.metrics import METRIC_KEYS
from bench.rollout import make_env, n_agents
from bench.specs import MethodSpec, RunSpec
from envs import ENVS
from methods import METHODS
from methods.base import ModeMethod

ROOT = Path(__file__).resolve().parent.parent
MODE_METHODS = [m.id for m in METHODS if "modes" in m.capabilities]


def never_terminates(env_id: str) -> bool:
    """The env module says so: its task's ``termination_fn`` is ``envs._common.never_terminates``
    (episodes end only at the time limit), so every episode is the budget's length."""
    from bench.registry import load_entry_point
    from envs._common import never_terminates as never

    return getattr(load_entry_point(ENVS.spec(env_id).entry_point), "termination_fn", None) is never


REFERENCES = ("oracle", "random")  # every env runs these in the fast tier too
FAST_PAIRS = tiers.covering(ENVS.ids(), MODE_METHODS, REFERENCES)


def test_the_fast_tier_covers_every_env_and_method():
    assert {e for e in ENVS.ids() if never_terminates(e)} >= {"toy-switching", "salamander"}
    assert {m for _, m in FAST_PAIRS} == set(MODE_METHODS)
    for env in ENVS.ids():
        methods = {m for e, m in FAST_PAIRS if e == env}
        assert set(REFERENCES) <= methods and methods - set(REFERENCES), env


@pytest.mark.parametrize("env, method", tiers.product(ENVS.ids(), MODE_METHODS, FAST_PAIRS))
def test_smoke_matrix(env, method):
    spec = make_specs([method], [env], [0], "smoke")[0]
    record = run_one(spec)
    assert record.status == "ok", record.error
    assert set(METRIC_KEYS) <= set(record.metrics)
    # The run used the smoke profile's budget: every episode is the budget's length where the env
    # never terminates, and none is longer elsewhere.
    env_spec, budget = ENVS.spec(env), ENVS.spec(env).budget("smoke")
    made = make_env(env, env_spec.active_variant[0])
    agents = n_agents(made)  # a parallel env's data holds one episode per agent
    made.close()
    n_train = (budget.offline_episodes * len(env_spec.offline_variants) + budget.active_episodes) * agents
    n_test = budget.test_episodes * agents
    train, test = record.info["train_transitions"], record.info["test_transitions"]
    if never_terminates(env):
        assert (train, test) == (n_train * budget.episode_steps, n_test * budget.episode_steps)
    assert 0 < train <= n_train * budget.episode_steps and 0 < test <= n_test * budget.episode_steps
    assert json.loads(record.to_json())["params"] == json.loads(json.dumps(run_params(method, env, profile="smoke")))
    # Times are parts of the wall time; memory is a Python process's (MiB, not KiB or bytes).
    assert record.metrics["fit_time_s"] + record.metrics["predict_time_s"] <= record.wall_time_s
    assert 50 < record.info["max_rss_mb"] < 24 * 1024
    if method == "oracle":
        assert all(record.metrics[k] == 1.0 for k in METRIC_KEYS), record.metrics


def test_same_seed_gives_same_metrics():
    spec = make_specs(["hmm"], ["pointmass"], [1], "smoke")[0]
    first, second = run_one(spec), run_one(spec)
    assert first.status == second.status == "ok"
    assert {k: first.metrics[k] for k in METRIC_KEYS} == {k: second.metrics[k] for k in METRIC_KEYS}


def test_hmm_beats_random_on_pointmass_on_every_seed():
    """Measured on the smoke profile, seeds 0-3: hmm 0.993-1.000 levenshtein accuracy, random
    0.37-0.53; margins 0.47-0.63. A harness that scored the wrong labels, mixed up episodes or
    handed hmm other data would lose the margin."""
    seeds = [0, 1, 2, 3]
    scores = {m: [run_one(s).metrics["levenshtein_accuracy"] for s in make_specs([m], ["pointmass"], seeds, "smoke")]
              for m in ("hmm", "random")}
    assert min(scores["hmm"]) >= 0.95 and max(scores["random"]) <= 0.7, scores
    assert min(h - r for h, r in zip(scores["hmm"], scores["random"])) > 0.3, scores


class SleepyModes(ModeMethod):
    """A test method that takes known times and records what the harness handed it."""

    seen: dict = {}

    def __init__(self, fit_seconds: float = 0.4, predict_seconds: float = 0.05, n_modes: int | None = None,
                 seed: int = 0):
        self.fit_seconds = fit_seconds
        self.predict_seconds = predict_seconds
        self.n_modes = n_modes
        self.seed = seed

    def fit(self, dataset):
        SleepyModes.seen.update(offline=len(dataset.offline), active=len(dataset.active),
                                labelled=[ep.modes is not None for ep in dataset.episodes], test=[])
        time.sleep(self.fit_seconds)
        return self

    def predict_modes(self, episode):
        SleepyModes.seen["test"].append(episode.modes is not None)
        time.sleep(self.predict_seconds)
        return np.zeros(len(episode), dtype=np.int64)


def _rss_mib(field: str) -> float:
    line = next(x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith(field))
    return int(line.split()[1]) / 1024


def test_times_memory_and_data_are_what_the_run_took(monkeypatch):
    monkeypatch.setitem(suite.methods()._specs, "sleepy", MethodSpec("sleepy", f"{__name__}:SleepyModes"))
    spec = make_specs(["sleepy"], ["toy-switching"], [0], "smoke")[0]
    run_one(spec)  # collects the datasets, so the timed run below reads them from the cache
    budget = ENVS.spec("toy-switching").budget("smoke")
    rss_before = _rss_mib("VmRSS")
    t0 = time.perf_counter()
    record = run_one(spec)
    elapsed = time.perf_counter() - t0
    assert record.status == "ok", record.error
    fit, predict = record.metrics["fit_time_s"], record.metrics["predict_time_s"]
    assert 0.4 <= fit < 0.4 + 0.3 and 0.05 * budget.test_episodes <= predict < 0.05 * budget.test_episodes + 0.3
    assert fit + predict <= record.wall_time_s <= elapsed and record.wall_time_s < fit + predict + 2.0
    assert rss_before - 1 <= record.info["max_rss_mb"] <= _rss_mib("VmHWM") + 1
    # It was fitted on the protocol's budget without labels and shown the test episodes without them.
    assert SleepyModes.seen["offline"] == budget.offline_episodes * len(ENVS.spec("toy-switching").offline_variants)
    assert SleepyModes.seen["active"] == budget.active_episodes and not any(SleepyModes.seen["labelled"])
    assert SleepyModes.seen["test"] == [False] * budget.test_episodes


class BrokenModes(SleepyModes):
    def fit(self, dataset):
        raise RuntimeError("the fit broke")


def test_a_spec_carries_its_settings_label_into_its_record_outside_its_run_id():
    """The label is computed once, when the spec is made, from the defaults then; the record stores
    it (the boards read it from there), and it is not hashed: the params already determine it."""
    default, tuned = make_specs(["random"], ["toy-switching"], [0], "smoke") \
        + make_specs(["random"], ["toy-switching"], [0], "smoke", {"stickiness": 0.5})
    assert (default.settings, tuned.settings) == ("default", "stickiness=0.5")
    assert run_one(tuned).settings == "stickiness=0.5"
    unlabelled = json.loads(json.dumps(tuned.to_dict()))
    unlabelled["settings"] = ""
    assert RunSpec.from_dict(unlabelled).run_id == tuned.run_id


def test_a_failing_run_is_recorded_not_raised(monkeypatch):
    monkeypatch.setitem(suite.methods()._specs, "broken", MethodSpec("broken", f"{__name__}:BrokenModes"))
    record = run_one(make_specs(["broken"], ["toy-switching"], [0], "smoke")[0])
    assert record.status == "failed" and record.error == "RuntimeError: the fit broke" and record.metrics == {}
    json.loads(record.to_json())
    # A hyperparameter out of its range is rejected when the matrix is built, before anything runs.
    with pytest.raises(HParamError, match="stickiness"):
        make_specs(["random"], ["toy-switching"], [0], "smoke", {"stickiness": 1.5})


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


def test_a_multi_agent_run_reports_every_agent_and_the_pooled_metrics():
    from bench.harness import make_specs, run_one

    (spec,) = make_specs(["random"], ["multi-pointmass"], [0], "smoke")
    record = run_one(spec)
    assert record.status == "ok", record.error
    for agent in (0, 1):
        assert 0.0 <= record.metrics[f"agent{agent}/levenshtein_accuracy"] <= 1.0
        assert f"agent{agent}/pooled_weighted_f1" in record.metrics
    assert "pooled_accuracy" in record.metrics
