"""The harness: build run specs, run one (``run_one``, picklable for pools and Ray), run a matrix.

Nothing here knows a particular env or method: it reads the registries.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import importlib.util
import random
import resource
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from bench import protocol, provenance
from bench.hparams import HParamError, resolve
from bench.metrics import score_episodes
from bench.records import RunRecord
from bench.registry import load_entry_point
from bench.specs import PROFILES, RunSpec

# Optional extras: the module that proves one is installed, and how to install it.
EXTRAS = {
    "ssm": ("ssm", "make ssm (pip install cython numpy autograd && pip install --no-build-isolation ssm==0.0.1)"),
}


def check_extra(method_id: str, extra: str | None) -> None:
    """Fail before anything runs when a method's optional dependency is missing."""
    if extra is None or extra not in EXTRAS:
        return
    module, hint = EXTRAS[extra]
    if importlib.util.find_spec(module) is None:
        raise RuntimeError(f"method {method_id!r} needs the optional {extra!r} extra, which is not installed: {hint}")


class RunTimeout(TimeoutError):
    """A run exceeded its profile's time limit."""


@contextlib.contextmanager
def time_limit(seconds: float | None, what: str) -> Iterator[None]:
    """Raise RunTimeout in the block after ``seconds`` (SIGALRM; main thread only, else no limit)."""
    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def _expire(signum, frame):
        raise RunTimeout(f"{what} exceeded the time limit of {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, _expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def split_overrides(overrides: dict[str, Any], method_ids: list[str]) -> dict[str, dict[str, Any]]:
    """``{"k": v, "hmm.k2": w}`` -> per-method overrides; a bare key applies to every method."""
    per: dict[str, dict[str, Any]] = {m: {} for m in method_ids}
    for key, value in overrides.items():
        target, dot, name = key.partition(".")
        if dot and target in per:
            per[target][name] = value
        elif dot:
            raise HParamError(f"--set {key}: method {target!r} is not in this run")
        else:
            for m in method_ids:
                per[m][key] = value
    return per


def make_specs(methods: list[str], envs: list[str], seeds: list[int], profile: str,
               overrides: dict[str, Any] | None = None) -> list[RunSpec]:
    """Validate everything (ids, profile, seeds, hyperparameters) and build the matrix's specs."""
    from envs import ENVS
    from methods import METHODS

    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; choose from {', '.join(PROFILES)}")
    if any(s < 0 for s in seeds):
        raise ValueError("seeds must be non-negative integers")
    env_specs = [ENVS.spec(e) for e in envs]
    method_specs = [METHODS.spec(m) for m in methods]
    per_method = split_overrides(overrides or {}, methods)
    specs = []
    for env in env_specs:
        for method in method_specs:
            if "modes" not in method.capabilities:
                raise ValueError(f"method {method.id!r} has no 'modes' capability")
            check_extra(method.id, method.extra)
            params = run_params(method.id, env.id, per_method[method.id])
            for seed in seeds:
                specs.append(RunSpec(method.id, env.id, seed, profile, params,
                                     protocol.protocol_params(env.id, profile, seed)))
    return specs


def run_params(method_id: str, env_id: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The hyperparameters a run records: resolved, with ``n_modes: None`` as the env's count."""
    from envs import ENVS

    params = resolve(method_id, env_id, overrides)
    if "n_modes" in params and params["n_modes"] is None:
        params["n_modes"] = ENVS.spec(env_id).n_modes
    return params


@contextlib.contextmanager
def _single_threaded() -> Iterator[None]:
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            yield
    finally:
        torch.set_num_threads(threads)


def _seed_everything(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def evaluate_modes(spec: RunSpec) -> tuple[dict[str, float], dict[str, Any]]:
    """Fit the method on the protocol's training data and score it on the test episodes."""
    from methods import METHODS

    method_spec = METHODS.spec(spec.method)
    cls = load_entry_point(method_spec.entry_point)
    dataset, test = protocol.build(spec.env, spec.protocol)
    method = cls(**spec.params, seed=spec.seed)
    t0 = time.perf_counter()
    method.fit(dataset)
    fit_time = time.perf_counter() - t0
    shown = test if method_spec.sees_labels else [ep.without_labels() for ep in test]
    t0 = time.perf_counter()
    predictions = [np.asarray(method.predict_modes(ep), dtype=np.int64) for ep in shown]
    predict_time = time.perf_counter() - t0
    metrics = score_episodes([ep.transition_modes for ep in test], predictions)
    metrics["fit_time_s"] = fit_time
    metrics["predict_time_s"] = predict_time
    info = {"train_transitions": sum(len(e) for e in dataset.episodes),
            "test_transitions": sum(len(e) for e in test), **method.run_info()}
    return metrics, info


def run_one(spec: RunSpec | dict[str, Any]) -> RunRecord:
    """Run one spec to a RunRecord; any failure becomes a ``failed`` record, never an exception."""
    if isinstance(spec, dict):
        spec = RunSpec.from_dict(spec)
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    metrics: dict[str, float] = {}
    info: dict[str, Any] = {}
    error = None
    try:
        _seed_everything(spec.seed)
        limit = spec.protocol.get("fit_time_limit_s")
        # One BLAS/torch thread per run: parallel runs share the cores fairly (oversubscribed
        # BLAS made a 6 s fit take 46 s on 2 cores) and results do not depend on thread count.
        with _single_threaded(), time_limit(limit, f"{spec.method} on {spec.env} ({spec.profile} profile)"):
            metrics, info = evaluate_modes(spec)
    except Exception as exc:  # recorded, and the matrix goes on
        error = f"{type(exc).__name__}: {exc}"
    # Peak resident memory of this process so far (Linux reports KiB): an upper bound for this run
    # when a worker ran several, exact for the first run of a process.
    info["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return RunRecord(
        run_id=spec.run_id, method=spec.method, env=spec.env, seed=spec.seed, profile=spec.profile,
        status="failed" if error else "ok", error=error, metrics=metrics, params=spec.params,
        protocol=spec.protocol, wall_time_s=time.perf_counter() - t0, started_at=started,
        version=provenance.suite_version(), git_commit=provenance.git_commit(),
        packages=provenance.package_versions(), info=info,
    )


def prepare_data(specs: list[RunSpec], progress: Callable | None = None) -> None:
    """Collect (or find cached) every dataset the specs need, in this process, before the
    runs start, so parallel workers never write the same dataset."""
    requests = sorted({r for s in specs for rs in protocol.data_requests(s.env, s.protocol).values() for r in rs},
                      key=lambda r: (r.env, r.variant, r.seed))
    iterator = progress(requests, desc="collect", unit="dataset") if progress else requests
    for request in iterator:
        protocol.load(request)
