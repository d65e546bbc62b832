"""Leaderboard rows: one per configuration, labelled by what differs from the defaults."""

from __future__ import annotations

import json

from bench.hparams import run_params, settings
from bench.leaderboard import config_hash, table
from bench.records import RunRecord


def _record(method: str, params: dict, seed: int, acc: float) -> str:
    return RunRecord(run_id=f"{method}-{seed}-{config_hash(params)}", method=method, env="pointmass", seed=seed,
                     profile="quick", status="ok", error=None, metrics={"levenshtein_accuracy": acc},
                     params=params, protocol={}, wall_time_s=1.0, started_at="", version="0",
                     git_commit="x", settings=settings(method, "pointmass", params)).to_json()


def test_settings_name_what_differs_from_the_defaults():
    defaults = json.loads(json.dumps(run_params("swmpo", "pointmass")))
    assert settings("swmpo", "pointmass", defaults) == "default"
    assert settings("swmpo", "pointmass", {**defaults, "decode": "track"}) == "decode=track"
    assert settings("hmm", "pointmass", {**run_params("hmm", "pointmass"), "obs_dims": None}) == "obs_dims=null"
    assert settings("no-such-method", "pointmass", {}) == "?"


def test_rows_split_by_configuration(tmp_path):
    base = json.loads(json.dumps(run_params("swmpo", "pointmass")))
    track = {**base, "decode": "track"}
    lines = [_record("swmpo", p, s, a) for p, accs in ((base, (0.99, 0.98)), (track, (0.9, 0.8)))
             for s, a in enumerate(accs)]
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    board = table("modes", tmp_path).set_index("settings")
    assert board.loc["default", "n_seeds"] == 2
    assert abs(board.loc["default", "levenshtein_accuracy_mean"] - 0.985) < 1e-9
    assert abs(board.loc["decode=track", "levenshtein_accuracy_mean"] - 0.85) < 1e-9


def _control_record(method: str, seed: int, final: float) -> str:
    return RunRecord(run_id=f"{method}-c-{seed}", method=method, env="pointmass", seed=seed, profile="quick",
                     status="ok", error=None, metrics={"final_eval_return": final, "auc_eval_return": final / 2},
                     params={}, protocol={}, wall_time_s=1.0, started_at="", version="0", git_commit="x",
                     task="control", settings="default").to_json()


def test_control_records_make_the_rl_board_and_never_the_mode_board(tmp_path):
    lines = [_control_record("sac", s, v) for s, v in enumerate((1.0, 2.0, 3.0, 10.0))]
    lines.append(_record("swmpo", {}, 0, 0.9))
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    rl = table("control", tmp_path).set_index("method")
    assert rl.loc["sac", "n_seeds"] == 4 and abs(rl.loc["sac", "final_eval_return_mean"] - 4.0) < 1e-9
    assert abs(rl.loc["sac", "final_eval_return_iqm"] - 2.5) < 1e-9  # the middle two of four
    assert rl.loc["sac", "final_eval_return_ci_low"] <= 2.5 <= rl.loc["sac", "final_eval_return_ci_high"]
    assert set(table("modes", tmp_path)["method"]) == {"swmpo"}


def test_leaderboard_without_records_writes_nothing_and_exits_2(tmp_path):
    from bench.cli import main

    out = tmp_path / "boards"
    out.mkdir()
    (out / "mode_id.csv").write_text("kept\n")
    assert main(["leaderboard", "--results", str(tmp_path / "typo"), "--out", str(out)]) == 2
    assert (out / "mode_id.csv").read_text() == "kept\n" and not (out / "rl.csv").exists()
