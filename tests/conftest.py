"""Test-wide settings: datasets go to a private folder per test session."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

# Set before bench.data is imported anywhere. Every xdist worker of one session shares one folder
# (named by the session's uid), so each dataset is collected once; bench.data locks each dataset,
# so workers never write the same one at once. Without xdist: a fresh folder per process.
_run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
if _run:
    _data = Path(tempfile.gettempdir()) / f"modebench-test-data-{_run}"
    _data.mkdir(exist_ok=True)
    os.environ["MODEBENCH_DATA"] = str(_data)
else:
    os.environ["MODEBENCH_DATA"] = tempfile.mkdtemp(prefix="modebench-test-data-main-")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
