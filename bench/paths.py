"""Default folders for what the suite writes, so an installed package never writes inside
site-packages.

In a source checkout the boards, the report and the perf history default to the checkout's
committed folders (``leaderboards/``, ``records/perf``). In an installed package they default to
the working directory. Each may be set by a ``$MODEBENCH_*`` variable; the results folder is
``$MODEBENCH_RESULTS`` or ``./results`` either way. Datasets: ``bench.data.data_root``.
"""

from __future__ import annotations

import os
from pathlib import Path

SOURCE_ROOT = Path(__file__).resolve().parent.parent


def in_checkout() -> bool:
    """Whether ``bench`` runs from a source checkout (editable or not) rather than an install."""
    return (SOURCE_ROOT / "pyproject.toml").is_file() and (SOURCE_ROOT / "bench" / "paths.py").is_file()


def _default(variable: str, relative: str) -> Path:
    if os.environ.get(variable):
        return Path(os.environ[variable])
    return SOURCE_ROOT / relative if in_checkout() else Path(relative)


def results_dir() -> Path:
    return Path(os.environ.get("MODEBENCH_RESULTS") or "results")


def leaderboard_dir() -> Path:
    return _default("MODEBENCH_LEADERBOARDS", "leaderboards")


def perf_history_dir() -> Path:
    return _default("MODEBENCH_PERF_HISTORY", "records/perf")
