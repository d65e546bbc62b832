"""Run records: one JSON line per run in ``<results>/records.jsonl``, appended atomically.

A line is written with a single ``write`` of the whole line under an exclusive ``flock`` and
fsynced, so a SIGKILL leaves at most one torn last line; readers skip a torn line (or one that is
not UTF-8) and the next append starts on a fresh line. A run id already recorded ``ok`` is skipped
on resume.
"""

from __future__ import annotations

import fcntl
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

RECORDS_FILE = "records.jsonl"


@dataclass
class RunRecord:
    run_id: str
    method: str
    env: str
    seed: int
    profile: str
    status: str  # "ok" | "failed"
    error: str | None
    metrics: dict[str, float]
    params: dict[str, Any]
    protocol: dict[str, Any]
    wall_time_s: float
    started_at: str
    version: str
    git_commit: str
    packages: dict[str, str] = field(default_factory=dict)
    curves: dict[str, list[float]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    task: str = "modes"  # records written before control existed are modes runs
    settings: str = ""  # hyperparameters that differed from the defaults when the run was made
    preset: str = ""  # the YAML preset the run's hyperparameters came from (bench.hparams)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True, default=_json_default)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunRecord:
        known = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        return cls(**known)


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def records_path(results_dir: str | Path) -> Path:
    return Path(results_dir) / RECORDS_FILE


def append(record: RunRecord, results_dir: str | Path) -> None:
    path = records_path(results_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = record.to_json() + "\n"
    with open(path, "ab+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            fh.seek(0, os.SEEK_END)
            if fh.tell() > 0:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":  # a torn line from a killed writer: keep it apart
                    line = "\n" + line
            fh.write(line.encode())
            fh.flush()
            os.fsync(fh.fileno())
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def load(results_dir: str | Path) -> list[RunRecord]:
    """All complete records, in file order; torn, foreign or non-UTF-8 lines are skipped."""
    path = records_path(results_dir)
    if not path.exists():
        return []
    out = []
    # Bytes, decoded line by line: one line of invalid UTF-8 is skipped, not the whole file.
    for raw in path.read_bytes().splitlines():
        if not raw.strip():
            continue
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            continue
        if not isinstance(data, dict):  # valid JSON but not a record (a number, a list, a string)
            continue
        try:
            out.append(RunRecord.from_dict(data))
        except TypeError:  # an object without a record's fields
            continue
    return out


def completed_ids(results_dir: str | Path) -> set[str]:
    return {r.run_id for r in load(results_dir) if r.status == "ok"}


def find(results_dir: str | Path, run_id: str) -> RunRecord | None:
    """The last record of ``run_id`` (an ok one if any), or None; a unique prefix is enough."""
    matches = [r for r in load(results_dir) if r.run_id == run_id or r.run_id.startswith(run_id)]
    if not matches:
        return None
    ok = [r for r in matches if r.status == "ok"]
    return (ok or matches)[-1]


@dataclass
class MergeSummary:
    added: int = 0
    already_ok: int = 0  # the run is recorded ok in the destination: its record there stands
    duplicate: int = 0  # the same record (every field) is already in the destination


def merge(sources: list[str | Path], into: str | Path) -> MergeSummary:
    """Append to ``into`` the records of ``sources`` (results folders from other machines,
    clones or shards) that it lacks, in source order, through ``append``.

    Nothing recorded in ``into`` is rewritten: a run it holds ok keeps that record (a failed
    source record of it is not added either), and a failure is added only once, so merging
    the same folders twice adds nothing. A failed run later merged ok is read as ok, as a
    resumed run is (``find``, the leaderboard's last record per seed)."""
    held = load(into)
    ok = {r.run_id for r in held if r.status == "ok"}
    seen = {r.to_json() for r in held}
    summary = MergeSummary()
    for source in sources:
        for record in load(source):
            line = record.to_json()
            if record.run_id in ok:
                summary.already_ok += 1
            elif line in seen:
                summary.duplicate += 1
            else:
                append(record, into)
                seen.add(line)
                if record.status == "ok":
                    ok.add(record.run_id)
                summary.added += 1
    return summary
