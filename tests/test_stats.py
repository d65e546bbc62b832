from __future__ import annotations

import numpy as np
import pytest

from bench import stats

# Mutants of bench/stats.py that `make mutate` leaves alive, all equivalent:
# - ``dtype=float`` dropped from np.asarray in iqm, stratified_bootstrap_ci and
#   probability_of_improvement: for the numeric arrays they take, numpy and scipy compute these
#   statistics in float64 anyway;
# - ``rng.integers(n_runs, ...)`` for ``rng.integers(0, n_runs, ...)``: numpy reads a lone bound as
#   the high one, and the draws are the same;
# - ``alternative="two-sided"`` dropped or upper-cased in mannwhitneyu: it is scipy's default,
#   scipy lowercases it, and the U statistic used here does not depend on it anyway;
# - the default ``reps=2000`` changed by one: it only sets the Monte Carlo precision; the caller
#   whose numbers are published (the leaderboard, 1,000 resamples) passes reps and is tested exactly.


def test_iqm_is_the_mean_of_the_middle_half():
    assert stats.iqm(np.arange(8.0)) == pytest.approx(np.mean([2, 3, 4, 5]))
    assert stats.iqm(np.array([[0.0, 100.0], [1.0, 2.0], [1.5, 1.2], [-50.0, 1.1]])) == pytest.approx(
        np.mean([1.0, 1.1, 1.2, 1.5]))


def test_bootstrap_interval_contains_estimate_and_shrinks_with_more_runs():
    rng = np.random.default_rng(0)
    small, large = rng.normal(0.5, 0.1, (5, 2)), rng.normal(0.5, 0.1, (200, 2))
    est, lo, hi = stats.stratified_bootstrap_ci(small, stats.mean, reps=500)
    assert lo <= est <= hi
    _, lo2, hi2 = stats.stratified_bootstrap_ci(large, stats.mean, reps=500)
    assert hi2 - lo2 < hi - lo
    assert stats.stratified_bootstrap_ci(small, stats.mean, reps=200, seed=1) == \
        stats.stratified_bootstrap_ci(small, stats.mean, reps=200, seed=1)


def test_probability_of_improvement():
    x, y = np.array([[3.0], [4.0]]), np.array([[1.0], [2.0]])
    assert stats.probability_of_improvement(x, y) == 1.0
    assert stats.probability_of_improvement(y, x) == 0.0
    assert stats.probability_of_improvement(x, x) == 0.5


def test_bootstrap_interval_of_a_mean_has_the_normal_width():
    """For the mean of many normal samples the 95% percentile interval is about
    mean +- 1.96 sd / sqrt(n) (the bootstrap's sd has ddof 0); an 80% or 97% interval is not."""
    x = np.random.default_rng(3).normal(0.0, 1.0, 400)
    est, low, high = stats.stratified_bootstrap_ci(x, stats.mean, reps=20000, seed=0)
    half = 1.96 * x.std() / np.sqrt(len(x))
    assert est == pytest.approx(x.mean())
    assert (high - low) / (2 * half) == pytest.approx(1.0, abs=0.03)
    assert (est - low) / half == pytest.approx(1.0, abs=0.06) and (high - est) / half == pytest.approx(1.0, abs=0.06)
    _, low90, high90 = stats.stratified_bootstrap_ci(x, stats.mean, reps=20000, confidence=0.9, seed=0)
    assert (high90 - low90) / (2 * half) == pytest.approx(1.645 / 1.96, abs=0.03)


def test_bootstrap_resamples_runs_within_each_task():
    """Stratified: a resample keeps every task's column (runs are redrawn within it), so with one
    task at 0 and the other at 1 every resampled mean is exactly 0.5."""
    scores = np.stack([np.zeros(6), np.ones(6)], axis=1)
    assert stats.stratified_bootstrap_ci(scores, stats.mean, reps=300) == (0.5, 0.5, 0.5)
    assert stats.median(np.array([[1.0, 5.0], [2.0, 9.0]])) == 3.5


def test_the_batched_iqm_interval_is_the_one_replicate_by_replicate():
    """IQM intervals are computed for all replicates at once; any other aggregate one at a time.
    Both must give the same interval (ties included, as rounded scores have)."""
    rng = np.random.default_rng(3)
    for scores in (rng.random((10, 4)), np.round(rng.random((7, 1)), 1), rng.random((3, 2))):
        batched = stats.stratified_bootstrap_ci(scores, reps=300)
        one_by_one = stats.stratified_bootstrap_ci(scores, aggregate=lambda s: stats.iqm(s), reps=300)
        assert batched == pytest.approx(one_by_one, abs=1e-12)
