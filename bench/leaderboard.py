"""Records -> leaderboard tables (pandas), one CSV per task.

Rows never mix profiles or configurations; only ``ok`` runs count. ``config`` hashes a run's
hyperparameters (``hparams.canonical``: one recorded before a hyperparameter was added and one
recorded with it at the value that reproduces the earlier runs are one configuration) and
``settings`` is the label stored in the records (what differed from the defaults when the run was
made: ``settings_labels``; of two configurations that both ran as ``default``, the one the YAML
resolves to now keeps it); ``preset`` the preset a run
was made with, or for a run made with ``--set`` before the preset was named, the preset whose
hyperparameters it ran (``row_preset``).
"""

from __future__ import annotations

import hashlib
import json
import sys
import types
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from bench import hparams, paths, records, stats, suite
from bench.metrics import METRIC_KEYS

LEADERBOARD_DIR = paths.leaderboard_dir()  # the checkout's leaderboards/, else ./leaderboards
GROUP = ["env", "method", "profile", "config", "settings", "preset"]
AGGREGATE_ENV = "paper-envs"  # the aggregate rows' env column
CONFIGURATION_KEYS = ["env", "method", "profile", "config", "preset"]  # one configuration, whatever its label


@dataclass(frozen=True)
class Board:
    """One task's leaderboard: its file, the metrics it summarises (mean, std), those that also
    get an IQM with a 95% stratified-bootstrap interval, and the metric rows are sorted by."""

    filename: str
    metrics: tuple[str, ...]
    interval_metrics: tuple[str, ...]
    sort_by: str


BOARDS = {
    "modes": Board("mode_id.csv", (*METRIC_KEYS, "fit_time_s"), ("levenshtein_accuracy",),
                   "levenshtein_accuracy_mean"),
    "control": Board("rl.csv", ("final_eval_return", "auc_eval_return", "model_error_h1", "model_error_h10",
                                "model_error_h30", "learn_time_s"), ("final_eval_return", "auc_eval_return"),
                     "final_eval_return_mean"),
}


def config_hash(params: dict) -> str:
    """Short id of a hyperparameter set, so rows never mix configurations either."""
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:8]


def config_id(record: records.RunRecord) -> str:
    """A run's ``config``: the id of its hyperparameters less the added ones it ran at their
    earlier value (``hparams.canonical``), so such runs share a row with the runs before them."""
    return config_hash(hparams.canonical(record.method, record.params))


def _reference(method: str) -> str:
    """The method's ``MethodSpec.reference`` (``""`` for a method under evaluation or one no
    longer registered)."""
    registry = suite.methods()
    return registry.spec(method).reference if method in registry else ""


def _summarise(frame: pd.DataFrame, keys: list[str], board: Board) -> pd.DataFrame:
    """n_seeds, mean/std of each metric and IQM [95% interval] per group of ``keys``."""
    grouped = frame.groupby(keys, sort=True)
    out = grouped.size().rename("n_seeds").to_frame()
    for key in board.metrics:
        if key in frame:
            # A metric some of the group's runs lack (recorded before it existed) is left blank
            # rather than averaged over the runs that have it.
            complete = grouped[key].count() == out["n_seeds"]
            out[f"{key}_mean"] = grouped[key].mean().where(complete)
            # one seed: std 0
            out[f"{key}_std"] = grouped[key].std(ddof=1).fillna(0.0).where(complete)
    for key in board.interval_metrics:
        ci = grouped[key].apply(lambda v: stats.stratified_bootstrap_ci(v.to_numpy(), reps=1000))
        out[f"{key}_iqm"] = ci.map(lambda t: t[0])
        out[f"{key}_ci_low"] = ci.map(lambda t: t[1])
        out[f"{key}_ci_high"] = ci.map(lambda t: t[2])
    return out.reset_index()


def _configuration_key(record: records.RunRecord, params: dict) -> str:
    """The cache key of a run's preset name: what it is computed from."""
    return json.dumps([record.method, record.env, record.task, record.profile, params], sort_keys=True)


def row_key(record: records.RunRecord, named: dict[str, str] | None) -> tuple:
    """A board row's identity less its label, what ``settings_labels`` keys by: (env, method,
    profile, task, config, preset)."""
    return record.env, record.method, record.profile, record.task, config_id(record), row_preset(record, named)


def settings_labels(recs: Sequence[records.RunRecord],
                    named: dict[str, str] | None = None) -> dict[tuple, str]:
    """Each row's ``settings`` label, from the records: the label stored in the row's newest
    record (what differed from the defaults when it ran; ``?`` where none was stored). A tuning
    moves the defaults, so two configurations can both have run as ``default``: the one the method
    resolves to now (``_current_config``: a confirmation can put back an older one) keeps the
    label, else the newest, and each other one reads ``<label>@<commit>`` (the commit of its
    newest record; its config id where two share that commit); a row whose every run failed counts
    as older than any that has an ok run. Keys are ``row_key``s; ``named``: ``row_preset``'s cache."""
    newest: dict[tuple, records.RunRecord] = {}
    for r in recs:
        key = row_key(r, named)
        rank = (r.status == "ok", r.started_at)
        if key not in newest or rank >= (newest[key].status == "ok", newest[key].started_at):
            newest[key] = r
    out = {key: r.settings or "?" for key, r in newest.items()}
    sharing: dict[tuple, list[tuple]] = defaultdict(list)
    for key, label in out.items():
        sharing[(*key[:4], key[5], label)].append(key)
    for keys in sharing.values():
        if len(keys) == 1:
            continue
        current = _current_config(newest[keys[0]], keys[0][5])
        older = sorted(keys, key=lambda k, c=current: (k[4] == c, newest[k].status == "ok",
                                                        newest[k].started_at, k[4]))[:-1]
        commits = [newest[k].git_commit[:7] for k in older]
        for key, commit in zip(older, commits, strict=True):
            tag = commit if commit and commits.count(commit) == 1 else key[4]
            out[key] = f"{out[key]}@{tag}"
    return out


def last_ok_runs(recs: Sequence[records.RunRecord], keep: Callable[[records.RunRecord], bool]
                 ) -> tuple[dict[tuple, str], dict[tuple, list[records.RunRecord]]]:
    """The modes rows' ``settings`` labels (over every modes record, as the board labels them) and,
    per row (``row_key``), the last ok record of each seed among those ``keep`` accepts: what the
    report's per-row sections (stage diagnostics, time budgets) summarise."""
    modes = [r for r in recs if r.task == "modes"]
    named: dict[str, str] = {}
    labels = settings_labels(modes, named)
    last = {(row_key(r, named), r.seed): r for r in modes if r.status == "ok" and keep(r)}
    rows: dict[tuple, list[records.RunRecord]] = defaultdict(list)
    for (key, _), r in last.items():
        rows[key].append(r)
    return labels, dict(rows)


def _current_config(record: records.RunRecord, preset: str) -> str:
    """The config id a run of ``record``'s method, env, task and profile with ``preset`` resolves
    to now (the YAML as committed), or ``""`` for a method, env or preset no longer there."""
    if record.method not in suite.methods() or record.env not in suite.envs():
        return ""
    try:
        params = hparams.run_params(record.method, record.env, task=record.task, preset=preset,
                                    profile=record.profile)
    except ValueError:
        return ""
    return config_hash(hparams.as_recorded(params))  # run_params is canonical already


def row_preset(record: records.RunRecord, cache: dict[str, str] | None = None) -> str:
    """The preset a run's row is named by: the one it was run with, else the method's current
    preset whose hyperparameters it ran (a run made with ``--set`` before the preset had a name),
    else ``""``."""
    if record.preset:
        return record.preset
    params = hparams.canonical(record.method, record.params)
    key = _configuration_key(record, params)
    if cache is not None and key in cache:
        return cache[key]
    name = ""
    if record.method in suite.methods():
        recorded = hparams.as_recorded(params)
        for candidate in sorted(hparams.presets(record.method)):
            try:
                resolved = hparams.run_params(record.method, record.env, task=record.task, preset=candidate,
                                              profile=record.profile)
            except ValueError:  # the preset does not apply to this env
                continue
            if hparams.as_recorded(resolved) == recorded:
                name = candidate
                break
    if cache is not None:
        cache[key] = name
    return name


def aggregate(frame: pd.DataFrame, board: Board) -> pd.DataFrame:
    """One row per method and profile over the paper's envs (``EnvSpec.paper``), from each env's
    default-settings runs, on the seeds every one of those envs has: metric means over all
    (seed, env) cells and the IQM of the headline with a stratified bootstrap interval (runs
    resampled within each env, as Agarwal et al. 2021)."""
    paper = [e.id for e in suite.envs().list() if e.paper]
    default = frame[(frame["settings"] == "default") & frame["env"].isin(paper)]
    rows = []
    for (method, profile), runs in default.groupby(["method", "profile"], sort=True):
        if set(runs["env"]) != set(paper) or runs.groupby("env")["config"].nunique().max() > 1:
            continue
        seeds = set.intersection(*(set(g["seed"]) for _, g in runs.groupby("env")))
        if not seeds:
            continue
        cells = runs[runs["seed"].isin(seeds)]
        row = {"env": AGGREGATE_ENV, "method": method, "profile": profile, "config": "per-env",
               "settings": "default", "preset": "", "n_seeds": len(seeds)}
        for key in board.metrics:
            if key in cells and cells[key].notna().all():
                row[f"{key}_mean"] = cells[key].mean()
                row[f"{key}_std"] = cells[key].std(ddof=1) if len(cells) > 1 else 0.0
        for key in board.interval_metrics:  # a (seed, env) matrix
            matrix = cells.pivot(index="seed", columns="env", values=key).to_numpy()
            point, low, high = stats.stratified_bootstrap_ci(matrix, reps=1000)
            row.update({f"{key}_iqm": point, f"{key}_ci_low": low, f"{key}_ci_high": high})
        rows.append(row)
    return pd.DataFrame(rows)


def table(task: str, results_dir: str | Path,
          loaded: Sequence[records.RunRecord] | None = None) -> pd.DataFrame:
    """One row per (env, method, profile, config): n_seeds, mean/std of each metric over seeds,
    IQM with a 95% interval (Agarwal et al. 2021) for the board's interval metrics, the seeds
    whose runs failed (``n_failed``), whether the method is a reference, and per method one
    aggregate row over the paper's envs (``env`` = ``AGGREGATE_ENV``); ``preset`` and ``reference``
    are ``""`` where there is none, never NaN. ``loaded``: the folder's records where the caller has
    read them already."""
    board = BOARDS[task]
    headline = board.interval_metrics[0]
    columns = [*GROUP, "reference", "n_seeds", "n_failed"] \
        + [f"{k}_{s}" for k in board.metrics for s in ("mean", "std")] \
        + [f"{k}_{s}" for k in board.interval_metrics for s in ("iqm", "ci_low", "ci_high")]
    recs = [r for r in (records.load(results_dir) if loaded is None else loaded) if r.task == task]
    named: dict[str, str] = {}
    labels = settings_labels(recs, named)

    def key(r: records.RunRecord) -> dict:
        row = row_key(r, named)
        return {"env": r.env, "method": r.method, "profile": r.profile, "config": row[4],
                "settings": labels[row], "preset": row[5], "seed": r.seed}

    rows = [{**key(r), **r.metrics} for r in recs if r.status == "ok" and headline in r.metrics]
    if not rows and not recs:
        return pd.DataFrame(columns=columns)
    frame = pd.DataFrame(rows, columns=[*GROUP, "seed"] if not rows else None)
    # A seed re-run under the same config keeps its last record.
    frame = frame.drop_duplicates([*GROUP, "seed"], keep="last")
    out = _summarise(frame, GROUP, board) if len(frame) else pd.DataFrame(columns=GROUP)
    # Seeds whose every record under a config failed (a time limit, an error).
    failed = pd.DataFrame([key(r) for r in recs if r.status != "ok"], columns=[*GROUP, "seed"])
    failed = failed.drop_duplicates().merge(frame[[*GROUP, "seed"]], how="left", indicator=True)
    failed = failed[failed["_merge"] == "left_only"].groupby(GROUP).size().rename("n_failed").reset_index()
    out = out.merge(failed, on=GROUP, how="outer")
    out["n_seeds"] = out["n_seeds"].fillna(0).astype(int)
    if len(frame):
        out = pd.concat([out, aggregate(frame, board)], ignore_index=True)
    out["n_failed"] = out["n_failed"].fillna(0).astype(int)
    out["reference"] = out["method"].map(_reference)
    out = out.reindex(columns=columns)
    order = out["env"] == AGGREGATE_ENV
    out = out.assign(_aggregate=order).sort_values(["_aggregate", "env", "profile", board.sort_by],
                                                  ascending=[True, True, True, False], na_position="last")
    return out.drop(columns="_aggregate").reset_index(drop=True)


def write(task: str, results_dir: str | Path, out_dir: str | Path = LEADERBOARD_DIR) -> tuple[Path, pd.DataFrame]:
    """Write one task's CSV atomically (a temporary file, then a rename), and only from at
    least one record: a board without records leaves an existing CSV as it is."""
    out = Path(out_dir) / BOARDS[task].filename
    frame = table(task, results_dir)
    if frame.empty:
        return out, frame
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".csv.tmp")
    frame.to_csv(tmp, index=False, float_format="%.4f")
    tmp.replace(out)
    return out, frame



class _CallableModule(types.ModuleType):
    """``bench.leaderboard(results, task)`` is the API's board (``bench.api.leaderboard``): the
    package attribute is this module once any code imports it, so the module itself is callable."""

    def __call__(self, results: str | Path | None = None, task: str = "modes") -> pd.DataFrame:
        from bench.api import leaderboard

        return leaderboard(results, task)


sys.modules[__name__].__class__ = _CallableModule
