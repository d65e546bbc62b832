from __future__ import annotations

import json

import numpy as np
import pytest

from bench import records
from bench.records import RunRecord


def _record(run_id: str, status: str = "ok", **kw) -> RunRecord:
    return RunRecord(run_id=run_id, method="m", env="e", seed=0, profile="smoke", status=status, error=None,
                     metrics=kw.pop("metrics", {"accuracy": 1.0}), params={}, protocol={}, wall_time_s=0.1,
                     started_at="2026-01-01T00:00:00+00:00", version="0", git_commit="x", **kw)


def _lines(tmp_path) -> list[str]:
    return records.records_path(tmp_path).read_text().split("\n")


def test_append_load_round_trip_and_completed_ids(tmp_path):
    records.append(_record("a"), tmp_path)
    records.append(_record("b", "failed"), tmp_path)
    loaded = records.load(tmp_path)
    assert [r.run_id for r in loaded] == ["a", "b"]
    assert loaded[0] == _record("a")  # every field survives the round trip
    assert records.completed_ids(tmp_path) == {"a"}
    assert records.find(tmp_path, "b").status == "failed"
    # One line per record, no blank lines between them, and the file ends with a newline.
    assert _lines(tmp_path)[-1] == "" and all(_lines(tmp_path)[:-1]) and len(_lines(tmp_path)) == 3


def test_append_creates_missing_folders(tmp_path):
    records.append(_record("a"), tmp_path / "new" / "results")
    assert [r.run_id for r in records.load(tmp_path / "new" / "results")] == ["a"]
    assert records.load(tmp_path / "absent") == []


def test_torn_last_line_is_skipped_and_next_append_is_intact(tmp_path):
    records.append(_record("a"), tmp_path)
    with open(records.records_path(tmp_path), "a") as fh:
        fh.write('{"run_id": "torn", "met')  # a writer killed mid-line
    records.append(_record("c"), tmp_path)
    assert [r.run_id for r in records.load(tmp_path)] == ["a", "c"]
    assert len(_lines(tmp_path)) == 4 and all(_lines(tmp_path)[:-1])


# `make mutate` leaves two equivalent mutants of records.append alive: ``fh.read(None)`` and
# ``fh.read(2)`` for ``fh.read(1)`` right after ``seek(-1, SEEK_END)`` read the same last byte.
def test_a_one_byte_torn_file_is_kept_apart(tmp_path):
    records.records_path(tmp_path).write_text("{")  # killed after its first byte
    records.append(_record("a"), tmp_path)
    assert [r.run_id for r in records.load(tmp_path)] == ["a"]



@pytest.mark.parametrize("bad", [b"\xff\xfe garbage\n", b"\xff\xfe garbage"], ids=["line", "torn"])
def test_a_line_of_invalid_utf8_is_skipped_like_a_torn_line(tmp_path, bad):
    records.append(_record("a"), tmp_path)
    with open(records.records_path(tmp_path), "ab") as fh:
        fh.write(bad)
    records.append(_record("b"), tmp_path)
    assert [r.run_id for r in records.load(tmp_path)] == ["a", "b"]
    records.append(_record("c"), tmp_path)  # after the bad line too
    assert [r.run_id for r in records.load(tmp_path)] == ["a", "b", "c"]
    assert records.records_path(tmp_path).read_bytes().split(b"\n")[1] == b"\xff\xfe garbage"  # kept apart
    assert records.merge([tmp_path], tmp_path / "out").added == 3
    records.append(_record("d"), tmp_path / "src")
    assert records.merge([tmp_path / "src"], tmp_path).added == 1
    assert [r.run_id for r in records.load(tmp_path)] == ["a", "b", "c", "d"]

@pytest.mark.parametrize("foreign", ["3", "[1, 2]", '"text"', "null", "true", '{"not": "a record"}', "{",
                                     '{"run_id": "x"}'])
def test_foreign_lines_are_skipped_not_raised(tmp_path, foreign):
    """Valid JSON that is not a record object (a number, a list, a string) is skipped like a torn
    line, as ``load``'s docstring says; so are blank lines, wherever they are."""
    records.append(_record("a"), tmp_path)
    with open(records.records_path(tmp_path), "a") as fh:
        fh.write(foreign + "\n\n   \n")
    records.append(_record("b"), tmp_path)
    assert [r.run_id for r in records.load(tmp_path)] == ["a", "b"]
    assert records.completed_ids(tmp_path) == {"a", "b"}


def test_unknown_fields_are_ignored_and_missing_defaults_filled(tmp_path):
    data = json.loads(_record("a").to_json())
    data["from_the_future"] = 1
    for key in ("task", "settings", "packages", "curves", "info"):  # fields older records lack
        del data[key]
    records.records_path(tmp_path).write_text(json.dumps(data) + "\n")
    (loaded,) = records.load(tmp_path)
    assert loaded.task == "modes" and loaded.settings == "" and loaded.info == {}


def test_json_is_canonical_and_numpy_values_serialise():
    a = _record("a", metrics={"x": np.float64(0.5), "y": np.int64(3)}, info={"z": np.arange(3), "b": 1})
    b = _record("a", metrics={"y": 3, "x": 0.5}, info={"b": 1, "z": [0, 1, 2]})
    assert a.to_json() == b.to_json()  # sorted keys, numpy values as plain JSON
    assert list(json.loads(a.to_json())) == sorted(json.loads(a.to_json()))
    with pytest.raises(TypeError, match="cannot serialise object"):
        _record("a", info={"bad": object()}).to_json()


def test_find_prefers_the_last_ok_record_and_accepts_a_unique_prefix(tmp_path):
    for run_id, status, n in (("aaa-1", "ok", 1), ("aaa-1", "ok", 2), ("aaa-1", "failed", 3),
                              ("bbb-2", "failed", 4), ("bbb-2", "failed", 5)):
        records.append(_record(run_id, status, info={"n": n}), tmp_path)
    assert records.find(tmp_path, "aaa-1").info == {"n": 2}  # the last ok, not the later failure
    assert records.find(tmp_path, "bbb-2").info == {"n": 5}  # no ok: the last record
    assert records.find(tmp_path, "aa").info == {"n": 2} and records.find(tmp_path, "b").info == {"n": 5}
    assert records.find(tmp_path, "ccc") is None


def test_merge_adds_what_the_destination_lacks_and_rewrites_nothing(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    records.append(_record("kept", info={"n": 1}), dst)
    records.append(_record("retry", "failed"), dst)
    before = records.records_path(dst).read_text()
    for run_id, status, n in (("kept", "ok", 2), ("kept", "failed", 3), ("retry", "ok", 4),
                              ("new", "failed", 5), ("new", "failed", 5), ("other", "ok", 6)):
        records.append(_record(run_id, status, info={"n": n}), src)
    summary = records.merge([src], dst)
    assert (summary.added, summary.already_ok, summary.duplicate) == (3, 2, 1)
    assert records.records_path(dst).read_text().startswith(before)  # appended, never rewritten
    assert records.find(dst, "kept").info == {"n": 1}  # the destination's ok record stands
    assert records.find(dst, "retry").info == {"n": 4} and records.find(dst, "new").status == "failed"
    assert records.completed_ids(dst) == {"kept", "retry", "other"}
    after = records.records_path(dst).read_text()
    again = records.merge([src], dst)  # merging twice adds nothing
    assert again.added == 0 and records.records_path(dst).read_text() == after


def test_merge_reads_several_sources_in_order_into_a_new_folder(tmp_path):
    for name, n in (("a", 1), ("b", 2)):
        records.append(_record("same", info={"n": n}), tmp_path / name)
        records.append(_record(name), tmp_path / name)
    summary = records.merge([tmp_path / "a", tmp_path / "b"], tmp_path / "new" / "all")
    assert summary.added == 3 and summary.already_ok == 1
    assert [r.run_id for r in records.load(tmp_path / "new" / "all")] == ["same", "a", "b"]
    assert records.find(tmp_path / "new" / "all", "same").info == {"n": 1}
