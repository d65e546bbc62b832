"""Executors: run many RunSpecs and hand back records as they finish.

The unit of work is a job (``harness.blocks``): a block of seeds that train together, or one
spec. ``local`` (default) is a process pool of ``workers`` processes (in-process when 1); ``ray``
sends ``run_block`` to a Ray cluster (imported lazily; ``pip install 'modebench[ray]'``; it
connects to ``$RAY_ADDRESS`` when set, else starts a local Ray), one CPU per job. Ray's workers
get the driver's ``$MODEBENCH_DATA``, so a dataset folder on a shared filesystem serves every node.
A run that fails inside ``run_block`` is a ``failed`` record either way; under Ray, so is every
run of a job whose worker died (out of memory, a lost node) once Ray's retries are spent.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed

from bench.data import DATA_ENV_VAR
from bench.harness import blocks, make_record, run_block
from bench.records import RunRecord
from bench.specs import RunSpec

EXECUTORS = ("local", "ray")


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _exit_with_parent(parent_pid: int) -> None:
    """Pool-worker initializer: a worker whose matrix process was killed exits instead of
    computing runs nobody will record."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def run_local(jobs: list[list[RunSpec]], workers: int) -> Iterator[RunRecord]:
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield from run_block(job)
        return
    # One thread per worker process so `workers` processes share the cores fairly; spawn so no
    # child inherits a parent's thread pools.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx,
                             initializer=_exit_with_parent, initargs=(os.getpid(),)) as pool:
        futures = [pool.submit(run_block, [spec.to_dict() for spec in job]) for job in jobs]
        for future in as_completed(futures):
            yield from future.result()


def run_ray(jobs: list[list[RunSpec]], workers: int) -> Iterator[RunRecord]:
    try:
        import ray
    except ImportError:
        raise RuntimeError("the ray executor needs ray: pip install 'modebench[ray]'") from None
    if not ray.is_initialized():
        env_vars = {DATA_ENV_VAR: os.environ[DATA_ENV_VAR]} if DATA_ENV_VAR in os.environ else {}
        ray.init(address=os.environ.get("RAY_ADDRESS"), ignore_reinit_error=True, log_to_driver=False,
                 runtime_env={"env_vars": env_vars})
    remote = ray.remote(num_cpus=1)(run_block)
    pending = {remote.remote([spec.to_dict() for spec in job]): job for job in jobs}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        job = pending.pop(done[0])
        try:
            yield from ray.get(done[0])
        except ray.exceptions.RayError as exc:  # not from run_block, which records its own failures
            cause = getattr(exc, "cause", None) or exc
            for spec in job:
                yield failed_record(spec, f"{type(cause).__name__}: {cause}")


def failed_record(spec: RunSpec, error: str) -> RunRecord:
    """The record of a run that never returned one (its worker died)."""
    return make_record(spec, error)


def check_executor(executor: str) -> None:
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose from {', '.join(EXECUTORS)}")


def execute(specs: list[RunSpec], executor: str = "local", workers: int | None = None,
            block_size: int | None = None) -> Iterator[RunRecord]:
    """Run the specs in their units of work (``harness.blocks``: stacked seeds together, every
    other spec alone), yielding records as they finish."""
    check_executor(executor)
    workers = workers or default_workers()
    runner = run_local if executor == "local" else run_ray
    yield from runner(blocks(specs, workers, block_size), workers)
