"""Aggregate statistics over runs, after Agarwal et al. 2021 ("Deep RL at the Edge of the
Statistical Precipice"), in numpy/scipy (rliable 1.2.0 does not import with pandas 3).

Score matrices have shape ``(num_runs, num_tasks)``: one row per seed, one column per env.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats

IQM_TRIM = 0.25  # the share cut from each end: the interquartile mean


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all entries of ``(num_runs, num_tasks)`` scores: the mean of the
    middle 50%, the 25% trimmed mean."""
    return float(stats.trim_mean(np.asarray(scores, dtype=float).ravel(), proportiontocut=IQM_TRIM))


def mean(scores: np.ndarray) -> float:
    return float(np.mean(scores))


def median(scores: np.ndarray) -> float:
    return float(np.median(scores))


def stratified_bootstrap_ci(
    scores: np.ndarray,
    aggregate: Callable[[np.ndarray], float] = iqm,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(point estimate, low, high) percentile interval of ``aggregate``.

    Args:
        scores: (num_runs, num_tasks); runs are resampled with replacement within each task
            (stratified), as rliable does.
        aggregate: any function of a (num_runs, num_tasks) array to a float.
    """
    scores = np.asarray(scores, dtype=float)
    if scores.ndim == 1:
        scores = scores[:, None]
    rng = np.random.default_rng(seed)
    n_runs, n_tasks = scores.shape
    idx = rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))
    resampled = np.take_along_axis(scores[None].repeat(reps, 0), idx, axis=1)
    if aggregate is iqm:  # the same estimates, all replicates at once (a board makes hundreds of intervals)
        estimates = stats.trim_mean(resampled.reshape(reps, -1), proportiontocut=IQM_TRIM, axis=1)
    else:
        estimates = np.array([aggregate(r) for r in resampled])
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(estimates, [alpha, 1.0 - alpha])
    return aggregate(scores), float(low), float(high)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks, with ties counting one half (the Mann-Whitney U statistic
    normalised per task).

    Args:
        x: (num_runs_x, num_tasks) scores of algorithm X.
        y: (num_runs_y, num_tasks) scores of algorithm Y.
    """
    x, y = np.atleast_2d(np.asarray(x, float).T).T, np.atleast_2d(np.asarray(y, float).T).T
    per_task = []
    for t in range(x.shape[1]):
        u = stats.mannwhitneyu(x[:, t], y[:, t], alternative="two-sided").statistic
        per_task.append(u / (len(x[:, t]) * len(y[:, t])))
    return float(np.mean(per_task))
