"""Records -> leaderboard tables (pandas), one CSV per task. Reads records only.

Rows never mix profiles or configurations; only ``ok`` runs count. ``config`` hashes a run's
hyperparameters and ``settings`` (written into the record when the run was made) names those
that differed from the method's defaults then.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from bench import records, stats
from bench.metrics import METRIC_KEYS

LEADERBOARD_DIR = Path(__file__).resolve().parent.parent / "leaderboards"
GROUP = ["env", "method", "profile", "config", "settings"]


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


def table(task: str, results_dir: str | Path) -> pd.DataFrame:
    """One row per (env, method, profile, config): n_seeds, mean/std of each metric over seeds,
    and IQM with a 95% interval (Agarwal et al. 2021) for the board's interval metrics."""
    board = BOARDS[task]
    headline = board.interval_metrics[0]
    rows = [{"env": r.env, "method": r.method, "profile": r.profile, "config": config_hash(r.params),
             "settings": r.settings or "?", "seed": r.seed, **r.metrics}
            for r in records.load(results_dir)
            if r.status == "ok" and r.task == task and headline in r.metrics]
    columns = [*GROUP[:4], "settings", "n_seeds"] + [f"{k}_{s}" for k in board.metrics for s in ("mean", "std")] \
        + [f"{k}_{s}" for k in board.interval_metrics for s in ("iqm", "ci_low", "ci_high")]
    if not rows:
        return pd.DataFrame(columns=columns)
    frame = pd.DataFrame(rows)
    # A seed re-run under the same config keeps its last record.
    frame = frame.drop_duplicates(["env", "method", "profile", "config", "seed"], keep="last")
    grouped = frame.groupby(GROUP, sort=True)
    out = grouped.size().rename("n_seeds").to_frame()
    for key in board.metrics:
        if key in frame:
            out[f"{key}_mean"] = grouped[key].mean()
            # one seed: std 0; a metric the group's runs never report: no std either
            out[f"{key}_std"] = grouped[key].std(ddof=1).fillna(0.0).where(grouped[key].count() > 0)
    for key in board.interval_metrics:
        ci = grouped[key].apply(lambda v: stats.stratified_bootstrap_ci(v.to_numpy(), reps=1000))
        out[f"{key}_iqm"] = ci.map(lambda t: t[0])
        out[f"{key}_ci_low"] = ci.map(lambda t: t[1])
        out[f"{key}_ci_high"] = ci.map(lambda t: t[2])
    out = out.reset_index()
    return out.sort_values(["env", "profile", board.sort_by], ascending=[True, True, False])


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

