from __future__ import annotations

import numpy as np
import pytest

from bench import stats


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
