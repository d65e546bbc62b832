"""Perf history of the scripts in ``benchmarks/`` (asv-style), and ``bench perf``.

A script run with ``--record`` appends one JSON line to ``<history>/<script stem>.jsonl``
(default ``records/perf/``, committed): its headline figures with the git commit, the date, the
machine (CPU count, platform) and the arguments it ran with. ``bench perf [--history DIR]
[BENCHMARK ...]`` prints each benchmark's figures over its recorded points, oldest first, one
table per set of arguments (figures measured with other arguments do not compare), so a change
in a figure shows next to the commit that made it. Timings depend on the machine and its load:
compare points of one machine, and a step in a figure, not a small wiggle.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bench import paths

DEFAULT_HISTORY = paths.perf_history_dir()  # the checkout's records/perf, else ./records/perf
NOT_ARGS = ("record", "history", "json")  # where a script's output goes, not what it measured


def machine() -> dict[str, Any]:
    """The machine a figure was measured on."""
    return {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()}


def history_path(benchmark: str, history: str | Path = DEFAULT_HISTORY) -> Path:
    return Path(history) / f"{benchmark}.jsonl"


def make_entry(benchmark: str, figures: Mapping[str, float], args: Mapping[str, Any]) -> dict[str, Any]:
    """One history line: ``figures`` (name -> number; NaN is stored as null) of ``benchmark`` run
    with ``args`` (less ``NOT_ARGS``)."""
    from bench.provenance import git_commit

    return {"benchmark": benchmark, "commit": git_commit(),
            "date": datetime.now(UTC).isoformat(timespec="seconds"), "machine": machine(),
            "args": {k: v for k, v in args.items() if k not in NOT_ARGS},
            "figures": {k: None if math.isnan(float(v)) else float(v) for k, v in figures.items()}}


def append(benchmark: str, figures: Mapping[str, float], args: Mapping[str, Any] | argparse.Namespace,
           history: str | Path = DEFAULT_HISTORY) -> Path:
    """Append ``make_entry(...)`` to the benchmark's history file (created with its folder)."""
    args = vars(args) if isinstance(args, argparse.Namespace) else args
    path = history_path(benchmark, history)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(json.dumps(make_entry(benchmark, figures, args), sort_keys=False) + "\n")
    return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """A benchmark script's ``--record`` and ``--history``."""
    parser.add_argument("--record", action="store_true",
                        help="append the headline figures to the perf history (bench perf shows it)")
    parser.add_argument("--history", default=str(DEFAULT_HISTORY),
                        help="folder of the perf history files (default: records/perf)")


def load(benchmark: str, history: str | Path = DEFAULT_HISTORY) -> list[dict[str, Any]]:
    """The benchmark's recorded points, oldest first (by date; ties keep the file's order)."""
    path = history_path(benchmark, history)
    if not path.is_file():
        raise ValueError(f"no perf history for {benchmark!r} in {Path(history)}")
    entries = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return sorted(entries, key=lambda e: e["date"])


def benchmarks(history: str | Path = DEFAULT_HISTORY) -> list[str]:
    """The benchmarks with a history file in ``history``."""
    folder = Path(history)
    return sorted(p.stem for p in folder.glob("*.jsonl")) if folder.is_dir() else []


def _number(v: float | None) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.4g}"


def trend(entries: Sequence[Mapping[str, Any]], last: int | None = 8) -> str:
    """A table of the points' figures: a row per figure, a column per point (oldest first, the
    ``last`` newest), and the newest value over the oldest shown (``change``).

    All points should share their arguments (``configurations`` splits a history).
    """
    shown = list(entries)[-last:] if last else list(entries)
    if not shown:
        return "(no points)"
    names = list(dict.fromkeys(k for e in shown for k in e["figures"]))
    header = ["figure", *(e["commit"][:7] + ("-dirty" if e["commit"].endswith("-dirty") else "") for e in shown)]
    dates = ["", *(e["date"][:10] for e in shown)]
    rows = [header, dates]
    for name in names:
        values = [e["figures"].get(name) for e in shown]
        known = [v for v in values if v is not None]
        change = f"x{known[-1] / known[0]:.2f}" if len(known) > 1 and known[0] else ""
        rows.append([name, *(_number(v) for v in values), change])
    rows[0].append("change")
    rows[1].append("")
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in rows]
    return "\n".join(line.rstrip() for line in lines)


def configurations(entries: Sequence[Mapping[str, Any]]) -> list[tuple[dict[str, Any], list[Mapping[str, Any]]]]:
    """The points grouped by their arguments, in the order each set first appears."""
    groups: dict[str, tuple[dict[str, Any], list[Mapping[str, Any]]]] = {}
    for e in entries:
        key = json.dumps(e["args"], sort_keys=True)
        groups.setdefault(key, (dict(e["args"]), []))[1].append(e)
    return list(groups.values())


def _args_text(args: Mapping[str, Any]) -> str:
    return " ".join(f"{k}={json.dumps(v, separators=(',', ':'))}" for k, v in sorted(args.items())) or "(none)"


def cmd_perf(args: argparse.Namespace) -> int:
    if args.last < 0:
        raise ValueError("--last must be at least 0")
    names = args.benchmark or benchmarks(args.history)
    if not names:
        raise ValueError(f"no perf history in {args.history} (run a benchmark with --record)")
    blocks = []
    for name in names:
        entries = load(name, args.history)
        for config, points in configurations(entries):
            machines = sorted({f"{e['machine'].get('cpu_count')} cpus, {e['machine'].get('platform')}"
                               for e in points})
            shown = min(len(points), args.last) if args.last else len(points)
            blocks.append(f"{name}: {len(points)} point(s), {shown} shown; args {_args_text(config)}\n"
                          f"machines: {'; '.join(machines)}\n{trend(points, args.last)}")
    print("\n\n".join(blocks))
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``bench perf`` on the CLI's subparsers."""
    p = subparsers.add_parser("perf", help="the benchmarks' recorded figures over commits (records/perf)")
    p.add_argument("benchmark", nargs="*", help="benchmark script stems (default: every one with a history)")
    p.add_argument("--history", default=str(DEFAULT_HISTORY), help="folder of the history files")
    p.add_argument("--last", type=int, default=8, help="the newest N points per table (0: all)")
    p.set_defaults(func=cmd_perf)
    return p
