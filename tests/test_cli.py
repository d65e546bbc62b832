from __future__ import annotations

import csv
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from bench.hparams import run_params
from bench.metrics import METRIC_KEYS
from envs import ENVS

ROOT = Path(__file__).resolve().parent.parent


def bench(*args: str, cwd: Path = ROOT, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env=None if env is None else {**os.environ, **env})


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
    (["run", "--method", "hmm", "--env", "pointmass", "--seed", "109-100"], "empty seed range"),
    (["run", "--method", "hmm", "--env", "pointmass", "--seed", "1o0"], "invalid seed"),
    (["run", "--method", "hmm", "--env", "pointmass", "--profile", "huge"], "unknown profile"),
    (["run", "--method", "hmm", "--env", "pointmass", "--workers", "0"], "--workers"),
    (["collect", "--env", "nope"], "unknown env"),
    (["collect", "--env", "pointmass", "--profile", "huge"], "unknown profile"),
    (["collect", "--env", "toy-switching", "--seed", "-1"], "non-negative"),
    (["show", "no-such-run"], "no run"),
    (["merge", "no-such-folder"], "no records file"),
    (["tune", "--method", "hmm", "--env", "pointmass", "--trials", "1", "--workers", "0"], "--workers"),
    (["tune", "--method", "hmm", "--env", "pointmass", "--trials", "1", "--executor", "slurm"], "unknown executor"),
    (["frobnicate"], "invalid choice"),
    (["run", "--method", "swmpo", "--env", "pointmass", "--set", "swmpo.obs_dims=[99]"], "dim 99 does not exist"),
    (["run", "--method", "swmpo", "--env", "toy-switching", "--set", "swmpo.error_dims=dynamics"],
     "names no dynamics_dims"),
    (["run", "--method", "hmm", "--env", "pointmass", "--set", "obs_dims=velocity"], "non-empty list"),
    (["run", "--method", "swmpo", "--env", "pointmass", "--preset", "nope"], "no method of this run declares"),
    (["run", "--method", "swmpo", "--env", "pointmass", "--preset", "swmpo.nope"], "unknown preset 'nope'"),
    (["tune", "--method", "hmm", "--env", "pointmass", "--trials", "1", "--dev-seeds", "1"], "at least 2"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, needle):
    """Every command runs in an empty folder with its own data folder (and results folder where
    it takes one), so anything written, wherever the default paths point, would show."""
    work, data, results = tmp_path / "work", tmp_path / "data", tmp_path / "results"
    work.mkdir()
    cmd = [*args, "--results", str(results)] if args[0] in ("run", "show") else args
    proc = bench(*cmd, cwd=work, env={"MODEBENCH_DATA": str(data), "MINARI_DATASETS_PATH": str(data)})
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"] and not any(work.iterdir())


def test_seed_ranges_expand_in_order_beside_single_seeds():
    from bench.cli import build_parser

    run = build_parser().parse_args(["run", "--method", "hmm", "--env", "pointmass",
                                     "--seed", "100-103", "--seed", "7"])
    assert run.seed == [100, 101, 102, 103, 7]
    tune = build_parser().parse_args(["tune", "--method", "hmm", "--env", "pointmass", "--trials", "1",
                                      "--seed", "1000-1001", "--confirm", "1", "--confirm-seed", "1002-1004"])
    assert tune.seed == [1000, 1001] and tune.confirm_seed == [1002, 1003, 1004]


def test_collect_writes_to_the_data_folder_it_is_given(tmp_path):
    """The counterpart of the check above: the same command with good input does write there."""
    data = tmp_path / "data"
    proc = bench("collect", "--env", "toy-switching", "--profile", "smoke", cwd=tmp_path,
                 env={"MODEBENCH_DATA": str(data)})
    assert proc.returncode == 0, proc.stderr
    spec = ENVS.spec("toy-switching")
    ids = sorted(p.name for p in (data / "modebench").iterdir() if p.is_dir())
    assert len(ids) == len(spec.offline_variants) + 2  # offline variants, active budget, test episodes
    assert all(ident.startswith("toy-switching-") and "-n" in ident for ident in ids)
    assert "offline (pooled)" in proc.stdout


def test_run_leaderboard_show_end_to_end(tmp_path):
    results, out = tmp_path / "results", tmp_path / "boards"
    proc = bench("run", "--method", "oracle", "--method", "random", "--env", "pointmass", "--profile", "smoke",
                 "--seed", "0", "--results", str(results), "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(line) for line in (results / "records.jsonl").read_text().splitlines()]
    assert sorted(r["method"] for r in lines) == ["oracle", "random"]
    budget = ENVS.spec("pointmass").budget("smoke")
    for r in lines:  # what was asked for, and what the smoke profile's budget says
        assert (r["env"], r["profile"], r["seed"], r["status"], r["task"]) == ("pointmass", "smoke", 0, "ok", "modes")
        assert r["params"] == json.loads(json.dumps(run_params(r["method"], "pointmass")))
        assert (r["protocol"]["offline_episodes"], r["protocol"]["test_episodes"], r["protocol"]["episode_steps"]) \
            == (budget.offline_episodes, budget.test_episodes, budget.episode_steps)
        assert r["wall_time_s"] >= r["metrics"]["fit_time_s"] + r["metrics"]["predict_time_s"]
    oracle = next(r for r in lines if r["method"] == "oracle")
    random = next(r for r in lines if r["method"] == "random")
    assert all(oracle["metrics"][k] == 1.0 for k in METRIC_KEYS)
    assert random["metrics"]["levenshtein_accuracy"] < 0.9
    proc = bench("leaderboard", "--results", str(results), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = {r["method"]: r for r in csv.DictReader((out / "mode_id.csv").open())}
    assert set(rows) == {"oracle", "random"} and not (out / "rl.csv").exists()
    for method, record in (("oracle", oracle), ("random", random)):
        assert rows[method]["n_seeds"] == "1" and rows[method]["levenshtein_accuracy_std"] == "0.0000"
        assert float(rows[method]["levenshtein_accuracy_mean"]) == pytest.approx(
            record["metrics"]["levenshtein_accuracy"], abs=5e-5)
    show = bench("show", oracle["run_id"][:20], "--results", str(results))
    assert show.returncode == 0, show.stderr
    shown = json.loads(show.stdout[: show.stdout.rindex("}") + 1])
    assert shown["run_id"] == oracle["run_id"] and shown["metrics"] == oracle["metrics"]
    assert shown["test_errors_by_switch_distance"] == oracle["info"]["test_errors_by_switch_distance"]


def test_diagnose_reports_identifiability_distinctness_and_the_kind_of_modes(capsys):
    from bench.cli import main

    assert main(["diagnose", "--env", "toy-switching", "--profile", "smoke"]) == 0
    out = capsys.readouterr().out
    assert "toy-switching: identifiability" in out and "own model" in out
    assert "from o alone (forest)" in out and "modes declared dynamic" in out


@pytest.mark.parametrize("command", [["run", "--method", "random", "--env", "toy-switching", "--profile", "smoke"],
                                     ["leaderboard"], ["report"], ["show", "some-run"],
                                     ["tune", "--method", "hmm", "--env", "toy-switching", "--trials", "1"]])
def test_results_that_name_a_file_is_one_line_and_the_file_is_untouched(tmp_path, command):
    results = tmp_path / "records.jsonl"
    results.write_text("{}\n")
    proc = bench(*command, "--results", str(results), cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "is a file" in lines[0], proc.stderr
    assert results.read_text() == "{}\n" and sorted(p.name for p in tmp_path.iterdir()) == ["records.jsonl"]


def test_run_says_what_it_will_cost_and_names_the_best_preset_first(tmp_path):
    """Before anything runs: the run count and a rough time per run (from earlier records), and
    for a method run without a preset on an env whose best is one, a line naming it."""
    proc = bench("run", "--method", "random", "--env", "toy-switching", "--profile", "smoke", "--seeds", "2",
                 "--results", str(tmp_path))
    assert proc.returncode == 0 and "2 run(s) to do:" in proc.stderr, proc.stderr
    line = next(x for x in proc.stderr.splitlines() if "2 x random modes on toy-switching (smoke): " in x)
    assert line.endswith(" a run") and "roughly" in proc.stderr  # random's rate in the committed records
    dry = bench("run", "--method", "random", "--env", "pointmass", "--profile", "smoke", "--results",
                str(tmp_path / "dry"), "--dry-run")
    assert dry.returncode == 0 and "run(s) to do:" in dry.stderr and not (tmp_path / "dry").exists()
    from bench.cli import _best_preset_hints
    from bench.harness import make_specs

    (spec,) = make_specs(["swmpo"], ["lidar-racing"], [0], "quick", tasks=["modes"])
    (hint,) = _best_preset_hints([spec], [])
    assert "preset 'dynamics-sticky'" in hint and "--preset best" in hint
    assert _best_preset_hints([spec], ["best"]) == []


def test_the_estimate_prefers_the_same_runs_then_the_methods_rate():
    import dataclasses

    from bench import estimate, records
    from bench.harness import make_specs

    specs = make_specs(["hmm"], ["pointmass", "toy-switching"], [0, 1], "quick")
    base = records.RunRecord("x", "hmm", "pointmass", 5, "quick", "ok", None, {}, {}, {}, 40.0, "", "", "")
    history = [base, dataclasses.replace(base, wall_time_s=60.0), dataclasses.replace(base, profile="smoke")]
    per_run = estimate.estimate(specs, history)
    assert per_run[("hmm", "pointmass", "modes")] == 50.0  # the median of the same method x env x profile
    same = dataclasses.replace(base, wall_time_s=7.0, params=json.loads(json.dumps(specs[0].params)))
    assert estimate.estimate(specs, [*history, same])[("hmm", "pointmass", "modes")] == 7.0  # its own config
    # toy-switching: none of its own, so hmm's seconds per training transition on pointmass x its budget
    rate = statistics.median([40.0, 60.0, 40.0 * estimate._units("pointmass", "quick", "modes")
                              / estimate._units("pointmass", "smoke", "modes")]) \
        / estimate._units("pointmass", "quick", "modes")
    assert per_run[("hmm", "toy-switching", "modes")] == pytest.approx(rate * estimate._units("toy-switching",
                                                                                              "quick", "modes"))
    assert estimate.estimate(specs, [])[("hmm", "pointmass", "modes")] is None
    lines = estimate.describe(specs, [], workers=2)
    assert lines[0] == "4 run(s) to do:" and "no earlier record to estimate from" in lines[1]
    assert not any("roughly" in line for line in lines)
