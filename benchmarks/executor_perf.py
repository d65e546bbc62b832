"""Parallel efficiency of the executors: one 16-run smoke matrix through the local pool and
through a local Ray instance, with 1 and 2 workers (a benchmark, not a test).

Usage: .venv/bin/python benchmarks/executor_perf.py [--executors local ray] [--workers 1 2]
       [--methods hmm random]   (e.g. ``--methods swmpo oracle`` for runs of ~10 s, not ~0.2 s)
       [--smoke] [--record [--history DIR]]

Prints wall time per (executor, workers) and the speed-up over the same executor with 1 worker;
efficiency = speed-up / workers. Datasets are collected before the clock starts; the Ray timing
includes starting the local Ray instance's workers (not ``ray.init`` itself). ``--smoke``: the
local executor with one worker on seed 0 only (4 runs; seconds, for the tests). ``--record``:
append the figures (``<executor>_w<workers>_wall_s`` and ``_efficiency``) to the perf history
(``bench.perf``; ``bench perf`` prints it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.executors import execute  # noqa: E402
from bench.harness import make_specs, prepare_data  # noqa: E402

MATRIX = {"methods": ["hmm", "random"], "envs": ["toy-switching", "pointmass"], "seeds": [0, 1, 2, 3]}
SMOKE = {"executors": ["local"], "workers": [1], "seeds": [0]}


def main() -> None:
    from bench import perf

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--executors", nargs="*", default=["local", "ray"])
    parser.add_argument("--workers", nargs="*", type=int, default=[1, 2])
    parser.add_argument("--methods", nargs="*", default=MATRIX["methods"], help="two methods x two envs x 4 seeds")
    parser.add_argument("--smoke", action="store_true", help="local, 1 worker, seed 0 only: for the tests")
    perf.add_arguments(parser)
    args = parser.parse_args()
    seeds = MATRIX["seeds"]
    if args.smoke:
        args.executors, args.workers, seeds = SMOKE["executors"], SMOKE["workers"], SMOKE["seeds"]
    specs = make_specs(args.methods, MATRIX["envs"], seeds, "smoke", tasks=["modes"])
    prepare_data(specs)
    figures = {}
    for executor in args.executors:
        single = None
        for workers in args.workers:
            if executor == "ray":  # Ray runs as many at once as its cluster has CPUs
                import ray

                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            t0 = time.perf_counter()
            records = list(execute(specs, executor, workers))
            wall = time.perf_counter() - t0
            if executor == "ray":
                ray.shutdown()
            failed = sum(r.status != "ok" for r in records)
            single = wall if workers == 1 else single
            speedup = single / wall if single else float("nan")
            print(f"{executor:5s} workers={workers}: {len(records)} runs ({failed} failed) in {wall:6.1f} s; "
                  f"speed-up {speedup:.2f}, efficiency {speedup / workers:.2f}", flush=True)
            figures[f"{executor}_w{workers}_wall_s"] = wall
            figures[f"{executor}_w{workers}_efficiency"] = speedup / workers
    if args.record:
        print(f"recorded in {perf.append('executor_perf', figures, args, args.history)}")


if __name__ == "__main__":
    main()
