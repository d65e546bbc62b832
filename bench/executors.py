"""Executors: run many RunSpecs and hand back records as they finish.

``local`` (default) is a process pool of ``workers`` processes (in-process when 1); ``ray`` sends
``run_one`` to a Ray cluster (imported lazily; ``pip install 'modebench[ray]'``; it connects to
``$RAY_ADDRESS`` when set, else starts a local Ray).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed

from bench.harness import run_one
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


def run_local(specs: list[RunSpec], workers: int) -> Iterator[RunRecord]:
    if workers <= 1 or len(specs) <= 1:
        for spec in specs:
            yield run_one(spec)
        return
    # One thread per worker process so `workers` processes share the cores fairly; spawn so no
    # child inherits a parent's thread pools.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(specs)), mp_context=ctx,
                             initializer=_exit_with_parent, initargs=(os.getpid(),)) as pool:
        futures = [pool.submit(run_one, spec.to_dict()) for spec in specs]
        for future in as_completed(futures):
            yield future.result()


def run_ray(specs: list[RunSpec], workers: int) -> Iterator[RunRecord]:
    try:
        import ray
    except ImportError:
        raise RuntimeError("the ray executor needs ray: pip install 'modebench[ray]'") from None
    if not ray.is_initialized():
        ray.init(address=os.environ.get("RAY_ADDRESS"), ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_one)
    pending = [remote.remote(spec.to_dict()) for spec in specs]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


def check_executor(executor: str) -> None:
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose from {', '.join(EXECUTORS)}")


def execute(specs: list[RunSpec], executor: str = "local", workers: int | None = None) -> Iterator[RunRecord]:
    check_executor(executor)
    workers = workers or default_workers()
    runner = run_local if executor == "local" else run_ray
    yield from runner(specs, workers)
