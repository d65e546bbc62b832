"""Figures from run records (matplotlib's Agg canvas, no pyplot state): reward curves, mode
accuracy, mode timelines, SWMPO's FSM and probability of improvement.

Every figure reads records only. Runs are grouped as on the leaderboard (``bench.leaderboard``):
only ``ok`` runs count, a seed re-run under the same configuration keeps its last record, and
a group is one (method, profile, configuration), labelled by its method and its preset where one
names it (``leaderboard.row_preset``), else, where it differs from the defaults it ran under, its
stored settings label (``leaderboard.settings_labels``); settings longer than
``LABEL_CHARS`` are named by the configuration's id instead, the ``config`` column of the
leaderboard and the report's tables, which spell them out. Each function writes
PNGs into ``out_dir`` and returns their paths (none where the records hold nothing to draw);
the same records give the same files.
"""

from __future__ import annotations

import shutil
import subprocess
import textwrap
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from bench import stats
from bench.leaderboard import config_id, row_key, row_preset, settings_labels
from bench.records import RunRecord

HEADLINE = {"modes": "levenshtein_accuracy", "control": "final_eval_return"}
REPS = 1000  # bootstrap resamples, as the leaderboard's intervals
_PNG = {"Software": None}  # no version string in the file: same records, same bytes
LABEL_CHARS = 40  # longer settings would crowd the panels beside them off the figure
GRID_COLUMNS = 3  # per-env panels per row: nine in one row were unreadable at any width


def latest_ok(records: Sequence[RunRecord], task: str) -> list[RunRecord]:
    """The ``ok`` records of ``task``; of a seed run twice under one configuration, the last."""
    keep: dict[tuple, RunRecord] = {}
    for r in records:
        if r.status == "ok" and r.task == task:
            keep[(r.env, r.method, r.profile, config_id(r), r.seed)] = r
    return list(keep.values())


def group_label(record: RunRecord, settings: str, with_profile: bool = False) -> str:
    """A group's name in legends and axes; ``settings``: its label (``settings_labels``)."""
    label, preset = record.method, row_preset(record)
    if preset:
        label += f" [preset {preset}]"
    elif settings not in ("?", "default"):
        label += f" [{settings}]" if len(settings) <= LABEL_CHARS else f" [config {config_id(record)}]"
    return f"{label} ({record.profile})" if with_profile else label


def groups(records: Sequence[RunRecord], with_profile: bool | None = None,
           labels: dict[tuple, str] | None = None) -> dict[str, list[RunRecord]]:
    """label -> the records of one (method, profile, config), seeds in order; labels sorted.
    Labels name the profile when ``with_profile`` (None: when the records mix profiles);
    ``labels``: ``settings_labels`` of a set of records holding these (None: of these)."""
    labels = settings_labels(records) if labels is None else labels
    if with_profile is None:
        with_profile = len({r.profile for r in records}) > 1
    by_key: dict[tuple, list[RunRecord]] = defaultdict(list)
    for r in records:
        by_key[(r.method, r.profile, config_id(r))].append(r)
    out: dict[str, list[RunRecord]] = {}
    for key in sorted(by_key):
        rs = sorted(by_key[key], key=lambda r: r.seed)
        label = group_label(rs[0], labels[row_key(rs[0], None)], with_profile)
        out[label if label not in out else f"{label} {key[2]}"] = rs
    return dict(sorted(out.items()))


def _by_env(records: Sequence[RunRecord]) -> dict[str, list[RunRecord]]:
    out: dict[str, list[RunRecord]] = defaultdict(list)
    for r in records:
        out[r.env].append(r)
    return dict(sorted(out.items()))


def _colours(records: Sequence[RunRecord]) -> dict[str, Any]:
    """One colour per method, the same in every figure of these records."""
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return {m: cmap(i % 10) for i, m in enumerate(sorted({r.method for r in records}))}


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, metadata=_PNG)
    return path


def mean_interval(scores: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): 95% stratified-bootstrap interval of the mean of (num_runs,) scores."""
    return stats.stratified_bootstrap_ci(np.asarray(scores, dtype=float), aggregate=stats.mean, reps=REPS)


def reward_curves(records: Sequence[RunRecord], out_dir: str | Path) -> list[Path]:
    """Per env, ``reward_curves_<env>.png``: each group's mean evaluation return over seeds at
    every evaluation step, with a 95% stratified-bootstrap band of that mean."""
    runs = [r for r in latest_ok(records, "control") if r.curves.get("steps")]
    colours, paths = _colours(runs), []
    for env, env_runs in _by_env(runs).items():
        fig = Figure(figsize=(7, 4.2), layout="constrained")
        ax = fig.subplots()
        seen: set[str] = set()
        for label, rs in groups(env_runs).items():
            steps = [s for s in rs[0].curves["steps"] if all(s in r.curves["steps"] for r in rs[1:])]
            if not steps:
                continue
            y = np.array([[r.curves["eval_return_mean"][r.curves["steps"].index(s)] for s in steps] for r in rs])
            band = np.array([mean_interval(y[:, j]) for j in range(len(steps))])
            colour = colours[rs[0].method]  # a method's colour; its second and later rows dashed
            style = "--" if rs[0].method in seen else "-"
            seen.add(rs[0].method)
            ax.plot(steps, band[:, 0], color=colour, linestyle=style, label=f"{label} (n={len(rs)})")
            ax.fill_between(steps, band[:, 1], band[:, 2], color=colour, alpha=0.2, linewidth=0)
        ax.set(xlabel="real env steps", ylabel="evaluation return",
               title=f"{env}: mean evaluation return, 95% bootstrap CI over seeds")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        paths.append(_save(fig, Path(out_dir) / f"reward_curves_{env}.png"))
    return paths


def mode_accuracy(records: Sequence[RunRecord], out_dir: str | Path,
                  metric: str = "levenshtein_accuracy") -> list[Path]:
    """``mode_accuracy.png``: one panel per env, a bar per group: the IQM over seeds of
    ``metric`` with its 95% stratified-bootstrap interval (the leaderboard's numbers)."""
    runs = [r for r in latest_ok(records, "modes") if metric in r.metrics]
    if not runs:
        return []
    colours, envs = _colours(runs), _by_env(runs)
    rows = {env: sorted(((stats.stratified_bootstrap_ci(np.array([r.metrics[metric] for r in rs]), reps=REPS),
                          label, rs) for label, rs in groups(env_runs).items()), key=lambda t: (t[0][0], t[1]))
            for env, env_runs in envs.items()}
    height = max(len(v) for v in rows.values())
    ncols = min(GRID_COLUMNS, len(envs))
    nrows = -(-len(envs) // ncols)
    fig = Figure(figsize=(5.2 * ncols, (1.2 + 0.3 * height) * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[len(envs):]:
        ax.set_visible(False)
    for ax, (env, bars) in zip(axes, rows.items()):
        ys = np.arange(len(bars))
        point = np.array([b[0][0] for b in bars])
        err = np.array([[b[0][0] - b[0][1] for b in bars], [b[0][2] - b[0][0] for b in bars]])
        ax.barh(ys, point, xerr=err, color=[colours[b[2][0].method] for b in bars], capsize=3)
        ax.set_yticks(ys, [f"{b[1]} (n={len(b[2])})" for b in bars], fontsize=8)
        ax.set(xlim=(0, 1.02), xlabel=f"{metric} (IQM, 95% CI)", title=env)
        ax.grid(axis="x", alpha=0.3)
    return [_save(fig, Path(out_dir) / "mode_accuracy.png")]


def _mode_names(env: str, n: int) -> list[str]:
    from bench import suite

    names = list(suite.envs().spec(env).mode_names) if env in suite.envs() else []
    return names + [f"mode {k}" for k in range(len(names), n)]


def mode_timeline(records: Sequence[RunRecord], out_dir: str | Path) -> list[Path]:
    """Per env, ``mode_timeline_<env>.png``: the true modes of the first test episode and each
    group's predictions of them (matched to the true labels as the scorer matched them), from
    the records' ``info["timeline"]``. One (profile, seed) per env, the first in sort order, so
    every row shows the same episode."""
    runs = [r for r in latest_ok(records, "modes") if "timeline" in r.info]
    paths = []
    for env, env_runs in _by_env(runs).items():
        profile, seed = min((r.profile, r.seed) for r in env_runs)
        shown = [r for r in env_runs if (r.profile, r.seed) == (profile, seed)]
        rows = {label: rs[0] for label, rs in groups(shown, labels=settings_labels(env_runs)).items()}
        truth = next(iter(rows.values())).info["timeline"]["true"]
        strips = [truth] + [r.info["timeline"]["predicted"] for r in rows.values()]
        if not truth or any(len(s) != len(truth) for s in strips):
            continue  # nothing to line up
        names = _mode_names(env, max(max(s) for s in strips) + 1)
        n_modes = len(names)  # every mode of the env keeps its colour, seen or not
        image = np.array(strips, dtype=float)
        image[image < 0] = np.nan  # a predicted label the matching left without a true mode
        cmap = ListedColormap(_palette(n_modes)).with_extremes(bad="lightgrey")
        fig = Figure(figsize=(10, 1.2 + 0.32 * len(strips)), layout="constrained")
        ax = fig.subplots()
        ax.imshow(image, aspect="auto", interpolation="nearest", cmap=cmap, vmin=-0.5, vmax=n_modes - 0.5)
        ax.set_yticks(range(len(strips)), ["true"] + list(rows), fontsize=8)
        ax.set(xlabel="transition", title=f"{env}: modes along test episode 0 ({profile} profile, seed {seed})")
        ax.legend([_patch(c) for c in _palette(n_modes)], names, fontsize=7, loc="center left",
                  bbox_to_anchor=(1.01, 0.5), frameon=False)
        paths.append(_save(fig, Path(out_dir) / f"mode_timeline_{env}.png"))
    return paths


def _palette(n: int) -> list[Any]:
    from matplotlib import colormaps

    return [colormaps["Set2"](k % 8) for k in range(n)]


def _patch(colour: Any) -> Any:
    from matplotlib.patches import Patch

    return Patch(color=colour)


def fsm_png(fsm_json: dict[str, Any], path: str | Path) -> Path:
    """Render an FSM's JSON (SWMPO's ``info["fsm"]``) to ``path``: Graphviz ``dot`` when the
    binary is on PATH, else the same graph drawn with matplotlib."""
    from methods.swmpo.render import to_dot  # the FSM JSON is SWMPO's format

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dot = shutil.which("dot")
    if dot is not None:
        subprocess.run([dot, "-Tpng", "-o", str(path)], input=to_dot(fsm_json), text=True, check=True, timeout=60)
        return path
    return _draw_fsm(fsm_json, path)


def _draw_fsm(fsm_json: dict[str, Any], path: Path) -> Path:
    """States on a circle, one curved arrow per transition tagged with its number; the rules,
    which are too long to sit on the arrows, are listed below the graph by number."""
    states = list(fsm_json["states"])
    names = {s: fsm_json.get("state_names", {}).get(str(s), f"mode {s}") for s in states}
    angle = np.pi / 2 - 2 * np.pi * np.arange(len(states)) / max(len(states), 1)
    pos = {s: (np.cos(a), np.sin(a)) for s, a in zip(states, angle)}
    legend = []
    for i, tr in enumerate(fsm_json["transitions"], 1):
        rule = tr.get("text") or " or ".join(map(str, tr["rules"]))
        legend += textwrap.wrap(f"{i}: {names[tr['source']]} -> {names[tr['target']]} when {rule}", 110,
                                subsequent_indent="      ")
    graph_h, line_h = 5.5, 0.125
    fig = Figure(figsize=(8, graph_h + 0.4 + line_h * len(legend)))
    height = fig.get_figheight()
    ax = fig.add_axes((0.1, 1 - graph_h / height, 0.8, (graph_h - 0.3) / height))
    for i, tr in enumerate(fsm_json["transitions"], 1):
        (x0, y0), (x1, y1) = pos[tr["source"]], pos[tr["target"]]
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops={"arrowstyle": "-|>", "connectionstyle": "arc3,rad=0.2", "shrinkA": 22,
                                "shrinkB": 22, "color": "0.3"})
        # arc3 bends the arrow to the right of its direction of travel: the tag sits on the bend.
        mx, my, dx, dy = (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0
        ax.text(mx + 0.1 * dy, my - 0.1 * dx, str(i), fontsize=8, ha="center", va="center",
                bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"})
    for s, (x, y) in pos.items():
        ax.text(x, y, names[s], ha="center", va="center", fontsize=10,
                bbox={"boxstyle": "circle", "fc": "#dde8f5", "ec": "0.2"})
    ax.set(xlim=(-1.4, 1.4), ylim=(-1.4, 1.4), aspect="equal",
           title=f"FSM: {len(states)} states, {len(fsm_json['transitions'])} transitions")
    ax.axis("off")
    text = "\n".join(legend) if legend else "no transitions: the FSM stays in its initial state"
    fig.text(0.03, (line_h * max(len(legend), 1) + 0.2) / height, text, fontsize=7, family="monospace", va="top")
    return _save(fig, path)


def fsm_diagrams(records: Sequence[RunRecord], out_dir: str | Path) -> list[Path]:
    """Per env, ``fsm_<env>.png``: the FSM of the first ``modes`` run (in (profile, seed, run id)
    order) whose record holds one."""
    runs = [r for r in latest_ok(records, "modes") if "fsm" in r.info]
    paths = []
    for env, env_runs in _by_env(runs).items():
        first = min(env_runs, key=lambda r: (r.profile, r.seed, r.run_id))
        paths.append(fsm_png(first.info["fsm"], Path(out_dir) / f"fsm_{env}.png"))
    return paths


def named_configuration(record: RunRecord, labels: dict[tuple, str], named: dict[str, str] | None = None) -> bool:
    """A method's default or one of its presets, not an ad-hoc ``--set`` configuration nor a
    superseded default; ``labels``: ``settings_labels`` of records holding this one; ``named``:
    ``row_preset``'s cache for a pass over many."""
    return bool(row_preset(record, named)) or labels[row_key(record, named)] == "default"


def improvement_matrix(records: Sequence[RunRecord], task: str) -> tuple[list[str], np.ndarray]:
    """Group labels and (G, G) P(row > column) of the task's headline metric over seeds
    (``stats.probability_of_improvement``), averaged over the envs both ran; NaN where none.
    Only named configurations (``named_configuration``): the boards hold every other one, and
    thirty rows made the matrix unreadable."""
    metric = HEADLINE[task]
    named: dict[str, str] = {}
    runs = [r for r in latest_ok(records, task) if metric in r.metrics]
    settings = settings_labels(runs, named)
    runs = [r for r in runs if named_configuration(r, settings, named)]
    with_profile = len({r.profile for r in runs}) > 1  # the same labels in every env
    per_env = [{label: np.array([r.metrics[metric] for r in rs])
                for label, rs in groups(env_runs, with_profile, settings).items()}
               for env_runs in _by_env(runs).values()]
    labels = sorted({label for scores in per_env for label in scores})
    out = np.full((len(labels), len(labels)), np.nan)
    for i, x in enumerate(labels):
        for j, y in enumerate(labels):
            shared = [s for s in per_env if x in s and y in s]
            if i != j and shared:
                out[i, j] = np.mean([stats.probability_of_improvement(s[x], s[y]) for s in shared])
    row_mean = [float(np.nanmean(row)) if np.isfinite(row).any() else 0.0 for row in out]
    order = np.argsort(-np.array(row_mean), kind="stable")
    return [labels[k] for k in order], out[np.ix_(order, order)]


def probability_of_improvement(records: Sequence[RunRecord], out_dir: str | Path) -> list[Path]:
    """``probability_of_improvement.png``: per task with at least two groups, a matrix of
    P(row > column) on the headline metric (modes: levenshtein_accuracy, control:
    final_eval_return) among the named configurations, averaged over shared envs; rows by
    their mean; each panel as wide as its matrix."""
    panels = [(task, *improvement_matrix(records, task)) for task in HEADLINE]
    panels = [p for p in panels if len(p[1]) > 1]
    if not panels:
        return []
    sizes = [len(p[1]) for p in panels]
    fig = Figure(figsize=(sum(3.0 + 0.6 * n for n in sizes), 2.5 + 0.5 * max(sizes)), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False, width_ratios=[3.0 + 0.6 * n for n in sizes])[0]
    for ax, (task, labels, matrix) in zip(axes, panels):
        image = ax.imshow(matrix, vmin=0, vmax=1, cmap="RdBu")
        for (i, j), v in np.ndenumerate(matrix):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if abs(v - 0.5) > 0.3 else "black")
        ax.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        ax.set_title(f"{task}: P(row > column), {HEADLINE[task]}", fontsize=9)
        fig.colorbar(image, ax=ax, shrink=0.7)
    return [_save(fig, Path(out_dir) / "probability_of_improvement.png")]


def all_figures(records: Sequence[RunRecord], out_dir: str | Path) -> dict[str, list[Path]]:
    """Every figure above, by kind."""
    return {
        "mode_accuracy": mode_accuracy(records, out_dir),
        "mode_timeline": mode_timeline(records, out_dir),
        "fsm": fsm_diagrams(records, out_dir),
        "reward_curves": reward_curves(records, out_dir),
        "probability_of_improvement": probability_of_improvement(records, out_dir),
    }
