from __future__ import annotations

from bench import records
from bench.records import RunRecord


def _record(run_id: str, status: str = "ok") -> RunRecord:
    return RunRecord(run_id=run_id, method="m", env="e", seed=0, profile="smoke", status=status, error=None,
                     metrics={"accuracy": 1.0}, params={}, protocol={}, wall_time_s=0.1,
                     started_at="2026-01-01T00:00:00+00:00", version="0", git_commit="x")


def test_append_load_round_trip_and_completed_ids(tmp_path):
    records.append(_record("a"), tmp_path)
    records.append(_record("b", "failed"), tmp_path)
    loaded = records.load(tmp_path)
    assert [r.run_id for r in loaded] == ["a", "b"]
    assert records.completed_ids(tmp_path) == {"a"}
    assert records.find(tmp_path, "b").status == "failed"


def test_torn_last_line_is_skipped_and_next_append_is_intact(tmp_path):
    records.append(_record("a"), tmp_path)
    with open(records.records_path(tmp_path), "a") as fh:
        fh.write('{"run_id": "torn", "met')  # a writer killed mid-line
    records.append(_record("c"), tmp_path)
    assert [r.run_id for r in records.load(tmp_path)] == ["a", "c"]
