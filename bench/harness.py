"""The harness: build run specs, run one (``run_one``, picklable for pools and Ray), prepare data.

Nothing here knows a particular env or method: it reads the registries, and picks the
evaluator of a run's task from ``EVALUATORS``.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import importlib.util
import json
import logging
import math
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
from bench.control import evaluate_control, evaluate_control_block
from bench.hparams import (
    canonical,
    method_class,
    preset_name,
    run_params,
    settings,
    split_overrides,
    split_presets,
)
from bench.metrics import apply_mapping, errors_by_switch_distance, match_labels, score_episodes, score_groups
from bench.records import RunRecord
from bench.specs import CAPABILITIES, EnvSpec, MethodSpec, RunSpec, check_profile, check_seeds, check_tasks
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


def recorded(results_dir: str | Path) -> dict[str, RunRecord]:
    """The ``ok`` records of a results folder by run id, each also under the id of its canonical
    hyperparameters (``hparams.canonical``), so a matrix resumes over runs recorded before a
    hyperparameter was added; of a run recorded ok twice, the last."""
    done: dict[str, RunRecord] = {}
    for r in records.load(results_dir):
        if r.status == "ok":
            done[r.run_id] = r
            done[RunSpec(r.method, r.env, r.seed, r.profile, canonical(r.method, r.params), r.protocol,
                         r.task, r.preset).run_id] = r
    return done


def recorded_ok(results_dir: str | Path) -> set[str]:
    """Run ids recorded ``ok`` (``recorded``)."""
    return set(recorded(results_dir))


def pending(specs: list[RunSpec], results_dir: str | Path) -> tuple[list[RunSpec], dict[str, RunRecord]]:
    """The specs still to run, and the ok records of those already run (``recorded``)."""
    done = recorded(results_dir)
    return [s for s in specs if s.run_id not in done], done


def run_specs(todo: list[RunSpec], results_dir: str | Path, executor: str = "local", workers: int | None = None,
              progress: Callable | None = None, block_size: int | None = None) -> Iterator[RunRecord]:
    """The one run path (``bench run``, ``bench tune``): collect the datasets ``todo`` needs in
    this process, execute the specs, and append each record to the results folder as it ends,
    then yield it. A dataset this process repaired (``bench.data.repairs``) is named in the
    record's ``info["data_repairs"]``, as a worker names its own."""
    from bench.executors import execute

    prepare_data(todo, progress)
    runs = execute(todo, executor, workers, block_size)
    for record in progress(runs, total=len(todo), desc="runs", unit="run") if progress else runs:
        repaired = data_repairs(record.env, record.protocol)
        if repaired and "data_repairs" not in record.info:
            record.info["data_repairs"] = repaired
        records.append(record, results_dir)
        yield record


def data_repairs(env: str, protocol_params: dict[str, Any]) -> list[dict[str, str]]:
    """This process's repairs of a run's datasets (``bench.data.repairs``)."""
    from bench import data

    return data.repairs([r for rs in protocol.data_requests(env, protocol_params).values() for r in rs])


def make_specs(methods: list[str], envs: list[str], seeds: list[int] | None, profile: str,
               overrides: dict[str, Any] | None = None, tasks: list[str] | None = None,
               presets: list[str] | None = None, method_params: list[dict[str, Any]] | None = None) -> list[RunSpec]:
    """Validate everything (ids, profile, seeds, tasks, presets, hyperparameters) and build the
    matrix's specs.

    Every method runs each of its capabilities among ``tasks`` (default: all). ``seeds`` None:
    each env's profile seed count. ``presets``: ``--preset`` values (``hparams.split_presets``;
    ``best`` is each env's own best known preset). ``method_params``: per entry of ``methods``,
    hyperparameters of a method object (``bench.api``), a layer under ``overrides``.
    """
    check_profile(profile)
    tasks = list(tasks or CAPABILITIES)
    check_tasks(tasks)
    if seeds is not None:
        check_seeds(seeds)
    env_specs = [suite.envs().spec(e) for e in envs]
    method_specs = [suite.methods().spec(m) for m in methods]
    per_method = split_overrides(overrides or {}, methods)
    per_preset = split_presets(presets or [], methods)
    layers = method_params or [{} for _ in methods]
    specs = []
    for env in env_specs:
        for method, layer in zip(method_specs, layers, strict=True):
            method_tasks = tasks_to_run(method, env, tasks, profile)
            check_extra(method)
            preset = preset_name(method.id, env.id, per_preset[method.id])
            for task in method_tasks:
                params = run_params(method.id, env.id, {**layer, **per_method[method.id]}, task, preset, profile)
                label = settings(method.id, env.id, params, task, profile)
                n_default = env.budget(profile).default_seeds(task)
                specs += [RunSpec(method.id, env.id, seed, profile, params,
                                  protocol.protocol_params(env.id, profile, seed, task), task, preset, label)
                          for seed in (seeds if seeds is not None else range(n_default))]
    return specs


def tasks_to_run(method: MethodSpec, env: EnvSpec, tasks: list[str], profile: str) -> list[str]:
    """The method's capabilities among ``tasks``, ``control`` only where the env has a control task
    under the profile; refused where none is left."""
    method_tasks = [t for t in tasks if t in method.capabilities]
    if not method_tasks:
        raise ValueError(f"method {method.id!r} has no {' or '.join(repr(t) for t in tasks)} capability")
    # An env without a control budget (rl_steps 0: no actions or no task) has no control task.
    method_tasks = [t for t in method_tasks if t != "control" or env.budget(profile).rl_steps > 0]
    if not method_tasks:
        raise ValueError(f"env {env.id!r} has no control task (rl_steps is 0 under the {profile!r} profile); "
                         f"method {method.id!r} has no other task to run on it")
    return method_tasks


def _caches_beside_the_data() -> None:
    """torch's compile cache (created on first import of torch._dynamo, which SB3's optimiser
    step pulls in) defaults to the temp directory: keep it beside the dataset cache, so a run
    writes nothing outside its results folder and the suite's caches."""
    import os

    from bench.data import data_root

    os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(data_root().parent / "torchinductor"))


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
# task -> evaluator of a block of seeds (``blocks``) -> per spec its result or its exception
BLOCK_EVALUATORS: dict[str, Callable[[list[RunSpec]], list[Any]]] = {"control": evaluate_control_block}


def run_one(spec: RunSpec | dict[str, Any]) -> RunRecord:
    """Run one spec to a RunRecord; any failure becomes a ``failed`` record, never an exception."""
    return run_block([spec])[0]


def run_block(specs: list[RunSpec | dict[str, Any]]) -> list[RunRecord]:
    """Run specs that differ only in their seed together (``blocks``): one record per spec, each
    ``failed`` alone when its seed failed. A single spec runs its task's evaluator."""
    specs = [RunSpec.from_dict(s) if isinstance(s, dict) else s for s in specs]
    first = specs[0]
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    results: list[Any] = []
    label = "?"
    with captured_warnings() as caught:
        try:
            label = first.settings or settings(first.method, first.env, first.params, first.task, first.profile)
            _caches_beside_the_data()
            _seed_everything(first.seed)
            what = f"{first.method} {first.task} on {first.env} ({first.profile} profile)"
            with single_threaded(), time_limit(run_time_limit(specs), what):
                if len(specs) == 1:
                    results = [EVALUATORS[first.task](first)]
                else:
                    results = BLOCK_EVALUATORS[first.task](specs)
        except Exception as exc:  # recorded, and the matrix goes on
            results = [exc] * len(specs)
    wall = time.perf_counter() - t0
    out = []
    for spec, result in zip(specs, results, strict=True):
        info: dict[str, Any] = {}
        metrics: dict[str, float] = {}
        curves: dict[str, list] = {}
        error = f"{type(result).__name__}: {result}" if isinstance(result, BaseException) else None
        if error is None:
            metrics, info, curves = result
        if caught:
            info["warnings"] = caught
        repaired = data_repairs(spec.env, spec.protocol)
        if repaired:
            info["data_repairs"] = repaired
        # Peak resident memory of this process so far (Linux reports KiB): an upper bound for this run
        # when a worker ran several, exact for the first run of a process.
        info["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        info["machine"] = provenance.machine()
        if len(specs) > 1:
            info["block_wall_time_s"] = wall
        # A block's seeds share its wall time: each record carries its share, so sums stay right.
        out.append(make_record(spec, error, metrics=metrics, wall_time_s=wall / len(specs), started_at=started,
                               curves=curves, info=info, settings=label))
    return out


def run_time_limit(specs: list[RunSpec]) -> float | None:
    """Seconds a job may take: the profile's limit for one run at one SAC update per real step,
    times the job's seeds and its ``gradient_steps``, so a limit grows with the work a
    configuration asks for instead of failing the runs with a higher update ratio by construction."""
    limit = specs[0].protocol.get("fit_time_limit_s")
    if not limit:
        return None
    updates = max(1, int(specs[0].params.get("gradient_steps", 1))) if specs[0].task == "control" else 1
    return float(limit) * len(specs) * updates


MAX_BLOCK = 10  # seeds per stacked block at most


def blocks(specs: list[RunSpec], workers: int = 1, size: int | None = None) -> list[list[RunSpec]]:
    """The specs as units of work: specs that differ only in their seed, of a method whose
    configuration stacks (``ControlMethod.stacks``), share blocks of ``size`` seeds (None: enough
    blocks to keep ``workers`` busy, at most ``MAX_BLOCK`` seeds each); every other spec alone.
    A seed's record does not depend on its block (``methods.sac_block``), so the block is not
    part of the run id."""
    groups: dict[tuple, list[RunSpec]] = {}
    alone: list[list[RunSpec]] = []
    for spec in specs:
        if spec.task == "control" and method_class(spec.method)(**spec.params).stacks():
            key = (spec.method, spec.env, spec.profile, spec.task, spec.preset, json.dumps(spec.params, sort_keys=True))
            groups.setdefault(key, []).append(spec)
        else:
            alone.append([spec])
    out = []
    for group in groups.values():
        n = size or min(MAX_BLOCK, max(1, math.ceil(len(group) / max(1, workers))))
        out += [group[i:i + n] for i in range(0, len(group), n)]
    return out + alone


def make_record(spec: RunSpec, error: str | None, started_at: str | None = None, **fields: Any) -> RunRecord:
    """The one place a spec becomes a record: ``failed`` with ``error``, else ``ok``; the spec's
    fields and the provenance (suite version, commit, packages) filled in."""
    started_at = started_at or dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    fields = {"metrics": {}, "wall_time_s": 0.0, "settings": spec.settings or "?", **fields}
    return RunRecord(
        run_id=spec.run_id, method=spec.method, env=spec.env, seed=spec.seed, profile=spec.profile,
        status="failed" if error else "ok", error=error, params=spec.params, protocol=spec.protocol,
        started_at=started_at, version=provenance.suite_version(), git_commit=provenance.git_commit(),
        packages=provenance.package_versions(), task=spec.task, preset=spec.preset, **fields,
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
