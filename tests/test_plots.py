"""Figures from small record fixtures: files are produced, are PNGs, and the same records give
the same bytes; the numbers behind them; the mode timeline a modes run records."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from bench import leaderboard, plots, records, stats
from bench.harness import make_specs, run_one
from bench.records import RunRecord

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

FSM = {
    "features": "transition", "initial": "the state whose primitive best explains the first transition",
    "n_states": 2, "n_transitions": 2, "n_tree_nodes": 3, "state_names": {"0": "mode 0", "1": "mode 1"},
    "feature_names": ["obs[0]", "act[0]", "next_obs[0]"], "states": [0, 1],
    "transitions": [
        {"source": 0, "target": 1, "rules": [[{"feature": "obs[0]", "op": ">", "threshold": 0.5}]],
         "text": "obs[0] > 0.50"},
        {"source": 1, "target": 0, "rules": [[{"feature": "obs[0]", "op": "<=", "threshold": -0.5}]],
         "text": "obs[0] <= -0.50"},
    ],
}


def record(method: str, env: str, seed: int, task: str = "modes", status: str = "ok", settings: str = "default",
           **fields) -> RunRecord:
    params = {"n_modes": 2, "tag": settings}
    kind = "" if task == "modes" else f"-{task}"
    base = dict(run_id=f"{method}-{env}{kind}-s{seed}-{settings[:6]}", method=method, env=env, seed=seed,
                profile="quick", status=status, error=None if status == "ok" else "ValueError: boom", metrics={},
                params=params, protocol={}, wall_time_s=10.0 + seed, started_at=f"2026-01-0{seed + 1}T00:00:00+00:00",
                version="0.1.0", git_commit="abc123", packages={"numpy": "2.4.6", "torch": "2.13.0"}, task=task,
                settings=settings)
    base.update(fields)
    return RunRecord(**base)


def fixture_records() -> list[RunRecord]:
    """Two envs x four mode groups x three seeds, two control methods, one failed run."""
    rng = np.random.default_rng(0)
    truth = [0] * 30 + [1] * 40 + [0] * 30
    level = {"oracle": 1.0, "hmm": 0.9, "random": 0.5, "swmpo": 0.8}
    out = []
    for env in ("toy-switching", "pointmass"):
        for method, acc in level.items():
            for seed in range(3):
                score = min(1.0, acc + 0.03 * rng.standard_normal()) if method != "oracle" else 1.0
                flip = rng.random(len(truth)) > score
                predicted = [1 - t if f else t for t, f in zip(truth, flip)]
                info = {"timeline": {"true": truth, "predicted": predicted}}
                if method == "swmpo":
                    info["fsm"] = FSM
                out.append(record(method, env, seed, metrics={"levenshtein_accuracy": score, "accuracy": score,
                                                              "fit_time_s": 1.0}, info=info))
        out.append(record("hmm", env, 0, settings="decode=filter", metrics={"levenshtein_accuracy": 0.7,
                                                                              "fit_time_s": 1.0}))
    for method, slope in (("sac", 1.0), ("swmpo", 2.0)):
        for seed in range(3):
            steps = [100, 200, 300]
            returns = [slope * s / 10 + rng.standard_normal() for s in steps]
            out.append(record(method, "pointmass", seed, task="control",
                              metrics={"final_eval_return": returns[-1], "auc_eval_return": float(np.mean(returns)),
                                       "learn_time_s": 5.0},
                              curves={"steps": steps, "eval_return_mean": returns, "eval_return_std": [1.0] * 3}))
    out.append(record("random", "pointmass", 7, status="failed"))
    return out


@pytest.fixture
def results(tmp_path) -> Path:
    folder = tmp_path / "results"
    for r in fixture_records():
        records.append(r, folder)
    return folder


def _is_png(path: Path) -> bool:
    return path.exists() and path.stat().st_size > 5_000 and path.read_bytes()[:8] == PNG_MAGIC


def test_every_figure_is_written_and_the_same_records_give_the_same_bytes(results, tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)  # the matplotlib FSM drawing on any machine
    recs = records.load(results)
    first, second = plots.all_figures(recs, tmp_path / "a"), plots.all_figures(recs, tmp_path / "b")
    names = {kind: sorted(p.name for p in paths) for kind, paths in first.items()}
    assert names == {
        "mode_accuracy": ["mode_accuracy.png"],
        "reward_curves": ["reward_curves_pointmass.png"],
        "mode_timeline": ["mode_timeline_pointmass.png", "mode_timeline_toy-switching.png"],
        "fsm": ["fsm_pointmass.png", "fsm_toy-switching.png"],
        "probability_of_improvement": ["probability_of_improvement.png"],
    }
    for kind, paths in first.items():
        for a, b in zip(paths, second[kind]):
            assert _is_png(a), a
            assert a.read_bytes() == b.read_bytes(), a.name


def test_nothing_to_draw_writes_nothing(tmp_path):
    recs = [record("hmm", "pointmass", 0, status="failed")]
    assert all(paths == [] for paths in plots.all_figures(recs, tmp_path).values())
    assert not tmp_path.joinpath("mode_accuracy.png").exists()


def test_groups_follow_the_leaderboard():
    rerun = record("hmm", "pointmass", 0, metrics={"levenshtein_accuracy": 0.2})
    recs = [record("hmm", "pointmass", 0, metrics={"levenshtein_accuracy": 0.9}), rerun,
            record("hmm", "pointmass", 1, metrics={"levenshtein_accuracy": 0.8}),
            record("hmm", "pointmass", 2, status="failed"),
            record("hmm", "pointmass", 0, settings="decode=filter", metrics={"levenshtein_accuracy": 0.5})]
    groups = plots.groups(plots.latest_ok(recs, "modes"))
    assert list(groups) == ["hmm", "hmm [decode=filter]"]
    assert [r.metrics["levenshtein_accuracy"] for r in groups["hmm"]] == [0.2, 0.8]  # a re-run keeps its last


def test_long_settings_are_labelled_by_the_leaderboards_config_id(tmp_path):
    long = ";".join(f"knob_{k}={k}" for k in range(8))
    recs = [record("hmm", "pointmass", 0, settings="decode=filter", metrics={"levenshtein_accuracy": 0.5}),
            record("hmm", "pointmass", 0, settings=long, metrics={"levenshtein_accuracy": 0.6})]
    for r in recs:
        records.append(r, tmp_path)
    config = leaderboard.table("modes", tmp_path).set_index("settings")["config"]
    assert list(plots.groups(plots.latest_ok(recs, "modes"))) == [
        "hmm [config " + config[long] + "]", "hmm [decode=filter]"]


def test_reward_band_is_the_bootstrap_interval_of_the_mean():
    scores = np.array([1.0, 2.0, 4.0, 8.0])
    mean, low, high = plots.mean_interval(scores)
    assert mean == pytest.approx(3.75) and low < mean < high
    assert (mean, low, high) == stats.stratified_bootstrap_ci(scores, aggregate=stats.mean, reps=plots.REPS)


def test_improvement_matrix_orders_and_scores_pairs():
    recs = [record(m, env, s, metrics={"levenshtein_accuracy": v + 0.01 * s})
            for env in ("toy-switching", "pointmass") for s in range(3)
            for m, v in (("random", 0.5), ("hmm", 0.9), ("swmpo", 0.7))]
    labels, matrix = plots.improvement_matrix(recs, "modes")
    assert labels == ["hmm", "swmpo", "random"]
    assert matrix[0, 1] == matrix[0, 2] == matrix[1, 2] == 1.0 and matrix[2, 0] == 0.0
    assert np.isnan(np.diag(matrix)).all()


def test_fsm_png_uses_dot_when_installed_else_matplotlib(tmp_path, monkeypatch):
    if shutil.which("dot"):
        assert _is_png(plots.fsm_png(FSM, tmp_path / "dot.png"))
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert _is_png(plots.fsm_png(FSM, tmp_path / "drawn.png"))


@pytest.mark.parametrize("method", ["oracle", "random"])
def test_a_modes_run_records_its_first_test_timeline_and_where_its_errors_lie(method):
    rec = run_one(make_specs([method], ["toy-switching"], [0], "smoke")[0])
    timeline = rec.info["timeline"]
    assert rec.status == "ok" and len(timeline["true"]) == len(timeline["predicted"]) > 0
    assert set(timeline["true"]) <= {0, 1} and set(timeline["predicted"]) <= {-1, 0, 1}
    if method == "oracle":
        assert timeline["predicted"] == timeline["true"]
    errors = rec.info["test_errors_by_switch_distance"]
    assert sum(b["frames"] for b in errors.values()) == pytest.approx(1.0)
    if method == "oracle":
        assert all(b["errors"] == 0.0 for b in errors.values())
    else:  # random labels make errors, and their shares over the bins add up to one
        assert sum(b["errors"] for b in errors.values()) == pytest.approx(1.0)
