"""What a record says about where it came from: suite version, git commit, package versions."""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path

import bench

TRACKED_PACKAGES = (
    "numpy", "scipy", "scikit-learn", "torch", "gymnasium", "stable-baselines3", "minari",
    "hmmlearn", "pymunk", "mujoco", "box2d", "ssm", "autograd", "rapidfuzz", "pandas",
)


@functools.cache
def git_commit() -> str:
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        commit = out.stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@functools.cache
def package_versions() -> dict[str, str]:
    out = {}
    for name in TRACKED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def suite_version() -> str:
    return bench.__version__
