"""What a record says about where it came from: suite version, git commit, package versions."""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

import bench
from bench import paths

TRACKED_PACKAGES = (
    "numpy", "scipy", "scikit-learn", "torch", "gymnasium", "stable-baselines3", "minari",
    "hmmlearn", "pymunk", "mujoco", "box2d", "ssm", "autograd", "rapidfuzz", "pandas",
)


# Run records and tuning studies are data the suite itself appends to (a resumed `bench tune` writes its
# journal before its first run), so changes under these paths do not make the code of a run "dirty".
DATA_PATHS = ("records",)


@functools.cache
def git_commit() -> str:
    if not paths.in_checkout():  # an installed package: a repository around site-packages is not its code
        return "unknown"
    return describe_commit(paths.SOURCE_ROOT)


def describe_commit(root: Path) -> str:
    """HEAD of the repository at ``root``, with ``-dirty`` when a tracked file outside DATA_PATHS has changed."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=5).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD") or "unknown"
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".",
                    *(f":(exclude){p}" for p in DATA_PATHS))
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


@functools.cache
def machine() -> dict[str, Any]:
    """The processor, the kernels it selects and its speed: the same code, seed and data can give
    other floats on another CPU (torch's and OpenBLAS's AVX2 and AVX-512 kernels sum in other
    orders), and a fit bounded by wall-clock time (``max_fit_seconds``) runs fewer iterations on a
    slower or busier one, so a record that differs from another made elsewhere can say why."""
    import platform

    from threadpoolctl import threadpool_info

    model = ""
    try:
        model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith("model name")), "")
    except OSError:
        pass
    out = {"arch": platform.machine(), "cpu": model or platform.processor()}
    try:
        import torch

        out["torch_cpu_capability"] = str(torch.backends.cpu.get_cpu_capability())
    except (ImportError, AttributeError):
        pass
    blas = [f"{i.get('internal_api')}:{i.get('architecture')}" for i in threadpool_info()
            if i.get("user_api") == "blas"]
    if blas:
        out["blas"] = ",".join(sorted(set(blas)))
    out["speed_probe_ms"] = speed_probe_ms()
    return out


PROBE_REPEATS = 25
PROBE_STEPS = 400


@functools.cache
def speed_probe_ms() -> float:
    """Milliseconds a fixed loop of small numpy solves takes here, the fastest of a few repeats
    (the fastest is the least disturbed by other processes): the per-call work that dominates the
    ssm baselines' Laplace-EM, so two machines' figures say how many of its iterations a wall-clock
    budget buys on each. About 0.3 s, once per process."""
    import time

    import numpy as np

    rng = np.random.default_rng(0)
    a = rng.standard_normal((4, 4)) + 4.0 * np.eye(4)
    b = rng.standard_normal(4)
    best = float("inf")
    for _ in range(PROBE_REPEATS):
        start = time.perf_counter()
        x = b
        for _ in range(PROBE_STEPS):
            x = np.linalg.solve(a, x + b)
            x = x / (1.0 + np.abs(x).sum())
        best = min(best, time.perf_counter() - start)
    return round(best * 1000.0, 3)
