from __future__ import annotations

import numpy as np
import pytest

from bench import metrics


def test_identity_scores_one():
    y = np.array([0, 0, 1, 1, 2, 2, 0])
    scores = metrics.score_episodes([y], [y.copy()])
    assert all(scores[k] == pytest.approx(1.0) for k in metrics.METRIC_KEYS)


def test_invariant_to_relabelling_the_prediction():
    rng = np.random.default_rng(0)
    true = [rng.integers(0, 3, 50) for _ in range(3)]
    pred = [np.where(rng.random(50) < 0.8, t, rng.integers(0, 3, 50)) for t in true]
    perm = np.array([2, 0, 1])
    assert metrics.score_episodes(true, pred) == metrics.score_episodes(true, [perm[p] for p in pred])


def test_hungarian_matching_pools_episodes_and_leaves_extra_labels_unmatched():
    true = [np.array([0, 0, 0, 1]), np.array([1, 1, 0, 0])]
    pred = [np.array([5, 5, 5, 7]), np.array([7, 7, 9, 5])]
    mapping = metrics.match_labels(true, pred)
    assert mapping == {5: 0, 7: 1, 9: metrics.UNMATCHED}
    assert metrics.apply_mapping(pred[1], mapping).tolist() == [1, 1, -1, 0]
    # 7 of 8 frames agree after matching; the unmatched label counts as an error.
    scores = metrics.score_episodes(true, pred)
    assert scores["accuracy"] == pytest.approx((1.0 + 0.75) / 2)


def test_hand_computed_levenshtein():
    # kitten -> sitting style: 2 substitutions + 1 insertion over max length 7.
    assert metrics.levenshtein_accuracy([1, 2, 3, 3, 4, 5], [6, 2, 3, 3, 2, 5, 7]) == pytest.approx(1 - 3 / 7)
    assert metrics.levenshtein_accuracy([], []) == 1.0
    assert metrics.run_length_collapse(np.array([0, 0, 1, 1, 0])).tolist() == [0, 1, 0]
    assert metrics.segment_levenshtein_accuracy([0, 0, 1, 1, 0], [0, 1, 1, 1, 1]) == pytest.approx(1 - 1 / 3)


def test_lag_is_forgiven_by_levenshtein_but_not_by_framewise_accuracy():
    true = np.tile(np.repeat([0, 1], 5), 10)  # 20 switches in 100 steps
    lagged = np.concatenate([[0], true[:-1]])  # every switch detected one step late
    assert metrics.accuracy(true, lagged) == pytest.approx(1 - 19 / 100)
    assert metrics.levenshtein_accuracy(true, lagged) == pytest.approx(1 - 2 / 100)
    assert metrics.segment_levenshtein_accuracy(true, lagged) == 1.0


def test_nmi_and_ari_bounds():
    true = np.array([0, 0, 1, 1])
    assert metrics.nmi(true, np.array([3, 3, 4, 4])) == pytest.approx(1.0)
    assert metrics.ari(true, np.array([0, 1, 0, 1])) < 0.01


def test_contingency_counts_frames():
    counts, true_ids, pred_ids = metrics.contingency(np.array([0, 0, 1, 2]), np.array([5, 6, 6, 6]))
    assert true_ids.tolist() == [0, 1, 2] and pred_ids.tolist() == [5, 6]
    assert counts.tolist() == [[1, 1], [0, 1], [0, 1]] and counts.dtype.kind == "i"
    with pytest.raises(ValueError, match=r"differ in shape: \(3,\) vs \(4,\)"):
        metrics.contingency(np.zeros(3, int), np.zeros(4, int))


def test_apply_mapping_edge_cases():
    assert metrics.apply_mapping(np.array([3, 4, 3]), {3: 0}).tolist() == [0, metrics.UNMATCHED, 0]  # 4 absent
    empty = metrics.apply_mapping(np.array([], dtype=np.int64), {})
    assert empty.shape == (0,) and empty.dtype == np.int64
    assert metrics.accuracy(np.array([]), np.array([])) == 1.0


@pytest.mark.parametrize("true, pred, message", [
    ([np.zeros(3, int), np.zeros(3, int)], [np.zeros(3, int)], "^need the same, non-zero number of true and predicted"),
    ([], [], "^need the same, non-zero number of true and predicted episodes$"),
    ([np.zeros(3, int)], [np.zeros(4, int)], "^an episode has 3 true labels but 4 predictions$"),
])
def test_score_episodes_rejects_mismatched_input(true, pred, message):
    with pytest.raises(ValueError, match=message):
        metrics.score_episodes(true, pred)
