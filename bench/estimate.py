"""What a matrix will cost, said before it starts: a rough wall time per run from earlier records.

Three sources, best first, from earlier ``ok`` records (the run's results folder and the suite's
committed ``records/``): the median wall time of runs of the same method, env, task, profile and
hyperparameters; else of the same method, env, task and profile in any configuration; else the
method's median time per unit of budget in any env's records (per training transition for
``modes``, per real step for ``control``) times this env's budget. Rough by design: a tuned
configuration, a preset or a loaded machine moves it; it is printed, never used to decide.
"""

from __future__ import annotations

import json
import statistics
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path

from bench import records, suite
from bench.records import RunRecord
from bench.specs import RunSpec

COMMITTED = Path(__file__).resolve().parent.parent / "records"


def _units(env: str, profile: str, task: str) -> float:
    """A run's budget: training transitions (modes) or real env steps (control)."""
    spec = suite.envs().spec(env)
    budget = spec.budget(profile)
    if task == "control":
        return float(budget.rl_steps)
    episodes = budget.offline_episodes * len(spec.offline_variants) + budget.active_episodes
    return float(episodes * budget.episode_steps)


def earlier_records(results_dir: str | Path) -> list[RunRecord]:
    """ok records of the results folder and of the suite's committed folders (those that exist)."""
    folders = [Path(results_dir), *sorted(p.parent for p in COMMITTED.glob("*/records.jsonl"))]
    seen: set[Path] = set()
    out = []
    for folder in folders:
        if folder.resolve() in seen:
            continue
        seen.add(folder.resolve())
        out += [r for r in records.load(folder) if r.status == "ok"]
    return out


def _config(params: dict) -> str:
    return json.dumps(params, sort_keys=True, default=str)


def estimate(specs: Iterable[RunSpec], history: Iterable[RunRecord]) -> dict[tuple[str, str, str], float | None]:
    """(method, env, task) -> rough seconds per run of ``specs`` (None: no record to go by)."""
    same: dict[tuple, list[float]] = defaultdict(list)
    exact: dict[tuple, list[float]] = defaultdict(list)
    rate: dict[tuple, list[float]] = defaultdict(list)
    for r in history:
        same[(r.method, r.env, r.task, r.profile, _config(r.params))].append(r.wall_time_s)
        exact[(r.method, r.env, r.task, r.profile)].append(r.wall_time_s)
        if r.env in suite.envs() and r.profile in suite.envs().spec(r.env).profiles:
            units = _units(r.env, r.profile, r.task)
            if units > 0:
                rate[(r.method, r.task)].append(r.wall_time_s / units)
    out: dict[tuple[str, str, str], float | None] = {}
    for s in specs:
        key = (s.method, s.env, s.task)
        if key in out:
            continue
        if same[(*key, s.profile, _config(s.params))]:
            out[key] = statistics.median(same[(*key, s.profile, _config(s.params))])
        elif exact[(*key, s.profile)]:
            out[key] = statistics.median(exact[(*key, s.profile)])
        elif rate[(s.method, s.task)]:
            out[key] = statistics.median(rate[(s.method, s.task)]) * _units(s.env, s.profile, s.task)
        else:
            out[key] = None
    return out


def _duration(seconds: float) -> str:
    if seconds < 1:
        return "<1 s"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def describe(specs: list[RunSpec], history: Iterable[RunRecord], workers: int) -> list[str]:
    """Lines for stderr: the run count, each (method, env, task)'s runs and rough time per run,
    and the matrix's rough wall time at ``workers`` parallel runs where every group has one."""
    if not specs:
        return []
    per_run = estimate(specs, history)
    counts: dict[tuple[str, str, str], int] = defaultdict(int)
    for s in specs:
        counts[(s.method, s.env, s.task)] += 1
    lines = [f"{len(specs)} run(s) to do:"]
    for key, n in counts.items():
        seconds = per_run[key]
        if seconds is None:
            rough = "no earlier record to estimate from"
        else:
            rough = f"~{_duration(seconds)} a run".replace("~<", "<")
        lines.append(f"  {n} x {key[0]} {key[2]} on {key[1]} ({specs[0].profile}): {rough}")
    if all(v is not None for v in per_run.values()):
        total = sum(per_run[k] * n for k, n in counts.items())
        lines.append(f"  roughly {_duration(total / max(1, min(workers, len(specs))))} in all with "
                     f"{min(workers, len(specs))} worker(s)")
    return lines
