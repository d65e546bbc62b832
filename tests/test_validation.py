"""Reliability: hyperparameter ranges and choices fail before any run; library warnings and log
lines go into the run's record, not the terminal; the gymnasium registration works as the
README says in a fresh interpreter."""

from __future__ import annotations

import logging
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from bench import harness, suite
from bench.harness import make_specs, run_one
from bench.hparams import HParamError, method_class, resolve, signature_defaults

ROOT = Path(__file__).resolve().parent.parent
METHOD_TASKS = [(m.id, t) for m in suite.methods() for t in m.capabilities]


@pytest.mark.parametrize("method, task", METHOD_TASKS, ids=[f"{m}-{t}" for m, t in METHOD_TASKS])
def test_declared_defaults_satisfy_their_constraints(method, task):
    cls = method_class(method)
    unknown = set(getattr(cls, "param_constraints", {})) - set(signature_defaults(cls))
    assert not unknown, f"constraints on parameters {cls.__name__} does not take: {unknown}"
    for env in suite.envs():
        resolve(method, env.id, task=task)  # code defaults and every YAML entry


@pytest.mark.parametrize("method, override, task", [
    ("hmm", {"n_iter": -5}, "modes"),
    ("hmm", {"n_iter": 0}, "modes"),
    ("hmm", {"n_restarts": 0}, "modes"),
    ("hmm", {"tol": -1e-3}, "modes"),
    ("hmm", {"decode": "smooth"}, "modes"),
    ("hmm", {"covariance_type": "fulll"}, "modes"),
    ("hmm", {"n_modes": 0}, "modes"),
    ("random", {"stickiness": 1.0}, "modes"),
    ("random", {"stickiness": -0.1}, "modes"),
    ("swmpo", {"decode": "bogus"}, "modes"),
    ("swmpo", {"predicate_features": "errors"}, "modes"),
    ("swmpo", {"n_restarts": 0}, "modes"),
    ("swmpo", {"eq1_epochs": 0}, "modes"),
    ("swmpo", {"max_steps": 0}, "modes"),
    ("swmpo", {"n_modes": "many"}, "modes"),
    ("swmpo", {"rollout_horizon": 0}, "control"),
    ("sac", {"sac_learning_rate": 0}, "control"),
    ("sac", {"sac_batch_size": 0}, "control"),
    ("mbrl", {"rollout_horizon": 0}, "control"),
    ("mbrl", {"real_ratio": 1.5}, "control"),
    ("mbrl", {"real_ratio": -0.1}, "control"),
    ("mbrl", {"model_lr": -1e-3}, "control"),
    ("arhmm", {"num_em_iters": 0}, "modes"),
    ("slds", {"num_iters": 0}, "modes"),
    ("rslds", {"posterior_iters": 0}, "modes"),
])
def test_out_of_range_values_fail_before_any_run(method, override, task):
    key = next(iter(override))
    with pytest.raises(HParamError, match=rf"^{method}: {key} must be .*, got .* \(--set\)$") as info:
        resolve(method, "pointmass", override, task)
    assert "\n" not in str(info.value)
    if method in ("hmm", "random", "swmpo", "sac", "mbrl"):  # make_specs is where the CLI meets it
        with pytest.raises(HParamError):
            make_specs([method], ["pointmass"], [0], "smoke", {f"{method}.{key}": override[key]}, [task])


@pytest.mark.parametrize("method, override, task", [
    ("random", {"stickiness": 0.0}, "modes"),
    ("hmm", {"tol": 0.0, "n_iter": 1, "decode": "filter", "covariance_type": "diag"}, "modes"),
    ("swmpo", {"n_modes": "auto", "eps": None, "tree_max_depth": None, "primitive_depth": 0}, "modes"),
    ("swmpo", {"rollout_horizon": 0}, "modes"),  # a control-only setting is not a modes run's
    ("mbrl", {"real_ratio": 1.0, "rollout_horizon": 1}, "control"),
])
def test_values_at_the_edges_are_accepted(method, override, task):
    params = resolve(method, "pointmass", override, task)
    assert all(params[k] == v for k, v in override.items() if k in params)


def test_cli_rejects_out_of_range_value_with_one_line(tmp_path):
    results = tmp_path / "results"
    proc = subprocess.run([sys.executable, "-m", "bench.cli", "run", "--method", "hmm", "--env", "pointmass",
                           "--profile", "smoke", "--seed", "0", "--set", "hmm.n_iter=-5", "--results", str(results)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().splitlines() == ["bench: error: hmm: n_iter must be in [1, inf), got -5 (--set)"]
    assert not results.exists()


def _noisy_evaluator(spec):
    log = logging.getLogger("hmmlearn.base")
    for i in range(40):  # the same message with other numbers: one entry
        log.warning("Model is not converging.  Current: %s is not greater than %s. Delta is %s", -i, 1.5 - i, -0.1)
    for i in range(30):  # distinct messages past the cap: counted, not kept
        log.warning(f"distinct message {'x' * i}")
    warnings.warn("a library warning", RuntimeWarning, stacklevel=1)
    logging.getLogger("some.lib").info("below WARNING: not kept")
    return {"levenshtein_accuracy": 1.0}, {}, {}


def test_warnings_and_log_lines_go_into_the_record_not_the_terminal(monkeypatch, capfd):
    monkeypatch.setitem(harness.EVALUATORS, "modes", _noisy_evaluator)
    spec = make_specs(["oracle"], ["toy-switching"], [0], "smoke")[0]
    root_handlers = list(logging.getLogger().handlers)
    # pytest's own log capture would take the records otherwise; the CLI has no handler at all.
    logging.getLogger().handlers = []
    try:
        record = run_one(spec)
    finally:
        logging.getLogger().handlers = root_handlers
    out, err = capfd.readouterr()
    assert "not converging" not in err and "library warning" not in err and "distinct" not in err, err
    caught = record.info["warnings"]
    assert record.status == "ok" and len(caught) == harness.MAX_WARNINGS + 1
    assert caught[0] == "hmmlearn.base: Model is not converging.  Current: 0 is not greater than 1.5. " \
                        "Delta is -0.1 (x40)"
    assert not any("below WARNING" in c for c in caught)
    assert re.fullmatch(r"\.\.\. and \d+ more warning\(s\)", caught[-1])
    assert run_one(spec).info["warnings"] == caught  # a second run in the process records them again


def test_warning_in_a_real_run_is_recorded(monkeypatch):
    def evaluator(spec):
        import numpy as np

        np.log(np.zeros(1))  # numpy's RuntimeWarning: divide by zero
        return {"levenshtein_accuracy": 1.0}, {}, {}

    monkeypatch.setitem(harness.EVALUATORS, "modes", evaluator)
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        record = run_one(make_specs(["oracle"], ["toy-switching"], [0], "smoke")[0])
    assert any("divide by zero" in w for w in record.info["warnings"])


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_gymnasium_snippet_runs_in_a_fresh_interpreter():
    snippets = [s for s in _python_blocks((ROOT / "README.md").read_text()) if "gymnasium.make" in s]
    assert snippets, "README shows no runnable gymnasium.make example"
    for snippet in snippets:
        proc = subprocess.run([sys.executable, "-c", snippet], cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("code", [
    "import gymnasium, envs\ngymnasium.register_envs(envs)\nenv = gymnasium.make('modebench/PointMass-v0')",
    "import gymnasium\nenv = gymnasium.make('envs:modebench/PointMass-v0')",
], ids=["import-envs", "module-prefix"])
def test_gymnasium_make_in_a_fresh_interpreter(code):
    check = code + "\n_, info = env.reset(seed=0)\nassert 'mode' in info\nprint(env.spec.id)"
    proc = subprocess.run([sys.executable, "-c", check], cwd="/", capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == "modebench/PointMass-v0", proc.stderr
