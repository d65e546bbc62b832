"""Records -> leaderboard tables (pandas). Rows never mix profiles; only ``ok`` runs count."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pandas as pd

from bench import records, stats
from bench.metrics import METRIC_KEYS

LEADERBOARD_DIR = Path(__file__).resolve().parent.parent / "leaderboards"
EXTRA_KEYS = ("fit_time_s",)


def config_hash(params: dict) -> str:
    """Short id of a hyperparameter set, so rows never mix configurations either."""
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:8]


def settings(method: str, env: str, params: dict) -> str:
    """The hyperparameters that differ from today's defaults for (method, env), as ``k=v;...``.

    ``default`` when none differ; ``?`` when the method or its defaults can no longer be resolved.
    """
    from bench.harness import run_params

    try:
        defaults = run_params(method, env)
    except Exception:  # a record of a method since removed or renamed
        return "?"
    defaults = json.loads(json.dumps(defaults))  # as a record stores them: tuples are lists

    def text(v):
        return v if isinstance(v, str) else json.dumps(v, separators=(",", ":"))

    diff = [f"{k}={text(v)}" for k, v in sorted(params.items()) if defaults.get(k, object()) != v]
    return ";".join(diff) or "default"


def mode_id_table(results_dir: str | Path) -> pd.DataFrame:
    """One row per (env, method, profile, config): n_seeds and mean/std of each metric over seeds.

    ``config`` hashes the run's hyperparameters; ``settings`` names those that differ from the
    method's current defaults for the env (``--set`` overrides, or an older yaml).
    """
    labels: dict[tuple[str, str, str], str] = {}
    rows = []
    for r in records.load(results_dir):
        if r.status != "ok" or "levenshtein_accuracy" not in r.metrics:
            continue
        config = config_hash(r.params)
        if (r.method, r.env, config) not in labels:
            labels[(r.method, r.env, config)] = settings(r.method, r.env, r.params)
        rows.append({"env": r.env, "method": r.method, "profile": r.profile, "config": config,
                     "settings": labels[(r.method, r.env, config)], "seed": r.seed, **r.metrics})
    keys = [k for k in (*METRIC_KEYS, *EXTRA_KEYS)]
    columns = ["env", "method", "profile", "config", "settings", "n_seeds"] \
        + [f"{k}_{s}" for k in keys for s in ("mean", "std")] \
        + [f"levenshtein_accuracy_{s}" for s in ("iqm", "ci_low", "ci_high")]
    if not rows:
        return pd.DataFrame(columns=columns)
    frame = pd.DataFrame(rows)
    # A seed re-run under the same config keeps its last record.
    frame = frame.drop_duplicates(["env", "method", "profile", "config", "seed"], keep="last")
    grouped = frame.groupby(["env", "method", "profile", "config", "settings"], sort=True)
    table = grouped.size().rename("n_seeds").to_frame()
    for key in keys:
        if key in frame:
            table[f"{key}_mean"] = grouped[key].mean()
            table[f"{key}_std"] = grouped[key].std(ddof=1).fillna(0.0)
    # IQM with a 95% bootstrap interval over seeds (Agarwal et al. 2021) for the headline metric.
    ci = grouped["levenshtein_accuracy"].apply(lambda v: stats.stratified_bootstrap_ci(v.to_numpy(), reps=1000))
    table["levenshtein_accuracy_iqm"] = ci.map(lambda t: t[0])
    table["levenshtein_accuracy_ci_low"] = ci.map(lambda t: t[1])
    table["levenshtein_accuracy_ci_high"] = ci.map(lambda t: t[2])
    table = table.reset_index()
    return table.sort_values(["env", "profile", "levenshtein_accuracy_mean"], ascending=[True, True, False])


def write_mode_id(results_dir: str | Path, out_dir: str | Path = LEADERBOARD_DIR) -> Path:
    out = Path(out_dir) / "mode_id.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    table = mode_id_table(results_dir)
    tmp = out.with_suffix(".csv.tmp")
    table.to_csv(tmp, index=False, float_format="%.4f")
    tmp.replace(out)
    return out
