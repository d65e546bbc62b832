"""``bench``: list, collect, diagnose, run, tune, merge, leaderboard, report, show, perf.

Bad input prints one line on stderr and exits 2, before anything is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from bench import paths, suite
from bench.data import collect
from bench.hparams import HParamError, parse_overrides
from bench.registry import UnknownIdError
from bench.specs import CAPABILITIES, check_profile, check_seeds
from bench.tune import CONFIRM_SEEDS

DEFAULT_RESULTS = str(paths.results_dir())  # $MODEBENCH_RESULTS or ./results
HEADLINE = {"modes": "levenshtein_accuracy", "control": "final_eval_return"}  # printed per finished run


class UsageError(Exception):
    """Bad command-line input: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage block
        raise UsageError(message)


def _progress(iterable, **kwargs):
    from tqdm import tqdm

    return tqdm(iterable, file=sys.stderr, dynamic_ncols=True, **kwargs)


def cmd_list(args: argparse.Namespace) -> int:
    registry = suite.envs() if args.what == "envs" else suite.methods()
    if args.what == "envs":
        rows = [{"id": s.id, "gym_id": s.gym_id, "modes": list(s.mode_names),
                 "offline_variants": list(s.offline_variants), "active_variant": s.active_variant[0],
                 "description": s.description} for s in registry]
    else:
        rows = [{"id": s.id, "capabilities": list(s.capabilities), "sees_labels": s.sees_labels,
                 "extra": s.extra, "description": s.description} for s in registry]
    for row in rows:  # "modebench", or the distribution of the plugin that registered it
        row["origin"] = registry.origin_of(row["id"])
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        detail = ", ".join(row["modes"]) if args.what == "envs" else ", ".join(row["capabilities"])
        print(f"{row['id']:<20} {detail:<32} {row['origin']:<16} {row['description']}")
    return 0


def seed_spec(text: str) -> list[int]:
    """``--seed`` value: one seed, or ``A-B`` for A..B inclusive (``--seed 100-109``)."""
    first, sep, last = text.partition("-")
    if sep and first.isdigit() and last.isdigit():
        if int(last) < int(first):
            raise argparse.ArgumentTypeError(f"empty seed range {text!r}: write it low-high")
        return list(range(int(first), int(last) + 1))
    try:
        return [int(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid seed {text!r}: an integer or a range low-high") from None


def _seeds(args: argparse.Namespace) -> list[int] | None:
    """The explicit seeds, or None for each env's profile seed count (checked where they are used:
    ``harness.make_specs`` for a run, ``cmd_collect`` here)."""
    if args.seed is not None:
        seeds = list(args.seed)
    elif args.seeds is not None:
        if args.seeds < 1:
            raise UsageError("--seeds must be at least 1")
        seeds = list(range(args.seeds))
    else:
        return None
    return seeds


def cmd_collect(args: argparse.Namespace) -> int:
    from bench import protocol
    from bench.data import mode_shares

    check_profile(args.profile)
    specs = [suite.envs().spec(e) for e in args.env]
    seeds = _seeds(args) or [0]
    check_seeds(seeds)
    for spec in specs:
        for seed in seeds:
            groups = protocol.data_requests(spec.id, protocol.protocol_params(spec.id, args.profile, seed))
            requests = [r for rs in groups.values() for r in rs]
            loaded = {r: collect(r) for r in _progress(requests, desc=f"collect {spec.id} seed {seed}",
                                                       unit="dataset")}
            offline = [ep for r in groups["offline"] for ep in loaded[r]]
            rows = [(f"{r.variant} seed {r.seed}", loaded[r]) for r in requests] + [("offline (pooled)", offline)]
            for label, episodes in rows:
                shares = mode_shares(episodes, spec.n_modes)
                text = ", ".join(f"{n} {s:.1%}" for n, s in zip(spec.mode_names, shares))
                steps = sum(len(e) for e in episodes)
                print(f"{spec.id:<18} {label:<24} {len(episodes):>4} episodes {steps:>7} steps  {text}")
    return 0


def check_execution(args: argparse.Namespace) -> Path:
    """``--executor``, ``--workers``, ``--block-size`` and ``--results`` of ``run`` and ``tune``
    (``api.check_run_options``); the results folder."""
    from bench import api

    return api.check_run_options(args.executor, args.workers, getattr(args, "block_size", None), args.results)


def results_dir(path: str, option: str = "--results") -> Path:
    from bench import api

    return api.results_folder(path, option)


def _best_preset_hints(specs: list, presets_given: list[str]) -> list[str]:
    """One line per (method, env) run without a preset whose env names a best preset."""
    from bench.hparams import best_preset

    if presets_given:
        return []
    lines, seen = [], set()
    for spec in specs:
        best = best_preset(spec.method, spec.env)
        if best and not spec.preset and (spec.method, spec.env) not in seen:
            seen.add((spec.method, spec.env))
            lines.append(f"note: {spec.method} on {spec.env} runs its default configuration; the best known is "
                         f"preset {best!r} (--preset best or --preset {best})")
    return lines


def cmd_run(args: argparse.Namespace) -> int:
    """``bench.api.plan`` and ``run_plan``, with the skip count, hints and cost estimate printed
    before and one line per finished run."""
    from bench import api, estimate, records
    from bench.executors import default_workers
    from bench.harness import pending

    results = check_execution(args)
    overrides = parse_overrides(args.set or [])
    specs = api.plan(args.method, args.env, _seeds(args), args.profile, args.task, overrides, args.preset)
    todo, _ = pending(specs, results)
    skipped = len(specs) - len(todo)
    if skipped:
        print(f"skipping {skipped} run(s) already recorded ok in {records.records_path(results)}", file=sys.stderr)
    for line in _best_preset_hints(specs, args.preset or []):
        print(line, file=sys.stderr)
    for line in estimate.describe(todo, estimate.earlier_records(results), args.workers or default_workers()):
        print(line, file=sys.stderr)
    if args.dry_run:
        return 0
    failed = 0

    def report(record: records.RunRecord) -> None:
        nonlocal failed
        failed += record.status != "ok"
        key = HEADLINE[record.task]
        score = record.metrics.get(key)
        detail = f"{key}={score:.4f}" if score is not None else record.error
        print(f"{record.status:<6} {record.run_id:<52} {record.wall_time_s:7.1f}s  {detail}", flush=True)

    api.run_plan(specs, results, args.executor, args.workers, args.block_size, _progress, on_record=report)
    print(f"{len(todo)} run(s) done, {failed} failed; records in {records.records_path(results)}")
    return 1 if failed else 0


def cmd_tune(args: argparse.Namespace) -> int:
    from bench import tune

    check_profile(args.profile)
    if args.dev_seeds is not None and args.dev_seeds < tune.MIN_DEV_SEEDS:
        raise UsageError(f"--dev-seeds must be at least {tune.MIN_DEV_SEEDS}")
    seeds = tuple(args.seed) if args.seed else \
        tuple(range(tune.DEV_SEED_START, tune.DEV_SEED_START + (args.dev_seeds or len(tune.DEV_SEEDS))))
    tune.check_dev_seeds(seeds)
    tune.check_confirm(args.confirm, seeds, tuple(args.confirm_seed))  # before the first trial of any study
    check_execution(args)
    for env in args.env:  # validate everything before the first trial
        suite.envs().spec(env)
    for method in args.method:
        suite.methods().spec(method)
        for env in args.env:
            tune.search_space(method, env)
    if not args.any_speed:
        for env in args.env:
            for method in args.method:
                tune.precheck_speed(method, env, args.profile, args.studies)
    results = [tune.tune(method, env, args.trials, args.profile, seeds, args.results, args.studies,
                         progress=lambda line: print(line, flush=True), executor=args.executor,
                         workers=args.workers, confirm=args.confirm, confirm_seeds=tuple(args.confirm_seed),
                         allow_other_speed=args.any_speed)
               for env in args.env for method in args.method]
    # Written once every study has run: a YAML edited mid-call would make the later trials' records dirty.
    for result in results:
        where = "not written (--no-write)" if args.no_write else f"written to {tune.write_best(result)}"
        kept = f"; confirmed: kept {result.kept()}" if result.confirm_seeds else ""
        print(f"{result.method} {result.env}: best {tune.OBJECTIVE} {result.best_value:.4f} over "
              f"{result.n_trials} trials{kept} {json.dumps(result.best_params)}; {where}")
    return 0


def cmd_diagnose(args: argparse.Namespace) -> int:
    from bench import diagnostics, protocol
    from bench.hparams import env_dynamics_dims

    check_profile(args.profile)
    specs = [suite.envs().spec(e) for e in args.env]
    for spec in specs:
        groups = protocol.load(spec.id, protocol.protocol_params(spec.id, args.profile, args.seed))
        offline, active = protocol.pooled(groups["offline"]), protocol.pooled(groups["test"])
        ident = diagnostics.identifiability(offline, active)
        dims = env_dynamics_dims(spec.id)
        print(f"{spec.id}: identifiability {ident['accuracy']:.3f} (forest {ident['forest']:.3f}, "
              f"qda {ident['qda']:.3f}; majority share {ident['majority_share']:.3f}; "
              f"{sum(len(e) for e in offline)} offline, {sum(len(e) for e in active)} active transitions)")
        obs_only = diagnostics.observation_identifiability(offline, active)
        kind = ("observational: the observation shows the mode, the dynamics need not differ"
                if spec.observational_modes else "dynamic: each mode should have its own forward model")
        print(f"  from o alone (forest): {obs_only:.3f}; modes declared {kind}")
        for m, row in diagnostics.distinctness(offline, active, dims).items():
            others = ", ".join(f"{spec.mode_names[k]} {v:.3f}" for k, v in row.items() if k != m)
            print(f"  {spec.mode_names[m]:<10} own model {row[m]:.3f}; others: {others}")
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    from bench import records

    into = records.records_path(results_dir(args.into, "--into")).resolve()
    for source in args.source:
        path = records.records_path(source)
        if not path.is_file():
            raise UsageError(f"no records file {path}")
        if path.resolve() == into:
            raise UsageError(f"{source} is the destination itself")
    summary = records.merge(args.source, args.into)
    print(f"added {summary.added} records to {into}; skipped {summary.already_ok} of runs it holds ok "
          f"and {summary.duplicate} it holds already")
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from bench.leaderboard import BOARDS, write

    results_dir(args.results)
    shown = {"modes": ["env", "method", "profile", "reference", "n_seeds", "n_failed", "levenshtein_accuracy_mean",
                       "levenshtein_accuracy_std", "accuracy_mean", "fit_time_s_mean"],
             "control": ["env", "method", "profile", "n_seeds", "final_eval_return_iqm", "final_eval_return_mean",
                         "final_eval_return_ci_low", "final_eval_return_ci_high", "auc_eval_return_iqm"]}
    written = 0
    for task in BOARDS:
        out, table = write(task, args.results, args.out) if args.out else write(task, args.results)
        if len(table):
            print(table[[c for c in shown[task] if c in table]].to_string(
                index=False, float_format=lambda v: f"{v:.3f}"))
            print(f"wrote {out} ({len(table)} rows)")
            written += 1
    if not written:
        raise UsageError(f"no complete ok record in {Path(args.results) / 'records.jsonl'}; nothing written")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from bench import report

    results_dir(args.results)
    if args.fresh is not None:
        results_dir(args.fresh, "--fresh")
    out = report.write(args.results, args.out or report.REPORT_DIR, args.fresh)
    print(f"wrote {out}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from bench import records
    from bench.hparams import method_class

    record = records.find(results_dir(args.results), args.run_id)
    if record is None:
        raise UsageError(f"no run {args.run_id!r} in {records.records_path(args.results)}")
    if args.dot or args.png:
        if "fsm" not in record.info:
            raise UsageError(f"run {record.run_id} has no FSM in its record (SWMPO runs have one)")
        if args.dot:
            from methods.swmpo.render import to_dot  # the FSM JSON is SWMPO's format

            print(to_dot(record.info["fsm"]))
        if args.png:
            from bench.plots import fsm_png

            print(f"wrote {fsm_png(record.info['fsm'], args.png)}", file=sys.stderr if args.dot else sys.stdout)
        return 0
    summary: dict[str, Any] = {k: getattr(record, k) for k in
                               ("run_id", "method", "env", "task", "seed", "profile", "status", "error",
                                "metrics", "params", "preset", "settings", "wall_time_s", "started_at",
                                "git_commit")}
    # The harness's diagnoses of a modes run (labels used after the fit only).
    summary |= {k: record.info[k] for k in ("stage_accuracy", "test_errors_by_switch_distance") if k in record.info}
    print(json.dumps(summary, indent=2, sort_keys=False))
    if record.method in suite.methods():
        describe = getattr(method_class(record.method), "describe_run", None)
        if describe is not None and record.info:
            print(describe(record.info))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bench", description="ModeBench: world models of mode-switching environments")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("list", help="list registered envs or methods")
    p.add_argument("what", choices=["envs", "methods"])
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_list)

    def seeds(p: argparse.ArgumentParser) -> None:
        group = p.add_mutually_exclusive_group()
        group.add_argument("--seeds", type=int, help="run seeds 0..N-1 (default: the profile's count)")
        group.add_argument("--seed", type=seed_spec, action="extend",
                           help="an explicit seed, or a range low-high such as 100-109 (repeatable)")

    p = sub.add_parser("collect", help="collect and cache an env's datasets")
    p.add_argument("--env", action="append", required=True)
    p.add_argument("--profile", default="quick")
    seeds(p)
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("diagnose", help="identifiability and distinctness of an env's modes")
    p.add_argument("--env", action="append", required=True)
    p.add_argument("--profile", default="quick")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_diagnose)

    p = sub.add_parser("run", help="run a method x env x seed matrix")
    p.add_argument("--method", action="append", required=True)
    p.add_argument("--env", action="append", required=True)
    p.add_argument("--profile", default="quick")
    seeds(p)
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a hyperparameter (METHOD.KEY=VALUE targets one method)")
    p.add_argument("--preset", action="append", metavar="NAME",
                   help="a named configuration from the method's YAML; 'best': each env's best known "
                        "(METHOD.NAME targets one method; --set still wins)")
    p.add_argument("--task", action="append", choices=list(CAPABILITIES),
                   help="run only this task (repeatable; default: every task each method has)")
    p.add_argument("--workers", type=int, help="parallel runs (default: the machine's cores)")
    p.add_argument("--block-size", type=int, metavar="K",
                   help="control seeds that train together in one process (methods with sac_trainer=stacked; "
                        "default: the seeds spread over the workers, at most 10 a block); no effect on results")
    p.add_argument("--executor", default="local", help="local (default) or ray")
    p.add_argument("--results", default=DEFAULT_RESULTS)
    p.add_argument("--dry-run", action="store_true", help="print the runs and their rough cost, run nothing")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("tune", help="Optuna search of a method's search_space on development seeds (1000+)")
    p.add_argument("--method", action="append", required=True, help="repeatable: every method gets the same budget")
    p.add_argument("--env", action="append", required=True)
    p.add_argument("--trials", type=int, required=True, help="finished trials per study (a larger N resumes it)")
    p.add_argument("--profile", default="quick")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--dev-seeds", type=int, help="use seeds 1000..1000+N-1 (default 2)")
    group.add_argument("--seed", type=seed_spec, action="extend",
                       help="an explicit development seed >= 1000, or a range such as 1000-1004 (repeatable)")
    p.add_argument("--results", default="results/tune", help="records of the trials' runs")
    p.add_argument("--studies", default="studies", help="folder of the Optuna journal files")
    p.add_argument("--no-write", action="store_true", help="report the best values without editing the YAML")
    p.add_argument("--workers", type=int, default=1, help="a trial's seeds run this many at once (default 1)")
    p.add_argument("--executor", default="local", help="local (default) or ray")
    p.add_argument("--confirm", type=int, default=0, metavar="K",
                   help="re-score the K best trials and trial 0 on further dev seeds; keep the best mean over all")
    p.add_argument("--confirm-seed", type=seed_spec, action="extend", default=[],
                   help=f"a confirmation seed >= 1000 or a range (repeatable; default the {CONFIRM_SEEDS} dev "
                   "seeds above the study's)")
    p.add_argument("--any-speed", action="store_true",
                   help="resume a study of time-bounded fits on a machine of another speed (bench/tune.py)")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("merge", help="add other results folders' records (machines, clones, shards) to one")
    p.add_argument("source", nargs="+", help="results folders to read (each holds a records.jsonl)")
    p.add_argument("--into", default=DEFAULT_RESULTS, help="results folder to append to (created if absent)")
    p.set_defaults(func=cmd_merge)

    p = sub.add_parser("leaderboard", help="write leaderboards/mode_id.csv and rl.csv from the records")
    p.add_argument("--results", default=DEFAULT_RESULTS)
    p.add_argument("--out", help="output folder (default: the suite's leaderboards/)")
    p.set_defaults(func=cmd_leaderboard)

    p = sub.add_parser("report", help="write a Markdown report (tables, figures, provenance) of the records")
    p.add_argument("--results", default=DEFAULT_RESULTS)
    p.add_argument("--out", help="output folder (default: leaderboards/report/)")
    p.add_argument("--fresh", help="a results folder of seeds no choice used (records/untouched), compared row by row")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("show", help="print one run's record (and a SWMPO run's FSM)")
    p.add_argument("run_id")
    p.add_argument("--results", default=DEFAULT_RESULTS)
    p.add_argument("--dot", action="store_true", help="print only the run's FSM, as Graphviz DOT")
    p.add_argument("--png", metavar="FILE", help="render the run's FSM to FILE (Graphviz dot, else matplotlib)")
    p.set_defaults(func=cmd_show)

    from bench import perf

    perf.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (UsageError, UnknownIdError, HParamError, ValueError, RuntimeError) as exc:
        print(f"bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bench: interrupted; finished runs are recorded, re-run to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
