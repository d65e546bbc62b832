"""Test-wide settings: datasets go to a private folder per test process."""

from __future__ import annotations

import os
import tempfile

# Set before bench.data is imported anywhere; one folder per xdist worker so workers never
# write the same Minari dataset at once.
_worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
os.environ["MODEBENCH_DATA"] = tempfile.mkdtemp(prefix=f"modebench-test-data-{_worker}-")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
