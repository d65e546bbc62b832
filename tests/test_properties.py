"""Property-based tests (Hypothesis) of the scoring functions in ``bench.metrics`` and ``bench.stats``.

Kept fast: modest example counts and small arrays; ``deadline=None`` because the first call of a
scipy/sklearn routine can be slow on a loaded machine. ``MODEBENCH_HYPOTHESIS_EXAMPLES=2000`` runs
a deeper search.
"""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from bench import metrics, stats

FAST = settings(max_examples=int(os.environ.get("MODEBENCH_HYPOTHESIS_EXAMPLES", "60")), deadline=None)

BOUNDED = ("levenshtein_accuracy", "segment_levenshtein_accuracy", "accuracy", "nmi")  # ARI can be < 0
labels = st.integers(0, 3)


@st.composite
def episodes(draw, n_true: int = 4, n_pred: int = 4, max_len: int = 25):
    """(true, pred): 1-3 episodes of matching lengths; predicted ids drawn from an arbitrary pool."""
    lengths = draw(st.lists(st.integers(1, max_len), min_size=1, max_size=3))
    true = [np.array(draw(st.lists(st.integers(0, n_true - 1), min_size=n, max_size=n)), dtype=np.int64)
            for n in lengths]
    ids = draw(st.lists(st.integers(-50, 50), min_size=1, max_size=n_pred, unique=True))
    pred = [np.array(draw(st.lists(st.sampled_from(ids), min_size=n, max_size=n)), dtype=np.int64)
            for n in lengths]
    return true, pred


def best_agreement(true: np.ndarray, pred: np.ndarray) -> tuple[int, int]:
    """Brute force over every one-to-one matching: (most agreeing frames, how many matchings reach it)."""
    t_ids, p_ids = np.unique(true), np.unique(pred)
    counts = {(int(p), int(t)): int(np.sum((pred == p) & (true == t))) for p in p_ids for t in t_ids}
    k = min(len(t_ids), len(p_ids))
    totals = [sum(counts[int(p), int(t)] for p, t in zip(ps, ts))
              for ps in itertools.combinations(p_ids, k) for ts in itertools.permutations(t_ids, k)]
    best = max(totals)
    return best, totals.count(best)  # each (subset, assignment) pair is one distinct matching


# -- metrics ---------------------------------------------------------------------------------


@FAST
@given(episodes())
def test_scores_lie_in_their_ranges(data):
    true, pred = data
    scores = metrics.score_episodes(true, pred)
    assert set(scores) == set(metrics.METRIC_KEYS)
    assert all(0.0 <= scores[k] <= 1.0 + 1e-12 for k in BOUNDED), scores
    assert -1.0 <= scores["ari"] <= 1.0 + 1e-12, scores


@FAST
@given(episodes())
def test_identity_and_any_renaming_of_the_truth_score_one(data):
    true, _ = data
    ids = np.random.default_rng(len(true[0])).permutation(100)[:4] - 40  # arbitrary distinct ids
    for pred in (true, [ids[t] for t in true]):
        scores = metrics.score_episodes(true, pred)
        assert all(scores[k] == 1.0 for k in ("levenshtein_accuracy", "segment_levenshtein_accuracy", "accuracy"))
        assert scores["nmi"] == pytest.approx(1.0) and scores["ari"] == pytest.approx(1.0), scores


@FAST
@given(episodes(), st.permutations(range(101)))
def test_invariant_to_relabelling_the_prediction(data, perm):
    """Renaming the predicted labels (any one-to-one map) changes no score, where the best
    matching is unique (tied matchings may place the errors in other episodes)."""
    true, pred = data
    pooled_t, pooled_p = np.concatenate(true), np.concatenate(pred)
    assume(best_agreement(pooled_t, pooled_p)[1] == 1)
    rename = np.asarray(perm) - 50
    renamed = [rename[p + 50] for p in pred]
    assert metrics.score_episodes(true, renamed) == pytest.approx(metrics.score_episodes(true, pred))


@FAST
@given(episodes())
def test_matching_is_one_to_one_and_optimal(data):
    true, pred = data
    pooled_t, pooled_p = np.concatenate(true), np.concatenate(pred)
    mapping = metrics.match_labels(true, pred)
    assert set(mapping) == set(np.unique(pooled_p).tolist())  # every predicted label, once
    matched = [v for v in mapping.values() if v != metrics.UNMATCHED]
    assert len(matched) == len(set(matched)) == min(len(np.unique(pooled_t)), len(np.unique(pooled_p)))
    assert set(matched) <= set(np.unique(pooled_t).tolist())
    relabelled = metrics.apply_mapping(pooled_p, mapping)
    assert relabelled.shape == pooled_p.shape  # one label per frame
    assert int(np.sum(relabelled == pooled_t)) == best_agreement(pooled_t, pooled_p)[0]


@FAST
@given(st.lists(labels, max_size=30), st.lists(labels, max_size=30))
def test_levenshtein_accuracy_properties(a, b):
    acc = metrics.levenshtein_accuracy(a, b)
    assert 0.0 <= acc <= 1.0 and acc == metrics.levenshtein_accuracy(b, a)
    assert (acc == 1.0) == (a == b) and metrics.levenshtein_accuracy(a, a) == 1.0
    if a and len(a) == len(b):
        # An edit distance never exceeds the Hamming distance: Levenshtein forgives at least as much.
        assert acc >= metrics.accuracy(np.array(a), np.array(b)) - 1e-12


@FAST
@given(st.lists(labels, max_size=40))
def test_run_length_collapse_keeps_one_label_per_run(seq):
    x = np.array(seq, dtype=np.int64)
    runs = metrics.run_length_collapse(x)
    assert np.all(runs[1:] != runs[:-1])
    assert len(runs) == (0 if len(x) == 0 else 1 + int(np.sum(x[1:] != x[:-1])))
    np.testing.assert_array_equal(metrics.run_length_collapse(runs), runs)
    if len(x):
        assert runs[0] == x[0] and runs[-1] == x[-1]


# -- stats -----------------------------------------------------------------------------------

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def score_matrices(draw, max_runs: int = 8, max_tasks: int = 3):
    runs, tasks = draw(st.integers(1, max_runs)), draw(st.integers(1, max_tasks))
    values = draw(st.lists(finite, min_size=runs * tasks, max_size=runs * tasks))
    return np.array(values).reshape(runs, tasks)


@FAST
@given(score_matrices())
def test_iqm_lies_between_min_and_max_and_follows_affine_maps(scores):
    value = stats.iqm(scores)
    tol = 1e-9 * (1 + np.abs(scores).max())
    assert scores.min() - tol <= value <= scores.max() + tol
    assert stats.iqm(scores.ravel()[::-1]) == pytest.approx(value, abs=tol)  # order does not matter
    assert stats.iqm(2.0 * scores + 3.0) == pytest.approx(2.0 * value + 3.0, abs=3 * tol)


@FAST
@given(score_matrices(), st.sampled_from([stats.iqm, stats.mean, stats.median]), st.integers(0, 2**31))
def test_bootstrap_interval_contains_its_estimate_and_is_reproducible(scores, aggregate, seed):
    est, low, high = stats.stratified_bootstrap_ci(scores, aggregate, reps=200, seed=seed)
    tol = 1e-9 * (1 + np.abs(scores).max())
    assert est == pytest.approx(aggregate(scores), abs=tol)
    assert low <= high and low - tol <= est <= high + tol
    assert scores.min() - tol <= low and high <= scores.max() + tol
    assert stats.stratified_bootstrap_ci(scores, aggregate, reps=200, seed=seed) == (est, low, high)


@FAST
@given(score_matrices(max_runs=6, max_tasks=1), st.integers(0, 1000))
def test_bootstrap_of_a_constant_is_that_constant(scores, seed):
    constant = np.full_like(scores, float(scores.flat[0]))
    assert stats.stratified_bootstrap_ci(constant, stats.mean, reps=50, seed=seed) == pytest.approx(
        (constant.flat[0],) * 3)


@FAST
@given(score_matrices(max_tasks=1), score_matrices(max_tasks=1))
def test_probability_of_improvement_is_a_probability_and_complements(x, y):
    p, q = stats.probability_of_improvement(x, y), stats.probability_of_improvement(y, x)
    assert 0.0 <= p <= 1.0 and p + q == pytest.approx(1.0)
    assert stats.probability_of_improvement(x, x) == pytest.approx(0.5)
    assert stats.probability_of_improvement(x + 1e4, y) == 1.0
