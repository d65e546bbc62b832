"""The committed leaderboards and report regenerate byte for byte from the committed records."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # board regeneration from every committed record: the full tier

ROOT = Path(__file__).resolve().parent.parent
RECORDS = "records/quick"
FRESH = "records/untouched"  # the report's seeds-no-choice-used section


def _bench(*args: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "bench.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr


def test_leaderboards_regenerate_from_the_committed_records(tmp_path):
    _bench("leaderboard", "--results", RECORDS, "--out", str(tmp_path))
    for name in ("mode_id.csv", "rl.csv"):
        assert (tmp_path / name).read_bytes() == (ROOT / "leaderboards" / name).read_bytes(), name


def test_report_regenerates_from_the_committed_records(tmp_path):
    _bench("report", "--results", RECORDS, "--out", str(tmp_path), "--fresh", FRESH)
    committed = ROOT / "leaderboards" / "report"
    assert (tmp_path / "report.md").read_text() == (committed / "report.md").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in committed.iterdir())
