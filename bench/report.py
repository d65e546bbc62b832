"""``bench report``: a Markdown report of a results folder: the leaderboards as tables, SWMPO's
standing per env (``bench.standings``), the stage diagnostics of ``bench.stages``, the rows
whose fits stopped at their time budget (``time_budget``), with ``--fresh`` each modes row beside
its runs on seeds no choice used (``fresh_seeds``), the figures of ``bench.plots``, failed runs and provenance
(commits, package versions, profiles, seeds, wall time).

Everything is read from the records, nothing from the clock or the machine, so the same
records give the same bytes (``report.md``; the figures beside it).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from bench import leaderboard, plots, records, stages, standings, suite
from bench.records import RunRecord

REPORT_DIR = leaderboard.LEADERBOARD_DIR / "report"
REPORT_FILE = "report.md"
COLUMNS = {
    "modes": ["env", "method", "profile", "config", "preset", "settings", "reference", "n_seeds", "n_failed",
              "levenshtein_accuracy_iqm", "levenshtein_accuracy_ci_low", "levenshtein_accuracy_ci_high",
              "levenshtein_accuracy_mean", "levenshtein_accuracy_std", "segment_levenshtein_accuracy_mean",
              "accuracy_mean", "nmi_mean", "fit_time_s_mean"],
    "control": ["env", "method", "profile", "config", "preset", "settings", "n_seeds", "n_failed",
                "final_eval_return_iqm", "final_eval_return_ci_low", "final_eval_return_ci_high",
                "final_eval_return_mean", "auc_eval_return_iqm", "model_error_h1_mean", "model_error_h30_mean",
                "learn_time_s_mean"],
}
TITLES = {"modes": "Mode identification", "control": "Control"}
FIGURES = {
    "mode_accuracy": "Mode accuracy: IQM over seeds with a 95% stratified-bootstrap interval.",
    "mode_timeline": "Mode timelines: true modes of one test episode and each method's predictions "
                     "(matched to the true labels as scored; grey: a label left unmatched).",
    "reward_curves": "Reward curves: mean evaluation return over seeds, 95% stratified-bootstrap band.",
    "probability_of_improvement": "Probability of improvement: P(row > column) over seeds on the headline "
                                  "metric, averaged over the envs both ran.",
    "fsm": "SWMPO's FSM (the first seed's modes run per env).",
}


def _cell(value) -> str:
    if isinstance(value, float):
        return "" if pd.isna(value) else f"{value:.3f}"
    return str(value).replace("|", "\\|")


def markdown_table(frame: pd.DataFrame, columns: Sequence[str]) -> list[str]:
    columns = [c for c in columns if c in frame]
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    lines += ["| " + " | ".join(_cell(row[c]) for c in columns) + " |" for _, row in frame.iterrows()]
    return lines


def _seed_text(seeds: Sequence[int]) -> str:
    """[0, 1, 2, 5] -> "0-2, 5"."""
    seeds, parts, i = sorted(set(seeds)), [], 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ", ".join(parts)


def _hours(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.2f} h"
    return f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.1f} s"


def _counts(values) -> str:
    """"a (2), b (1)": each distinct value with how many records have it."""
    return ", ".join(f"{v} ({n})" for v, n in sorted(Counter(values).items()))


def _machine(record: RunRecord) -> str:
    machine = record.info.get("machine")
    if not machine:
        return "not recorded"
    return f"{machine.get('cpu', '?')} {machine.get('torch_cpu_capability', '')}".strip()


def provenance(recs: Sequence[RunRecord]) -> list[str]:
    lines = ["## Provenance", ""]
    status = Counter(r.status for r in recs)
    lines.append(f"- records: {len(recs)} ({', '.join(f'{n} {s}' for s, n in sorted(status.items()))})")
    lines.append("- profiles: " + _counts(r.profile for r in recs))
    lines.append("- suite versions: " + _counts(r.version for r in recs))
    lines.append("- machines (CPU, torch kernels; the same seed can give other floats on another CPU): "
                 + _counts(_machine(r) for r in recs))
    started = sorted(r.started_at for r in recs if r.started_at)
    if started:
        lines.append(f"- runs started between {started[0]} and {started[-1]}")
    lines.append(f"- wall time of all runs: {_hours(sum(r.wall_time_s for r in recs))}")
    lines += ["", "Commits (records per commit; `-dirty`: uncommitted changes to tracked files outside "
              "`records/`):", ""]
    lines += [f"- `{c}`: {n}" for c, n in sorted(Counter(r.git_commit for r in recs).items())]
    versions: dict[str, list[str]] = defaultdict(list)
    for r in recs:
        for name, version in r.packages.items():
            versions[name].append(version)
    lines += ["", "Package versions (records per version):", "", "| package | versions |", "|---|---|"]
    lines += [f"| {name} | {_counts(v)} |" for name, v in sorted(versions.items())]
    runs: dict[tuple, list[RunRecord]] = defaultdict(list)
    for r in recs:
        runs[(r.env, r.method, r.task, r.profile)].append(r)
    lines += ["", "Runs per env, method, task and profile:", "",
              "| env | method | task | profile | seeds | ok records | failed records | wall time |", "|---" * 8 + "|"]
    for (env, method, task, profile), rs in sorted(runs.items()):
        ok = sum(r.status == "ok" for r in rs)
        lines.append(f"| {env} | {method} | {task} | {profile} | {_seed_text([r.seed for r in rs])} | {ok} | "
                     f"{len(rs) - ok} | {_hours(sum(r.wall_time_s for r in rs))} |")
    return lines


def failures(recs: Sequence[RunRecord]) -> list[str]:
    """The runs whose last record failed (a failure later re-run ``ok`` is not listed)."""
    last = {r.run_id: r for r in recs}
    failed = sorted((r for r in last.values() if r.status != "ok"), key=lambda r: r.run_id)
    if not failed:
        return []
    lines = ["## Failed runs", "", "| run | error |", "|---|---|"]
    for r in failed:
        error = (r.error or "").splitlines()[0] if r.error else ""
        lines.append(f"| `{r.run_id}` | {_cell(error[:160])} |")
    return lines + [""]


def observational_caveat(envs: set[str]) -> list[str]:
    """A note under the modes table for each env on it whose modes are observational
    (``EnvSpec.observational_modes``), and whether the ``paper-envs`` rows include it."""
    registry = suite.envs()
    lines = []
    for spec in (registry.spec(e) for e in sorted(envs) if e in registry):
        if not spec.observational_modes:
            continue
        env = spec.id
        where = f" It is one of the paper's envs, so the `{leaderboard.AGGREGATE_ENV}` rows include it, as the " \
                "paper's comparison did." if spec.paper else ""
        lines += [f"Caveat: `{env}`'s modes are observational (the terrain shows in the observation; it is not "
                  "distinct in the dynamics), so mode identification from the dynamics (every unsupervised method "
                  f"here) is not expected to recover them; the supervised ceiling reads the observation.{where}", ""]
    return lines


def stage_diagnostics(recs: Sequence[RunRecord]) -> list[str]:
    """The stage table (``bench.stages``) under the modes board, where any run stored stages."""
    table = stages.table(recs)
    if not len(table):
        return []
    return ["### Stage diagnostics", "",
            "Matched framewise accuracy of each stage's labels of the training transitions (true labels read "
            "after the fit only), then the test's; `error_share_0-9`: the share of test errors within 10 steps "
            "of a true switch; `error_rate_200+`: the error rate 200 or more steps from one (blank: runs that "
            "predate the measure). Means over the seeds that stored them (`n_seeds`).", "",
            *markdown_table(table, list(table.columns)), ""]


def time_budget_table(recs: Sequence[RunRecord]) -> pd.DataFrame:
    """One row per board row of time-bounded fits (``max_fit_seconds`` set) where at least one seed
    stopped at the budget (``info["stopped_early"]``): how many, the iterations asked and run (the
    most of any restart, min-max over seeds), the restarts asked and run, and the machines' speed
    probes where recorded; a seed's last ok record counts, labelled as on the board."""
    labels, rows = leaderboard.last_ok_runs(recs, lambda r: r.params.get("max_fit_seconds") is not None)
    out = []
    for key, rs in rows.items():
        stopped = [r for r in rs if r.info.get("stopped_early")]
        if not stopped:
            continue
        ran = [max(r.info.get("iterations") or [0]) for r in rs]
        restarts = [len(r.info.get("iterations") or []) for r in rs]
        probes = [r.info.get("machine", {}).get("speed_probe_ms") for r in rs]
        probes = [p for p in probes if p is not None]
        asked = [r.params.get("num_iters", r.params.get("num_em_iters")) for r in rs]
        out.append({"env": key[0], "method": key[1], "settings": labels[key], "preset": key[5], "n_seeds": len(rs),
                    "stopped_early": len(stopped), "max_fit_seconds": _counts(r.params["max_fit_seconds"] for r in rs),
                    "iterations_asked": _counts(asked), "iterations_run": f"{min(ran)}-{max(ran)}",
                    "restarts_asked": _counts(r.params.get("n_restarts") for r in rs),
                    "restarts_run": f"{min(restarts)}-{max(restarts)}",
                    "speed_probe_ms": f"{min(probes):.1f}-{max(probes):.1f}" if probes else ""})
    columns = ["env", "method", "settings", "preset", "n_seeds", "stopped_early", "max_fit_seconds",
               "iterations_asked", "iterations_run", "restarts_asked", "restarts_run", "speed_probe_ms"]
    return pd.DataFrame(out, columns=columns).sort_values(["env", "method", "settings"]).reset_index(drop=True)


def time_budget(recs: Sequence[RunRecord]) -> list[str]:
    """``time_budget_table`` under the modes board, where any row has one."""
    table = time_budget_table(recs)
    if not len(table):
        return []
    return ["### Fits stopped by their time budget", "",
            "Rows whose fits stop at a wall-clock budget (`max_fit_seconds`: slds, arhmm, and rslds before it was "
            "bounded by iterations) and where some seed "
            "stopped there: that row's score is what the budget bought on the machine it ran on, so on a slower "
            "or busier machine the same seed runs fewer iterations and can score otherwise "
            "(`methods/NOTES-ssm.md`). `iterations_run`: the most of any restart, min-max over seeds (a budget "
            "spent before the last restart skips the rest: `restarts_run`); "
            "`speed_probe_ms`: the machines' speed (`bench/provenance.py`; blank: runs that predate it). "
            "Time-bounded rows not listed finished every iteration they asked for.", "",
            *markdown_table(table, list(table.columns)), ""]


def fresh_seeds(table: pd.DataFrame, fresh_dir: str | Path, fresh: pd.DataFrame | None = None) -> list[str]:
    """The modes rows that also ran on seeds no choice used (``fresh_dir``, e.g. ``records/untouched``;
    ``fresh``: its modes board, where computed already), each row's headline beside the fresh seeds'
    and the difference of the means; rows are the same configuration (config id and preset),
    whatever their settings label."""
    fresh = leaderboard.table("modes", fresh_dir) if fresh is None else fresh
    metric = leaderboard.BOARDS["modes"].interval_metrics[0]
    stats = ["n_seeds", f"{metric}_mean", f"{metric}_iqm", f"{metric}_ci_low", f"{metric}_ci_high"]
    keys = leaderboard.CONFIGURATION_KEYS
    pick = [*keys, *stats]
    both = table[[*pick, "settings"]].merge(fresh[pick], on=keys, suffixes=("", "_fresh"))
    both = both[both["env"] != leaderboard.AGGREGATE_ENV]
    if not len(both):
        return []
    both["difference"] = both[f"{metric}_mean_fresh"] - both[f"{metric}_mean"]
    columns = ["env", "method", "preset", "settings", *stats, *(f"{c}_fresh" for c in stats), "difference"]
    return [f"### Seeds no choice used (`{records.records_path(fresh_dir)}`)", "",
            f"Each modes row that also ran on seeds no choice used (every choice was made on dev seeds 1000+): "
            f"`{metric}` on the board's seeds beside the fresh seeds' (`_fresh`); `difference`: fresh mean less "
            "the board's.", "", *markdown_table(both.reset_index(drop=True), columns), ""]


def standing(table: pd.DataFrame, fresh: pd.DataFrame | None = None) -> list[str]:
    """``bench.standings``' table under the modes board, where SWMPO has a row."""
    rows = standings.table(table, fresh)
    if not len(rows):
        return []
    fresh_text = (" `_fresh`: the same rows on the seeds no choice used (below); blank where a row did not run "
                  "there.") if fresh is not None else ""
    return ["### SWMPO against the best baseline and the ceiling", "",
            f"Per env, the best current SWMPO configuration (the default or a preset) by the mean "
            f"`{standings.METRIC}` on the board's seeds, the best baseline's (the other methods' defaults and "
            "presets), and the best `ceiling` reference's; `gap_to_ceiling`: the ceiling's mean less SWMPO's; "
            "`intervals`: `above` / `below` where SWMPO's 95% interval does not overlap the baseline's. Picking "
            f"the best row is a choice made with this table in view.{fresh_text}", "",
            *markdown_table(rows, list(rows.columns)), ""]


def render(results_dir: str | Path, out_dir: str | Path, recs: Sequence[RunRecord],
           fresh_dir: str | Path | None = None, fresh_recs: Sequence[RunRecord] | None = None) -> str:
    """The report's Markdown; writes the figures into ``out_dir`` on the way. ``recs``: the
    records of ``results_dir``; ``fresh_dir``: a results folder of seeds no choice used, compared
    row by row (``fresh_seeds``; ``fresh_recs``: its records, where read already)."""
    out_dir = Path(out_dir)
    lines = ["# ModeBench report", "", f"Records: `{records.records_path(results_dir)}`. Tables: "
             "`bench leaderboard`'s rows (columns documented in `leaderboards/README.md`).", ""]
    for task in leaderboard.BOARDS:
        table = leaderboard.table(task, results_dir, recs)
        if len(table):
            lines += [f"## {TITLES[task]}", "", *markdown_table(table, COLUMNS[task]), ""]
            if task == "modes":
                fresh = leaderboard.table("modes", fresh_dir, fresh_recs) if fresh_dir is not None else None
                lines += observational_caveat(set(table["env"]))
                lines += standing(table, fresh)
                lines += stage_diagnostics(recs)
                lines += time_budget(recs)
                if fresh_dir is not None:
                    lines += fresh_seeds(table, fresh_dir, fresh)
    figures = plots.all_figures(recs, out_dir)
    if any(figures.values()):
        lines += ["## Figures", ""]
    for kind, paths in figures.items():
        if paths:
            lines += [FIGURES[kind], ""]
            lines += [f"![{p.stem}]({p.relative_to(out_dir).as_posix()})" for p in paths]
            lines.append("")
    lines += failures(recs)
    lines += provenance(recs)
    return "\n".join(lines) + "\n"


def write(results_dir: str | Path, out_dir: str | Path = REPORT_DIR, fresh_dir: str | Path | None = None) -> Path:
    """Write ``<out_dir>/report.md`` and its figures (atomically, the Markdown last); a folder
    without records, ``fresh_dir`` included, is a ValueError before anything is written."""
    recs = records.load(results_dir)
    if not recs:
        raise ValueError(f"no records in {records.records_path(results_dir)}; nothing to report")
    fresh_recs = records.load(fresh_dir) if fresh_dir is not None else None
    if fresh_dir is not None and not fresh_recs:
        raise ValueError(f"--fresh: no records in {records.records_path(fresh_dir)}")
    out = Path(out_dir) / REPORT_FILE
    out.parent.mkdir(parents=True, exist_ok=True)
    text = render(results_dir, out_dir, recs, fresh_dir, fresh_recs)
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(out)
    return out
