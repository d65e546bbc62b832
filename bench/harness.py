"""The harness: build run specs, run one (``run_one``, picklable for pools and Ray), prepare data.

Nothing here knows a particular env or method: it reads the registries, and picks the
evaluator of a run's task from ``EVALUATORS``.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import importlib.util
import logging
import random
import re
import resource
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from bench import protocol, provenance, records, suite
from bench.control import evaluate_control
from bench.hparams import canonical, method_class, run_params, settings, split_overrides
from bench.metrics import apply_mapping, errors_by_switch_distance, match_labels, score_episodes, score_groups
from bench.records import RunRecord
from bench.specs import CAPABILITIES, MethodSpec, RunSpec, check_profile, check_seeds, check_tasks
from bench.threads import single_threaded


def check_extra(method: MethodSpec) -> None:
    """Fail before anything runs when a method's optional dependency is missing."""
    if method.extra_module is None or importlib.util.find_spec(method.extra_module) is not None:
        return
    raise RuntimeError(f"method {method.id!r} needs the optional {method.extra!r} extra, which is not installed: "
                       f"{method.install_hint}")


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


MAX_WARNINGS = 20  # distinct messages kept per record
_NUMBER = re.compile(r"[-+]?\d[\d.]*(?:e[-+]?\d+)?")


@contextlib.contextmanager
def captured_warnings() -> Iterator[list[str]]:
    """Collect the warnings and the WARNING-and-up log records raised in the block instead of
    printing them (hmmlearn logs "Model is not converging" from EM; a matrix printed dozens).

    Messages that differ only in their numbers count as one: the first text is kept, with
    ``(xN)`` when it recurred; at most ``MAX_WARNINGS`` distinct ones, then a count of the rest.
    """
    seen: dict[str, list] = {}  # text with numbers masked -> [first text, count]
    dropped = 0
    out: list[str] = []

    def keep(text: str) -> None:
        nonlocal dropped
        key = _NUMBER.sub("#", text)
        if key in seen:
            seen[key][1] += 1
        elif len(seen) < MAX_WARNINGS:
            seen[key] = [text, 1]
        else:
            dropped += 1

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            keep(f"{record.name}: {record.getMessage()}")

    handler = Collect(logging.WARNING)
    root = logging.getLogger()
    root.addHandler(handler)  # with a root handler, logging's last resort no longer prints to stderr
    try:
        with warnings.catch_warnings():  # the filters in force stay; only the printing changes
            warnings.showwarning = lambda message, category, *args, **kwargs: keep(f"{category.__name__}: {message}")
            yield out
    finally:
        root.removeHandler(handler)
        out += [text if n == 1 else f"{text} (x{n})" for text, n in seen.values()]
        if dropped:
            out.append(f"... and {dropped} more warning(s)")


def recorded_ok(results_dir: str | Path) -> set[str]:
    """Run ids recorded ``ok``, also under their canonical hyperparameters (``hparams.canonical``),
    so a matrix resumes over runs recorded before a hyperparameter was added."""
    done = set()
    for r in records.load(results_dir):
        if r.status == "ok":
            done.add(r.run_id)
            done.add(RunSpec(r.method, r.env, r.seed, r.profile, canonical(r.method, r.params), r.protocol,
                             r.task).run_id)
    return done


def make_specs(methods: list[str], envs: list[str], seeds: list[int] | None, profile: str,
               overrides: dict[str, Any] | None = None, tasks: list[str] | None = None) -> list[RunSpec]:
    """Validate everything (ids, profile, seeds, tasks, hyperparameters) and build the matrix's specs.

    Every method runs each of its capabilities among ``tasks`` (default: all). ``seeds`` None:
    each env's profile seed count.
    """
    check_profile(profile)
    tasks = list(tasks or CAPABILITIES)
    check_tasks(tasks)
    env_specs = [suite.envs().spec(e) for e in envs]
    method_specs = [suite.methods().spec(m) for m in methods]
    per_method = split_overrides(overrides or {}, methods)
    specs = []
    if seeds is not None:
        check_seeds(seeds)
    for env in env_specs:
        for method in method_specs:
            method_tasks = [t for t in tasks if t in method.capabilities]
            if not method_tasks:
                raise ValueError(f"method {method.id!r} has no {' or '.join(repr(t) for t in tasks)} capability")
            # An env without a control budget (rl_steps 0: no actions or no task) has no control task.
            method_tasks = [t for t in method_tasks if t != "control" or env.budget(profile).rl_steps > 0]
            if not method_tasks:
                raise ValueError(f"env {env.id!r} has no control task (rl_steps is 0 under the {profile!r} profile); "
                                 f"method {method.id!r} has no other task to run on it")
            check_extra(method)
            for task in method_tasks:
                params = run_params(method.id, env.id, per_method[method.id], task)
                n_default = env.budget(profile).default_seeds(task)
                specs += [RunSpec(method.id, env.id, seed, profile, params,
                                  protocol.protocol_params(env.id, profile, seed, task), task)
                          for seed in (seeds if seeds is not None else range(n_default))]
    return specs


def _seed_everything(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def evaluate_modes(spec: RunSpec) -> tuple[dict[str, float], dict[str, Any], dict[str, list]]:
    """Fit the method on the protocol's training data and score it on the test episodes."""
    method_spec = suite.methods().spec(spec.method)
    groups = protocol.load(spec.env, spec.protocol)
    dataset, test = protocol.build(spec.env, spec.protocol, method_spec.train_labels, groups)
    method = method_class(spec.method)(**spec.params, seed=spec.seed)
    t0 = time.perf_counter()
    method.fit(dataset)
    fit_time = time.perf_counter() - t0
    shown = test if method_spec.sees_labels else [ep.without_labels() for ep in test]
    t0 = time.perf_counter()
    predictions = [np.asarray(method.predict_modes(ep), dtype=np.int64) for ep in shown]
    predict_time = time.perf_counter() - t0
    truth = [ep.transition_modes for ep in test]
    metrics = score_episodes(truth, predictions)
    if all("agent" in ep.extra for ep in test):  # a multi-agent env: each agent's stream scored too
        agents = [int(ep.extra["agent"][0]) for ep in test]
        for agent, scores in score_groups(truth, predictions, agents).items():
            metrics.update({f"agent{agent}/{k}": v for k, v in scores.items()})
    metrics["fit_time_s"] = fit_time
    metrics["predict_time_s"] = predict_time
    # The first test episode's labels, predictions under the scorer's pooled label matching: the
    # mode timeline figure (bench.plots) is drawn from records, without re-fitting.
    mapping = match_labels(truth, predictions)
    matched = [apply_mapping(p, mapping) for p in predictions]
    info = {"train_transitions": sum(len(e) for e in dataset.episodes),
            "test_transitions": sum(len(e) for e in test), **method.run_info(),
            "timeline": {"true": [int(v) for v in truth[0]], "predicted": [int(v) for v in matched[0]]},
            "test_errors_by_switch_distance": errors_by_switch_distance(truth, matched)}
    stages = method.stage_labels()
    if stages:
        info["stage_accuracy"] = stage_accuracy(groups, stages)
    return metrics, info, {}


def stage_accuracy(groups: dict[str, dict], stages: dict[str, dict[str, np.ndarray]]) -> dict[str, float]:
    """Hungarian-matched framewise accuracy of each of a method's stage labellings of its training
    transitions against the true modes (``ModeMethod.stage_labels``; ``groups``: the run's labelled
    datasets, ``protocol.load``), keyed ``group/stage``; for diagnosis only, after the fit."""
    out = {}
    for group, by_stage in stages.items():
        episodes = protocol.pooled(groups[group])
        truth = np.concatenate([ep.transition_modes for ep in episodes]) if episodes else np.zeros(0, np.int64)
        for stage, labels in by_stage.items():
            if len(labels) == len(truth) and len(truth):
                out[f"{group}/{stage}"] = float(np.mean(apply_mapping(labels, match_labels(truth, labels)) == truth))
    return out


# task -> evaluator(spec) -> (metrics, info, curves)
EVALUATORS: dict[str, Callable[[RunSpec], tuple[dict[str, float], dict[str, Any], dict[str, list]]]] = {
    "modes": evaluate_modes,
    "control": evaluate_control,
}


def run_one(spec: RunSpec | dict[str, Any]) -> RunRecord:
    """Run one spec to a RunRecord; any failure becomes a ``failed`` record, never an exception."""
    if isinstance(spec, dict):
        spec = RunSpec.from_dict(spec)
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    metrics: dict[str, float] = {}
    info: dict[str, Any] = {}
    curves: dict[str, list] = {}
    error = None
    label = "?"
    with captured_warnings() as caught:
        try:
            label = settings(spec.method, spec.env, spec.params, spec.task)
            _seed_everything(spec.seed)
            limit = spec.protocol.get("fit_time_limit_s")
            what = f"{spec.method} {spec.task} on {spec.env} ({spec.profile} profile)"
            with single_threaded(), time_limit(limit, what):
                metrics, info, curves = EVALUATORS[spec.task](spec)
        except Exception as exc:  # recorded, and the matrix goes on
            error = f"{type(exc).__name__}: {exc}"
    if caught:
        info["warnings"] = caught
    # Peak resident memory of this process so far (Linux reports KiB): an upper bound for this run
    # when a worker ran several, exact for the first run of a process.
    info["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return RunRecord(
        run_id=spec.run_id, method=spec.method, env=spec.env, seed=spec.seed, profile=spec.profile,
        status="failed" if error else "ok", error=error, metrics=metrics, params=spec.params,
        protocol=spec.protocol, wall_time_s=time.perf_counter() - t0, started_at=started,
        version=provenance.suite_version(), git_commit=provenance.git_commit(),
        packages=provenance.package_versions(), curves=curves, info=info, task=spec.task, settings=label,
    )


def prepare_data(specs: list[RunSpec], progress: Callable | None = None) -> None:
    """Collect (or find cached) every dataset the specs need, in this process, before the
    runs start, so parallel workers never write the same dataset."""
    from bench.data import collect

    requests = sorted({r for s in specs for rs in protocol.data_requests(s.env, s.protocol).values() for r in rs},
                      key=lambda r: (r.env, r.variant, r.seed))
    iterator = progress(requests, desc="collect", unit="dataset") if progress else requests
    for request in iterator:
        collect(request)
