"""The Python API: ``bench.run`` returns records and ``bench.leaderboard`` a board, so a notebook
needs no subprocess. ``bench run`` is a thin layer over ``plan`` and ``run_plan``.

A method is an id (registered, or a class path ``"package.module:Class"``), a class, or an
instance. A class or instance runs under its class path (or the id registered for that class),
an instance with its hyperparameters (scikit-learn's ``get_params``) as a layer under
``overrides``, so the record holds the class path and every parameter: the run can be repeated
as ``bench run --method package.module:Class --set k=v``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench import paths, suite
from bench.hparams import HARNESS_OWNED, signature_defaults
from bench.records import RunRecord
from bench.registry import load_entry_point
from bench.specs import RunSpec

if TYPE_CHECKING:
    import pandas as pd


def _listed(value: Any) -> list:
    """A single item or an iterable of items (a string counts as one)."""
    if isinstance(value, (str, type)) or not isinstance(value, Iterable):
        return [value]
    return list(value)


def class_path(cls: type) -> str:
    """``"module:QualName"``, checked to import back to ``cls`` (a class defined inside a function
    does not, and a worker process could not build it)."""
    path = f"{cls.__module__}:{cls.__qualname__}"
    try:
        found = load_entry_point(path)
    except (ImportError, AttributeError):
        found = None
    if found is not cls:
        raise ValueError(f"method class {cls.__qualname__} cannot be imported as {path!r}; define it at the "
                         f"top level of a module")
    return path


def method_id(cls: type) -> str:
    """The registered id whose entry point is ``cls``, else its class path."""
    path = class_path(cls)
    return next((s.id for s in suite.methods() if s.entry_point == path), path)


def object_params(method: Any) -> dict[str, Any]:
    """An instance's hyperparameters: ``get_params(deep=False)``, else its attributes named as its
    ``__init__`` arguments (the scikit-learn convention); harness-owned ones (``seed``) dropped."""
    if hasattr(method, "get_params"):
        params = dict(method.get_params(deep=False))
    else:
        params = {k: getattr(method, k) for k in signature_defaults(type(method)) if hasattr(method, k)}
    return {k: v for k, v in params.items() if k not in HARNESS_OWNED}


def method_entry(method: Any) -> tuple[str, dict[str, Any]]:
    """(id, object hyperparameters) of one ``methods`` item."""
    if isinstance(method, str):  # an id or a class path, as given
        return method, {}
    if inspect.isclass(method):
        return method_id(method), {}
    return method_id(type(method)), object_params(method)


def plan(methods: Any, envs: Any, seeds: int | list[int] | None = None, profile: str = "quick",
         task: str | list[str] | None = None, overrides: dict[str, Any] | None = None,
         presets: str | list[str] | None = None) -> list[RunSpec]:
    """Validate a matrix and return its specs (``harness.make_specs``); nothing runs.

    ``seeds``: a count (seeds 0..N-1), a list of seeds, or None (each env's profile count).
    ``overrides``: ``--set`` values (``{"k": v}`` for every method, ``{"METHOD.k": v}`` for one).
    """
    from bench.harness import make_specs

    entries = [method_entry(m) for m in _listed(methods)]
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ValueError("seeds must be at least 1")
        seeds = list(range(seeds))
    return make_specs([i for i, _ in entries], [str(e) for e in _listed(envs)], seeds, profile, overrides,
                      _listed(task) if task is not None else None, _listed(presets) if presets else None,
                      [p for _, p in entries])


def in_process_only(specs: list[RunSpec]) -> bool:
    """A class of ``__main__`` (a notebook's, a script's) cannot be imported by a worker process."""
    return any(s.method.startswith("__main__:") for s in specs)


def check_run_options(executor: str = "local", workers: int | None = None, block_size: int | None = None,
                      results: str | Path | None = None) -> Path:
    """How a plan is to run, checked before anything is planned or run (``bench run``, ``bench tune``
    and ``run_plan`` alike); the results folder, which may not exist yet but may not be a file."""
    from bench.executors import check_executor

    check_executor(executor)
    for name, value in (("workers", workers), ("block-size", block_size)):
        if value is not None and value < 1:
            raise ValueError(f"--{name} must be at least 1")
    return results_folder(results)


def results_folder(path: str | Path | None, option: str = "--results") -> Path:
    """A results folder (None: the default one): it may not exist yet, but it may not be a file."""
    folder = Path(path) if path is not None else paths.results_dir()
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{option} {folder} is a file; give a folder (its records go to {folder}/records.jsonl)")
    return folder


def run_plan(specs: list[RunSpec], results: str | Path | None = None, executor: str = "local",
             workers: int | None = None, block_size: int | None = None, progress: Callable | None = None,
             on_record: Callable[[RunRecord], None] | None = None) -> list[RunRecord]:
    """Run the specs not yet recorded ok in ``results`` and return every spec's record, in the
    specs' order: the earlier ok record of a run already done, else the new one. ``on_record``
    sees each new record as it is appended."""
    from bench.harness import pending, run_specs

    results = check_run_options(executor, workers, block_size, results)
    todo, done = pending(specs, results)
    workers = 1 if in_process_only(todo) else workers
    new = {}
    for record in run_specs(todo, results, executor, workers, progress, block_size):
        new[record.run_id] = record
        if on_record is not None:
            on_record(record)
    return [new.get(s.run_id) or done[s.run_id] for s in specs]


def run(methods: Any, envs: Any, seeds: int | list[int] | None = None, profile: str = "quick",
        task: str | list[str] | None = None, results: str | Path | None = None, *,
        overrides: dict[str, Any] | None = None, presets: str | list[str] | None = None, executor: str = "local",
        workers: int | None = None, block_size: int | None = None, progress: Callable | None = None,
        on_record: Callable[[RunRecord], None] | None = None) -> list[RunRecord]:
    """Run a method x env x seed matrix, as ``bench run`` does, and return its records.

    ``methods``: ids, class paths, classes or instances (module doc); ``envs``: env ids;
    ``results``: the results folder (default ``$MODEBENCH_RESULTS`` or ``./results``), where runs
    already recorded ok are not run again. Example::

        records = bench.run(methods=[KMeansModes(k=3)], envs=["pointmass"], seeds=2, profile="smoke")
    """
    specs = plan(methods, envs, seeds, profile, task, overrides, presets)
    return run_plan(specs, results, executor, workers, block_size, progress, on_record)


def leaderboard(results: str | Path | None = None, task: str = "modes") -> pd.DataFrame:
    """The board of ``task`` (``"modes"`` or ``"control"``) over a results folder's records, as
    ``bench leaderboard`` writes it (``bench.leaderboard.table``)."""
    from bench.leaderboard import BOARDS, table

    if task not in BOARDS:
        raise ValueError(f"unknown task {task!r}; choose from {', '.join(BOARDS)}")
    return table(task, results if results is not None else paths.results_dir())
