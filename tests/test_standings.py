"""``bench.standings``: which rows compete for SWMPO, the baseline and the ceiling, and how the
intervals and the fresh seeds are read."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from bench import leaderboard, standings


def row(env, method, mean, *, settings="default", preset="", reference="", n_seeds=10, config=None, width=0.02):
    return {"env": env, "method": method, "profile": "quick", "config": config or f"{method}-{settings}-{preset}",
            "settings": settings, "preset": preset, "reference": reference, "n_seeds": n_seeds,
            "levenshtein_accuracy_mean": mean, "levenshtein_accuracy_iqm": mean,
            "levenshtein_accuracy_ci_low": mean - width, "levenshtein_accuracy_ci_high": mean + width}


@pytest.fixture
def board() -> pd.DataFrame:
    return pd.DataFrame([
        row("pointmass", "swmpo", 0.80),
        row("pointmass", "swmpo", 0.90, preset="sticky"),
        row("pointmass", "swmpo", 0.99, settings="eq1_window=3"),  # an unnamed --set row: does not compete
        row("pointmass", "swmpo", 0.98, settings="default@abc1234"),  # a configuration the YAML left
        row("pointmass", "swmpo", 0.97, preset="fast", n_seeds=5),  # fewer seeds than the env's most
        row("pointmass", "hmm", 0.85),
        row("pointmass", "slds", 0.70),
        row("pointmass", "oracle", 1.0, reference="exact"),
        row("pointmass", "random", 0.95, reference="floor"),
        row("pointmass", "supervised", 0.93, reference="ceiling"),
        row("pointmass", "supervised", 0.96, settings="decode=viterbi", reference="ceiling"),
        row("salamander", "swmpo", 0.60, width=0.05),
        row("salamander", "hmm", 0.80),
        row("three-mode", "hmm", 0.70),  # no SWMPO row: no standing
        row(leaderboard.AGGREGATE_ENV, "swmpo", 0.7, config="per-env"),
    ])


def test_the_best_named_current_configurations_compete(board):
    out = standings.table(board).set_index("env")
    assert list(out.index) == ["pointmass", "salamander"]
    pointmass = out.loc["pointmass"]
    assert pointmass["swmpo"] == "sticky" and pointmass["swmpo_mean"] == 0.90
    assert pointmass["baseline"] == "hmm default" and pointmass["baseline_mean"] == 0.85
    assert pointmass["ceiling"] == "supervised decode=viterbi" and pointmass["ceiling_mean"] == 0.96
    assert pointmass["gap_to_ceiling"] == pytest.approx(0.06)
    assert pointmass["intervals"] == "above"  # 0.88 > 0.87
    salamander = out.loc["salamander"]
    assert salamander["intervals"] == "below" and salamander["ceiling"] == ""
    assert math.isnan(salamander["gap_to_ceiling"])
    assert list(out.reset_index().columns) == standings.COLUMNS


def test_overlapping_intervals_read_overlap(board):
    board.loc[(board["method"] == "hmm") & (board["env"] == "pointmass"), "levenshtein_accuracy_ci_high"] = 0.885
    assert standings.table(board).set_index("env").loc["pointmass", "intervals"] == "overlap"


def test_fresh_seeds_are_the_same_configurations(board):
    fresh = pd.DataFrame([
        row("pointmass", "swmpo", 0.85, preset="sticky"),
        row("pointmass", "swmpo", 0.99, preset="sticky", config="another"),  # another configuration
        row("pointmass", "supervised", 0.95, settings="decode=viterbi", reference="ceiling"),
    ])
    out = standings.table(board, fresh).set_index("env")
    assert out.loc["pointmass", "swmpo_mean_fresh"] == 0.85
    assert out.loc["pointmass", "gap_to_ceiling_fresh"] == pytest.approx(0.10)
    assert math.isnan(out.loc["pointmass", "baseline_mean_fresh"])
    assert math.isnan(out.loc["salamander", "swmpo_mean_fresh"])
    assert list(out.reset_index().columns) == standings.COLUMNS + standings.FRESH_COLUMNS
