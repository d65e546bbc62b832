"""ModeBench: a benchmark and evaluation suite for world models of mode-switching environments.

``bench.run(methods=..., envs=...)`` runs a matrix and returns its records; ``bench.leaderboard(results)``
returns a board as a pandas DataFrame (``bench.api``). Both import on first use, so ``import bench``
stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name == "run":
        from bench.api import run

        return run
    if name == "leaderboard":  # the submodule, callable as the API's leaderboard (bench/leaderboard.py)
        return importlib.import_module("bench.leaderboard")
    raise AttributeError(f"module 'bench' has no attribute {name!r}")
