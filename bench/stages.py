"""Where a method loses mode accuracy, stage by stage: the report's stage diagnostics.

A modes run of a method with stages (``ModeMethod.stage_labels``; SWMPO's partition, refinement,
pruning and synthesis labels) stores each stage's matched accuracy on its training transitions
(``info["stage_accuracy"]``, labels used after the fit only), and every modes run stores where its
test errors lie against the true switches (``info["test_errors_by_switch_distance"]``). This
module averages both over a board row's seeds, in the pipeline's order, so that a gap to the
ceiling can be read as the stage that opens it.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from bench import leaderboard
from bench.metrics import SWITCH_DISTANCE_EDGES
from bench.records import RunRecord

# The pipeline's order; a stage a record lacks is left blank, an unknown one goes after these.
STAGE_ORDER = ("offline/kmeans", "offline/refined", "offline/pruned", "offline/synthesis", "active/synthesis")
NEAR = f"0-{SWITCH_DISTANCE_EDGES[0] - 1}"
FAR = f"{SWITCH_DISTANCE_EDGES[-1]}+"
COLUMNS = ["env", "method", "settings", "preset", "n_seeds", *STAGE_ORDER, "test",
           f"error_share_{NEAR}", f"error_rate_{FAR}"]


def _row(record: RunRecord) -> dict[str, float]:
    by_distance = record.info.get("test_errors_by_switch_distance") or {}
    return {**record.info["stage_accuracy"], "test": record.metrics.get("accuracy"),
            f"error_share_{NEAR}": by_distance.get(NEAR, {}).get("errors"),
            f"error_rate_{FAR}": by_distance.get(FAR, {}).get("error_rate")}


def table(recs: Sequence[RunRecord]) -> pd.DataFrame:
    """One row per board row (env, method, settings label, preset) whose ok modes runs stored stage
    accuracies: each stage's mean over seeds, then the test's framewise accuracy, the share of test
    errors within ``NEAR`` steps of a true switch (misplaced switches) and the error rate of frames
    ``FAR`` or more steps from one (stretches given the wrong mode); a seed's last record counts."""
    labels, rows = leaderboard.last_ok_runs(recs, lambda r: bool((r.info or {}).get("stage_accuracy")))
    if not rows:
        return pd.DataFrame(columns=COLUMNS)
    frame = pd.DataFrame([{"env": key[0], "method": key[1], "settings": labels[key], "preset": key[5], **_row(r)}
                          for key, rs in rows.items() for r in rs])
    group = ["env", "method", "settings", "preset"]
    values = [c for c in frame.columns if c not in group]
    out = frame.groupby(group, dropna=False)[values].mean()
    out.insert(0, "n_seeds", frame.groupby(group, dropna=False).size())
    extra = sorted(c for c in values if c not in COLUMNS)
    out = out.reset_index().reindex(columns=[*COLUMNS[:-3], *extra, *COLUMNS[-3:]])
    return out.sort_values(["env", "test"], ascending=[True, False]).reset_index(drop=True)
