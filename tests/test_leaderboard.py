"""Leaderboard rows: one per configuration, labelled by what differs from the defaults."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import shutil

import numpy as np
import pytest
import yaml

from bench import stats, suite
from bench.hparams import canonical, run_params, settings
from bench.leaderboard import config_hash, table, write
from bench.metrics import METRIC_KEYS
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


def _mode_record(method: str, seed: int, acc: float, env: str = "pointmass", profile: str = "quick",
                 status: str = "ok", params: dict | None = None, settings: str = "default", task: str = "modes",
                 started_at: str = "", commit: str = "x", **metrics) -> str:
    values = {k: acc for k in METRIC_KEYS} | {"fit_time_s": 10 * acc} | metrics
    return RunRecord(run_id=f"{method}-{env}-{profile}-{seed}", method=method, env=env, seed=seed, profile=profile,
                     status=status, error=None if status == "ok" else "boom", metrics=values,
                     params=params or {"k": 1}, protocol={}, wall_time_s=1.0, started_at=started_at, version="0",
                     git_commit=commit, settings=settings, task=task).to_json()


def test_mode_board_statistics_over_seeds(tmp_path):
    """std is the sample standard deviation (not a variance), the IQM the mean of the middle half,
    the interval the README's (1,000 stratified resamples, seed 0) around it; failed runs, other
    profiles and other tasks never enter a row, and a seed run twice keeps its last record."""
    accs = np.array([0.2, 0.5, 0.6, 0.7, 1.0])
    lines = [_mode_record("hmm", 0, 0.9)]  # seed 0 first ran with 0.9, then re-ran: the last counts
    lines += [_mode_record("hmm", s, a) for s, a in enumerate(accs)]
    lines += [_mode_record("hmm", 5, 0.0, status="failed"),  # a failure that left metrics behind
              _mode_record("hmm", 6, 0.0, profile="smoke"), _mode_record("hmm", 7, 0.05, profile="smoke"),
              _mode_record("hmm", 8, 0.0, task="control")]  # a control run that reported the metric
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    board = table("modes", tmp_path).set_index("profile")
    quick = board.loc["quick"]
    assert quick["n_seeds"] == 5 and quick["levenshtein_accuracy_mean"] == pytest.approx(accs.mean())
    assert quick["levenshtein_accuracy_std"] == pytest.approx(np.std(accs, ddof=1))
    assert quick["fit_time_s_std"] == pytest.approx(10 * np.std(accs, ddof=1))  # not a variance
    assert quick["levenshtein_accuracy_iqm"] == pytest.approx(np.sort(accs)[1:4].mean())
    est, low, high = stats.stratified_bootstrap_ci(accs, reps=1000, seed=0)
    assert (quick["levenshtein_accuracy_iqm"], quick["levenshtein_accuracy_ci_low"],
            quick["levenshtein_accuracy_ci_high"]) == pytest.approx((est, low, high))
    assert low < est < high and low >= accs.min() and high <= accs.max()
    # With more seeds the resampled IQMs are nearly continuous: the interval is exactly the
    # README's (1,000 resamples, seed 0), not one of more or fewer resamples.
    many = np.random.default_rng(0).uniform(0.3, 1.0, 12)
    (tmp_path / "many").mkdir()
    (tmp_path / "many" / "records.jsonl").write_text("\n".join(_mode_record("hmm", s, a) for s, a in enumerate(many)))
    (row,) = table("modes", tmp_path / "many").to_dict("records")
    assert (row["levenshtein_accuracy_ci_low"], row["levenshtein_accuracy_ci_high"]) == \
        stats.stratified_bootstrap_ci(many, reps=1000, seed=0)[1:]
    smoke = board.loc["smoke"]  # the profiles stay apart
    assert smoke["n_seeds"] == 2 and smoke["levenshtein_accuracy_mean"] == pytest.approx(0.025)
    assert smoke["levenshtein_accuracy_std"] == pytest.approx(np.std([0.0, 0.05], ddof=1))


def test_single_seed_rows_and_unknown_settings(tmp_path):
    (tmp_path / "records.jsonl").write_text(_mode_record("random", 0, 0.3, settings="") + "\n")
    (row,) = table("modes", tmp_path).to_dict("records")
    assert row["settings"] == "?" and row["n_seeds"] == 1 and row["levenshtein_accuracy_std"] == 0.0
    assert row["levenshtein_accuracy_iqm"] == row["levenshtein_accuracy_ci_low"] == \
        row["levenshtein_accuracy_ci_high"] == pytest.approx(0.3)


def test_rows_sorted_by_env_profile_then_best_first_and_ties_by_method(tmp_path):
    lines = [_mode_record(m, 0, a, env=e, profile=p) for e, p, m, a in (
        ("toy-switching", "quick", "hmm", 0.5), ("pointmass", "smoke", "zeta", 0.7),
        ("pointmass", "smoke", "alpha", 0.7), ("pointmass", "quick", "hmm", 0.4),
        ("pointmass", "quick", "swmpo", 0.9), ("pointmass", "smoke", "hmm", 0.8))]
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    board = table("modes", tmp_path)
    assert list(zip(board["env"], board["profile"], board["method"])) == [
        ("pointmass", "quick", "swmpo"), ("pointmass", "quick", "hmm"), ("pointmass", "smoke", "hmm"),
        ("pointmass", "smoke", "alpha"), ("pointmass", "smoke", "zeta"), ("toy-switching", "quick", "hmm")]
    empty = table("modes", tmp_path / "none")
    assert empty.empty and list(empty.columns) == list(board.columns)


def test_config_hash_ignores_key_order_and_separates_values():
    assert config_hash({"a": 1, "b": [1, 2]}) == config_hash({"b": [1, 2], "a": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2}) and len(config_hash({})) == 8
    assert config_hash({"b": 1, "a": 2}) == hashlib.sha256(b'{"a": 2, "b": 1}').hexdigest()[:8]  # the README's


# Mutants of bench/leaderboard.py that `make mutate` leaves alive, all equivalent:
# ``groupby(GROUP)`` without ``sort=True`` (pandas' default); the temporary file's suffix
# (".CSV.TMP": it is renamed away, only its folder matters); ``to_csv(index=None)`` (falsy, as
# False); ``float_format="%.4F"`` (the same digits as "%.4f" for finite numbers; only inf spells
# differently, and NaN is written by na_rep).
def test_write_is_the_table_as_csv_and_leaves_no_temporary_file(tmp_path):
    (tmp_path / "records.jsonl").write_text("\n".join(_mode_record("hmm", s, a) for s, a in
                                                      enumerate((0.123456, 0.5))) + "\n")
    out, frame = write("modes", tmp_path, tmp_path / "a" / "b")
    assert out == tmp_path / "a" / "b" / "mode_id.csv" and [p.name for p in out.parent.iterdir()] == ["mode_id.csv"]
    rows = list(csv.DictReader(out.open()))
    assert [list(r) for r in rows] == [list(frame.columns)]
    assert rows[0]["levenshtein_accuracy_mean"] == "0.3117"  # four decimals
    assert rows[0]["method"] == "hmm" and rows[0]["n_seeds"] == "2"
    out.write_text("stale\n")
    assert write("modes", tmp_path, out.parent)[0].read_text().startswith("env,method,")  # replaced in place


def test_a_metric_a_row_never_reports_has_no_mean_and_no_std(tmp_path):
    """sac has no world model: its model-error columns stay empty (NaN), not a std of 0, while a
    single-seed row of a reported metric has std 0."""
    lines = [_control_record("sac", 0, 1.0),
             RunRecord(run_id="mbrl-c-0", method="mbrl", env="pointmass", seed=0, profile="quick", status="ok",
                       error=None, metrics={"final_eval_return": 2.0, "auc_eval_return": 1.0, "model_error_h1": 0.2},
                       params={}, protocol={}, wall_time_s=1.0, started_at="", version="0", git_commit="x",
                       task="control", settings="default").to_json()]
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    rl = table("control", tmp_path).set_index("method")
    assert np.isnan(rl.loc["sac", "model_error_h1_mean"]) and np.isnan(rl.loc["sac", "model_error_h1_std"])
    assert rl.loc["mbrl", "model_error_h1_mean"] == pytest.approx(0.2) and rl.loc["mbrl", "model_error_h1_std"] == 0.0
    assert rl.loc["sac", "final_eval_return_std"] == 0.0


def test_reference_methods_are_marked_and_failed_seeds_counted(tmp_path):
    """oracle, supervised and random carry their reference kind; a seed whose only records
    failed counts in n_failed (a failure re-run ok does not), and a configuration that never
    succeeded still has its row, with no metrics."""
    lines = [_mode_record(m, 0, a) for m, a in (("oracle", 1.0), ("supervised", 0.9), ("random", 0.4))]
    lines += [_mode_record("hmm", 0, 0.0, status="failed"), _mode_record("hmm", 0, 0.7),
              _mode_record("hmm", 1, 0.8), _mode_record("hmm", 2, 0.0, status="failed")]
    lines += [_mode_record("slds", s, 0.0, status="failed", params={"k": 2}) for s in (0, 1)]
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    board = table("modes", tmp_path).set_index("method")
    # "" rather than NaN, the failed-only row too: standings and the report match on these columns as they are.
    assert board["reference"].to_dict() == {"oracle": "exact", "supervised": "ceiling", "random": "floor",
                                            "hmm": "", "slds": ""}
    assert (board["preset"] == "").all()
    assert (board.loc["hmm", "n_seeds"], board.loc["hmm", "n_failed"]) == (2, 1)
    assert board.loc["hmm", "levenshtein_accuracy_mean"] == pytest.approx(0.75)
    assert (board.loc["slds", "n_seeds"], board.loc["slds", "n_failed"]) == (0, 2)
    assert np.isnan(board.loc["slds", "levenshtein_accuracy_mean"])
    assert list(board.index)[-1] == "slds"  # no score: last


def test_a_metric_some_seeds_lack_is_left_blank(tmp_path):
    """Runs recorded before a metric existed do not make a mean of the runs that have it."""
    old = json.loads(_mode_record("hmm", 0, 0.5))
    del old["metrics"]["nmi"]
    (tmp_path / "records.jsonl").write_text(json.dumps(old) + "\n" + _mode_record("hmm", 1, 0.7) + "\n")
    (row,) = table("modes", tmp_path).to_dict("records")
    assert np.isnan(row["nmi_mean"]) and np.isnan(row["nmi_std"])
    assert row["ari_mean"] == pytest.approx(0.6)


PAPER_ENVS = ("pointmass", "lidar-racing", "salamander", "bipedal-hardcore")


def test_aggregate_row_over_the_paper_envs(tmp_path):
    """One row per method over the four paper envs on the seeds all four have, from default
    settings only; its IQM and interval are the stratified bootstrap of the (seed, env) matrix.
    A method missing a paper env gets no aggregate row; toy-switching never enters."""
    rng = np.random.default_rng(1)
    scores = rng.uniform(0.3, 1.0, (3, 4))
    lines = [_mode_record("hmm", s, scores[s, e], env=env) for s in range(3) for e, env in enumerate(PAPER_ENVS)]
    lines += [_mode_record("hmm", 3, 0.0, env="pointmass"),  # a seed the other envs lack
              _mode_record("hmm", 0, 0.0, env="toy-switching"),
              _mode_record("hmm", 0, 0.0, env="lidar-racing", params={"k": 9}, settings="k=9")]
    lines += [_mode_record("swmpo", 0, 0.9, env=env) for env in PAPER_ENVS[:3]]
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    board = table("modes", tmp_path)
    agg = board[board["env"] == "paper-envs"]
    assert list(agg["method"]) == ["hmm"] and board.iloc[-1]["env"] == "paper-envs"  # aggregates last
    (row,) = agg.to_dict("records")
    assert row["n_seeds"] == 3 and row["levenshtein_accuracy_mean"] == pytest.approx(scores.mean())
    by_env_name = scores[:, np.argsort(PAPER_ENVS)]  # the matrix's columns are the envs in id order
    assert (row["levenshtein_accuracy_iqm"], row["levenshtein_accuracy_ci_low"],
            row["levenshtein_accuracy_ci_high"]) == pytest.approx(stats.stratified_bootstrap_ci(by_env_name, reps=1000))


def test_records_before_and_after_an_added_param_share_a_row(tmp_path):
    """hmm's decode was added with "viterbi", what earlier runs did: a record without it and one
    with decode=viterbi are one configuration; decode=filter is another."""
    lines = [_mode_record("hmm", 0, 0.5, params={"k": 1}),
             _mode_record("hmm", 1, 0.7, params={"k": 1, "decode": "viterbi"}),
             _mode_record("hmm", 2, 0.1, params={"k": 1, "decode": "filter"}, settings="decode=filter")]
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    board = table("modes", tmp_path).set_index("settings")
    assert board.loc["default", "n_seeds"] == 2 and board.loc["decode=filter", "n_seeds"] == 1


def test_rows_keep_their_stored_labels_across_a_tuning(tmp_path, monkeypatch):
    """A run made before ``bench tune`` moved hmm's lidar-racing values ran as ``default`` then and
    keeps that label where it is the only one; of two configurations that both ran as ``default``,
    the one the YAML resolves to now keeps it (else the newest) and the other is tagged with its
    commit, or with its config id where two others share a commit."""
    spec = suite.methods().spec("hmm")
    copy = tmp_path / "hmm.yaml"
    shutil.copy(spec.hparams_file, copy)
    monkeypatch.setitem(suite.methods()._specs, "hmm", dataclasses.replace(spec, hparams_file=str(copy)))
    table_ = yaml.safe_load(copy.read_text())
    copy.write_text(yaml.safe_dump({**table_, "lidar-racing": {}}))
    before = json.loads(json.dumps(run_params("hmm", "lidar-racing")))
    copy.write_text(yaml.safe_dump({**table_, "lidar-racing": {"covariance_type": "diag", "n_iter": 27}}))
    after = json.loads(json.dumps(run_params("hmm", "lidar-racing")))
    results = tmp_path / "results"
    results.mkdir()
    lines = [_mode_record("hmm", 1, 0.5, env="lidar-racing", params=after, started_at="2026-12-02",
                          commit="bbbbbbbbb"),
             _mode_record("hmm", 0, 0.4, env="lidar-racing", params=before, started_at="2026-12-01",
                          commit="aaaaaaaaa"),
             _mode_record("hmm", 0, 0.3, env="lidar-racing", params={**after, "n_iter": 40}, started_at="2026-12-02",
                          commit="bbbbbbbbb", settings="n_iter=40")]
    (results / "records.jsonl").write_text("\n".join(lines) + "\n")
    board = table("modes", results).set_index("settings")
    assert set(board.index) == {"default", "default@aaaaaaa", "n_iter=40"}
    assert board.loc["default", "levenshtein_accuracy_mean"] == pytest.approx(0.5)
    assert board.loc["default@aaaaaaa", "levenshtein_accuracy_mean"] == pytest.approx(0.4)
    # The tuning undone (as a confirmation that keeps the earlier configuration does): the older
    # configuration is what a run resolves to again and takes the label back from the newer one.
    copy.write_text(yaml.safe_dump({**table_, "lidar-racing": {}}))
    undone = table("modes", results).set_index("settings")
    assert set(undone.index) == {"default", "default@bbbbbbb", "n_iter=40"}
    assert undone.loc["default", "levenshtein_accuracy_mean"] == pytest.approx(0.4)
    copy.write_text(yaml.safe_dump({**table_, "lidar-racing": {"covariance_type": "diag", "n_iter": 27}}))
    assert table("modes", results).set_index("settings").index.equals(board.index)
    # A third configuration run as default at the first one's commit: the two older ones are told
    # apart by their config ids.
    third = {**after, "n_iter": 5}
    with (results / "records.jsonl").open("a") as f:
        f.write(_mode_record("hmm", 2, 0.2, env="lidar-racing", params=third, started_at="2026-12-01T01",
                             commit="aaaaaaaaa") + "\n")
    labels = set(table("modes", results)["settings"])
    assert "default" in labels and "default@aaaaaaa" not in labels
    assert {x for x in labels if x.startswith("default@")} == {
        f"default@{config_hash(canonical('hmm', p))}" for p in (before, third)}
    # A newer default whose every run failed does not take the label from the row that has runs.
    with (results / "records.jsonl").open("a") as f:
        f.write(_mode_record("hmm", 0, 0.0, env="lidar-racing", params={**after, "n_iter": 9}, status="failed",
                             started_at="2026-12-03", commit="ccccccccc") + "\n")
    board = table("modes", results).set_index("settings")
    assert board.loc["default", "n_seeds"] == 1 and board.loc["default@ccccccc", "n_failed"] == 1
