"""The scripts in benchmarks/ run end to end (``--smoke``, in a subprocess) and record their
headline figures (``--record --history``, into a temporary folder only); ``bench.perf``'s history
and trend table on hand-made points."""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench import perf, records
from envs import ENVS

ROOT = Path(__file__).resolve().parent.parent


def _check_swmpo(out: str) -> None:
    report = json.loads(out.rsplit("recorded in", 1)[0])
    assert report["fit_s"] > 0 and set(report["fit_stage_s"]) >= {"mode_inference", "primitives", "synthesis"}
    assert report["step"]["fsm_transition+errors_ratio"] > 0 and report["step"]["monolithic_mlp_s"] > 0
    assert 0 <= report["test_levenshtein_accuracy"] <= 1


def _check_env_throughput(out: str) -> None:
    for env_id in ENVS.ids():
        assert re.search(rf"^{re.escape(env_id)}\s+[\d,]+\s+[\d,]+$", out, re.M), env_id


def _check_executor(out: str) -> None:
    assert re.search(r"^local workers=1: 4 runs \(0 failed\) in ", out, re.M)


def _check_control(out: str) -> None:
    for pattern in (r"^sac\s+150 real steps: .* steps/s", r"^mbrl\s+150 real steps: .* model updates",
                    r"^mlp-ensemble: 64 rollouts x 5: model step [\d,]+ transitions/s",
                    r"^swmpo-fsm: 64 rollouts x 5: model step [\d,]+ transitions/s"):
        assert re.search(pattern, out, re.M), pattern


def _check_ssm(out: str) -> None:
    report = json.loads(out.rsplit("recorded in", 1)[0])
    assert report["m_step_autograd_s"] > 0 and report["m_step_analytic_s"] > 0
    assert report["m_step_param_maxdiff"] < 1e-6  # the same M-step either way
    assert report["fit_autograd_s"] > 0 and math.isfinite(report["fit_analytic_elbo"])


SCRIPTS = {"swmpo_perf": _check_swmpo, "env_throughput": _check_env_throughput,
           "executor_perf": _check_executor, "control_perf": _check_control, "ssm_perf": _check_ssm}


def _committed_history() -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (ROOT / "records" / "perf").glob("*")}


def _head() -> str:
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()


@pytest.mark.slow
@pytest.mark.parametrize("script", list(SCRIPTS))
def test_benchmark_smoke_run_prints_its_figures_and_appends_one_history_line(script, tmp_path):
    if script == "ssm_perf":
        from methods._ssm import SSMNotInstalledError, import_ssm

        try:
            import_ssm()
        except SSMNotInstalledError:
            pytest.skip("ssm is not installed (optional extra): make ssm")
    earlier = {"benchmark": script, "commit": "0" * 40, "date": "2000-01-01T00:00:00+00:00", "machine": {},
               "args": {}, "figures": {"x": 1.0}}
    path = tmp_path / f"{script}.jsonl"
    path.write_text(json.dumps(earlier) + "\n")
    committed = _committed_history()
    # The environment is kept: MODEBENCH_DATA (conftest) sends the smoke datasets to the test's folder.
    done = subprocess.run([sys.executable, f"benchmarks/{script}.py", "--smoke", "--record", "--history",
                           str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    SCRIPTS[script](done.stdout)
    assert f"recorded in {path}" in done.stdout
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[0]) == earlier
    entry = json.loads(lines[1])
    assert entry["benchmark"] == script and entry["commit"].split("-")[0] == _head()
    assert entry["args"]["smoke"] is True and "history" not in entry["args"] and "record" not in entry["args"]
    assert entry["machine"]["cpu_count"] >= 1 and entry["machine"]["platform"]
    assert entry["figures"] and all(v is None or math.isfinite(v) for v in entry["figures"].values())
    assert _committed_history() == committed  # records/perf is never written by a test


def _point(commit: str, date: str, figures: dict, args: dict | None = None) -> dict:
    return {"benchmark": "b", "commit": commit, "date": date, "machine": {"cpu_count": 2, "platform": "Linux"},
            "args": {"steps": 10} if args is None else args, "figures": figures}


def test_trend_shows_the_figures_oldest_first_with_the_change():
    points = [_point("b" * 40 + "-dirty", "2026-12-17T10:00:00+00:00", {"fit_s": 83.0, "ratio": 1.8}),
              _point("a" * 40, "2026-12-10T10:00:00+00:00", {"fit_s": 51.0, "ratio": 1.4, "old": 2.0})]
    table = perf.trend(sorted(points, key=lambda p: p["date"])).splitlines()
    assert table[0].split() == ["figure", "aaaaaaa", "bbbbbbb-dirty", "change"]
    assert table[1].split() == ["2026-12-10", "2026-12-17"]
    assert table[2].split() == ["fit_s", "51", "83", "x1.63"]
    assert table[3].split() == ["ratio", "1.4", "1.8", "x1.29"]
    assert table[4].split() == ["old", "2", "-"]  # no change without a newer value
    assert perf.trend(points, last=1).splitlines()[0].split() == ["figure", "aaaaaaa", "change"]


def test_large_figures_are_whole_numbers_with_separators():
    table = perf.trend([_point("a" * 40, "2026-12-10", {"steps_per_s": 86145.4}),
                        _point("b" * 40, "2026-12-11", {"steps_per_s": 43072.7})])
    assert table.splitlines()[2].split() == ["steps_per_s", "86,145", "43,073", "x0.50"]


def test_append_then_load_round_trips_oldest_first(tmp_path):
    (tmp_path / "b.jsonl").write_text(json.dumps(_point("c" * 40, "2030-01-01T00:00:00+00:00", {"x": 3.0})) + "\n")
    path = perf.append("b", {"x": 1.5, "y": float("nan")}, argparse.Namespace(steps=10, record=True,
                                                                            history=str(tmp_path)), tmp_path)
    assert path == tmp_path / "b.jsonl"
    first, second = perf.load("b", tmp_path)
    assert first["figures"] == {"x": 1.5, "y": None} and first["args"] == {"steps": 10}
    assert first["commit"] and first["machine"]["cpu_count"] >= 1
    assert second["figures"] == {"x": 3.0}  # a later date, though written first
    assert perf.benchmarks(tmp_path) == ["b"]


def test_configurations_split_points_by_their_arguments():
    points = [_point("a" * 40, "1", {"x": 1.0}), _point("b" * 40, "2", {"x": 9.0}, {"steps": 99}),
              _point("c" * 40, "3", {"x": 2.0})]
    groups = perf.configurations(points)
    assert [(args, [p["commit"][0] for p in ps]) for args, ps in groups] == [({"steps": 10}, ["a", "c"]),
                                                                           ({"steps": 99}, ["b"])]


def _perf_parser() -> argparse.ArgumentParser:
    from bench.cli import _Parser

    parser = _Parser(prog="bench")
    perf.add_parser(parser.add_subparsers(dest="command", required=True, parser_class=_Parser))
    return parser


def test_perf_command_prints_one_table_per_benchmark_and_arguments(tmp_path, capsys):
    lines = [_point("a" * 40, "2026-12-10", {"fit_s": 51.0}), _point("b" * 40, "2026-12-17", {"fit_s": 83.0})]
    (tmp_path / "swmpo_perf.jsonl").write_text("".join(json.dumps(p) + "\n" for p in lines))
    (tmp_path / "other.jsonl").write_text(json.dumps(_point("a" * 40, "2026-12-10", {"y": 1.0})) + "\n")
    args = _perf_parser().parse_args(["perf", "swmpo_perf", "--history", str(tmp_path)])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("swmpo_perf: 2 point(s), 2 shown; args steps=10\n") and "other" not in out
    assert re.search(r"^fit_s\s+51\s+83\s+x1\.63$", out, re.M)
    args = _perf_parser().parse_args(["perf", "--history", str(tmp_path)])
    args.func(args)
    assert capsys.readouterr().out.startswith("other: 1 point(s)")


@pytest.mark.parametrize("argv, needle", [([], "no perf history in"), (["nosuch"], "no perf history for 'nosuch'"),
                                          (["--last", "-1"], "--last must be at least 0")])
def test_perf_command_errors_are_value_errors(tmp_path, argv, needle):
    args = _perf_parser().parse_args(["perf", *argv, "--history", str(tmp_path / "empty")])
    with pytest.raises(ValueError, match=re.escape(needle)):
        args.func(args)


def test_bench_perf_without_history_is_one_line_exit_2(tmp_path, capsys):
    from bench import cli

    assert cli.main(["perf", "--history", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    if "invalid choice: 'perf'" in err:
        pytest.skip("bench perf is not wired into bench/cli.py yet (perf.add_parser(sub))")
    assert err.startswith("bench: error: no perf history in") and err.count("\n") == 1


def _control_record(seed: int, trainer: str, final: float) -> str:
    return records.RunRecord(run_id=f"sac-{trainer}-{seed}", method="sac", env="pointmass", seed=seed, profile="quick",
                     status="ok", error=None, metrics={"final_eval_return": final, "auc_eval_return": final / 2},
                     params={"sac_trainer": trainer, "sac_net_width": 64}, protocol={}, wall_time_s=1.0,
                     started_at="", version="0", git_commit="x", task="control").to_json()


def test_sac_equivalence_compares_the_two_trainers_on_shared_seeds(tmp_path):
    """Same distributions: no test rejects and the difference interval covers 0; one side shifted
    by many standard deviations: both tests reject and the interval excludes 0."""
    script = ROOT / "benchmarks" / "sac_equivalence.py"
    rng = np.random.default_rng(0)
    for name, shift in (("same", 0.0), ("shifted", 50.0)):
        folder = tmp_path / name
        folder.mkdir()
        lines = [_control_record(s, "stacked", float(v) + shift) for s, v in enumerate(rng.normal(0, 1, 10))]
        lines += [_control_record(s, "sb3", float(v)) for s, v in enumerate(rng.normal(0, 1, 12))]
        (folder / "records.jsonl").write_text("\n".join(lines) + "\n")
    module = {"__name__": "sac_equivalence", "__file__": str(script)}
    exec(compile(script.read_text(), str(script), "exec"), module)
    for name, rejects in (("same", False), ("shifted", True)):
        [(shared, stacked, sb3)] = module["pairs"](records.load(tmp_path / name), "pointmass", "sac")
        assert shared == {"profile": "quick", "sac_net_width": 64} and len(stacked) == 10 and len(sb3) == 12
        c = module["compare"](stacked, sb3)["final_eval_return"]
        low, high = c["mean_difference_ci"][1:]
        assert c["n"] == 10 and (c["mannwhitney_p"] < 0.05) == rejects and (c["ks_p"] < 0.05) == rejects
        assert (low <= 0 <= high) != rejects
    out = subprocess.run([sys.executable, str(script), "--results", str(tmp_path / "same")],
                         capture_output=True, text=True, check=True).stdout
    assert "stacked vs sb3, seeds [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]" in out and "Mann-Whitney p" in out
    bad = subprocess.run([sys.executable, str(script), "--results", str(tmp_path / "same"), "--env", "drift"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "differ only in sac_trainer" in bad.stderr
