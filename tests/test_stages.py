"""bench.stages: the stage diagnostics the report prints under the modes board."""

from __future__ import annotations

import pytest
from test_plots import record

from bench import report, stages


def staged(seed: int, kmeans: float, refined: float, test: float, settings: str = "default", **fields):
    info = {"stage_accuracy": {"offline/refined": refined, "offline/kmeans": kmeans},
            "test_errors_by_switch_distance": {"0-9": {"errors": 0.5, "error_rate": 0.2, "frames": 0.1},
                                               "200+": {"errors": 0.1, "error_rate": 0.05 * (seed + 1),
                                                        "frames": 0.3}}}
    return record("swmpo", "pointmass", seed, settings=settings, info=info,
                  metrics={"accuracy": test, "levenshtein_accuracy": test}, **fields)


def test_stages_average_over_a_rows_seeds_in_the_pipelines_order():
    recs = [staged(0, 0.6, 0.8, 0.9), staged(1, 0.8, 1.0, 0.7), staged(0, 0.1, 0.1, 0.1, settings="other"),
            staged(2, 0.0, 0.0, 0.0, status="failed"),
            record("hmm", "pointmass", 0, metrics={"accuracy": 0.9}, info={})]  # no stages: no row
    table = stages.table(recs)
    assert list(table["settings"]) == ["default", "other"]  # sorted by test accuracy
    row = table.iloc[0]
    assert row["n_seeds"] == 2
    assert row["offline/kmeans"] == pytest.approx(0.7) and row["offline/refined"] == pytest.approx(0.9)
    assert row["test"] == pytest.approx(0.8)
    assert row["error_share_0-9"] == pytest.approx(0.5) and row["error_rate_200+"] == pytest.approx(0.075)
    columns = list(table.columns)
    assert columns.index("offline/kmeans") < columns.index("offline/refined") < columns.index("test")
    assert table["offline/pruned"].isna().all()  # a stage no record has stays blank


def test_a_seeds_last_record_counts_and_no_stages_give_no_section():
    table = stages.table([staged(0, 0.2, 0.2, 0.2), staged(0, 0.6, 0.8, 0.9)])
    assert table.iloc[0]["n_seeds"] == 1 and table.iloc[0]["test"] == pytest.approx(0.9)
    assert stages.table([record("hmm", "pointmass", 0, metrics={"accuracy": 0.9}, info={})]).empty
    assert report.stage_diagnostics([record("hmm", "pointmass", 0, metrics={"accuracy": 0.9}, info={})]) == []
    lines = report.stage_diagnostics([staged(0, 0.6, 0.8, 0.9)])
    assert lines[0] == "### Stage diagnostics" and any(line.startswith("| env | method") for line in lines)
