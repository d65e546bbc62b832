"""SWMPO's standing on each env of the modes board: its best row beside the best baseline's and the
supervised ceiling's, the gap of means to the ceiling, whether the intervals separate it from the
baseline, and, given a board of seeds no choice used, the same rows' means there.

Only current rows compete: a row labelled ``<settings>@<commit>`` ran a configuration the YAML no
longer resolves to, and on each env only rows with its most seeds. SWMPO and the baselines compete
with their named configurations (the default and the presets), the ceiling with any row of a
``ceiling`` reference (the highest is the bar). "Best" is the highest mean on
the board's seeds, so picking among the rows is a choice made with that table in view; the fresh
seeds' columns say whether it holds.
"""

from __future__ import annotations

import pandas as pd

from bench import leaderboard

CANDIDATE = "swmpo"
METRIC = leaderboard.BOARDS["modes"].interval_metrics[0]
COLUMNS = ["env", "swmpo", "swmpo_mean", "swmpo_iqm", "swmpo_ci_low", "swmpo_ci_high", "baseline", "baseline_mean",
           "baseline_iqm", "baseline_ci_low", "baseline_ci_high", "ceiling", "ceiling_mean", "gap_to_ceiling",
           "intervals"]
FRESH_COLUMNS = ["swmpo_mean_fresh", "baseline_mean_fresh", "ceiling_mean_fresh", "gap_to_ceiling_fresh"]


def current_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``leaderboard.table("modes", ...)`` that compete: per env (the aggregate left
    out), the current configurations (no ``@`` in ``settings``) with that env's most seeds."""
    rows = table[(table["env"] != leaderboard.AGGREGATE_ENV) & ~table["settings"].astype(str).str.contains("@")
                 & (table["n_seeds"] > 0)]
    most = rows.groupby("env")["n_seeds"].transform("max")
    return rows[rows["n_seeds"] == most]


def _label(row: pd.Series) -> str:
    """A row as a reader names it: its preset, else its settings (the method's where not SWMPO's)."""
    name = row["preset"] or row["settings"]
    return name if row["method"] == CANDIDATE else f"{row['method']} {name}"


def _best(rows: pd.DataFrame) -> pd.Series | None:
    if not len(rows):
        return None
    return rows.sort_values([f"{METRIC}_mean", "config"], ascending=[False, True]).iloc[0]


def _separation(swmpo: pd.Series, baseline: pd.Series | None) -> str:
    """``above`` / ``below`` where the 95% intervals do not overlap, else ``overlap``."""
    if baseline is None:
        return ""
    if swmpo[f"{METRIC}_ci_low"] > baseline[f"{METRIC}_ci_high"]:
        return "above"
    if swmpo[f"{METRIC}_ci_high"] < baseline[f"{METRIC}_ci_low"]:
        return "below"
    return "overlap"


def _fresh_mean(fresh_means: pd.Series, row: pd.Series | None) -> float:
    """The mean on the fresh seeds of the same configuration (``leaderboard.CONFIGURATION_KEYS``)."""
    key = None if row is None else tuple(row[leaderboard.CONFIGURATION_KEYS])
    return float(fresh_means.get(key, float("nan")))


def table(board: pd.DataFrame, fresh: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per env where SWMPO has a current row (``current_rows``), sorted by env; ``fresh``:
    the modes board of seeds no choice used, adding ``FRESH_COLUMNS``."""
    out = []
    fresh_means = None if fresh is None else fresh.set_index(leaderboard.CONFIGURATION_KEYS)[f"{METRIC}_mean"]
    for env, rows in current_rows(board).groupby("env", sort=True):
        named = rows[(rows["settings"] == "default") | (rows["preset"] != "")]
        swmpo = _best(named[named["method"] == CANDIDATE])
        if swmpo is None:
            continue
        baseline = _best(named[(named["reference"] == "") & (named["method"] != CANDIDATE)])
        ceiling = _best(rows[rows["reference"] == "ceiling"])
        row = {"env": env, "intervals": _separation(swmpo, baseline)}
        for name, picked in (("swmpo", swmpo), ("baseline", baseline), ("ceiling", ceiling)):
            row[name] = _label(picked) if picked is not None else ""
            for stat in ("mean", "iqm", "ci_low", "ci_high"):
                row[f"{name}_{stat}"] = picked[f"{METRIC}_{stat}"] if picked is not None else float("nan")
        row["gap_to_ceiling"] = row["ceiling_mean"] - row["swmpo_mean"]
        if fresh_means is not None:
            row["swmpo_mean_fresh"] = _fresh_mean(fresh_means, swmpo)
            row["baseline_mean_fresh"] = _fresh_mean(fresh_means, baseline)
            row["ceiling_mean_fresh"] = _fresh_mean(fresh_means, ceiling)
            row["gap_to_ceiling_fresh"] = row["ceiling_mean_fresh"] - row["swmpo_mean_fresh"]
        out.append(row)
    columns = COLUMNS + (FRESH_COLUMNS if fresh is not None else [])
    return pd.DataFrame(out, columns=columns)
