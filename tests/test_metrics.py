from __future__ import annotations

import warnings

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


# -- weighted F1 and the pooled (REDSDS) metrics ------------------------------------------------


def test_weighted_f1_hand_computed():
    # Per label: 0 has P 1, R 2/3, F1 0.8 (3 frames); 1 has P 2/3, R 1, F1 0.8 (2); 2 is exact (1).
    true, pred = np.array([0, 0, 0, 1, 1, 2]), np.array([0, 0, 1, 1, 1, 2])
    assert metrics.weighted_f1(true, pred) == pytest.approx((3 * 0.8 + 2 * 0.8 + 1 * 1.0) / 6)
    # Not accuracy: always predicting the majority label scores accuracy 0.8 but F1 4/5 * 8/9.
    majority = np.array([0, 0, 0, 0, 1]), np.zeros(5, int)
    assert metrics.accuracy(*majority) == pytest.approx(0.8)
    assert metrics.weighted_f1(*majority) == pytest.approx(4 / 5 * 8 / 9)
    assert metrics.weighted_f1(np.array([]), np.array([])) == 1.0


def test_weighted_f1_after_matching_is_invariant_to_relabelling():
    true, pred = np.array([0, 0, 0, 1, 1, 2]), np.array([0, 0, 1, 1, 1, 2])
    renamed = np.array([7, 3, 5])[pred]
    for p in (pred, renamed):
        assert metrics.score_episodes([true], [p])["weighted_f1"] == pytest.approx(5 / 6)
        assert metrics.score_episodes([true], [p])["pooled_weighted_f1"] == pytest.approx(5 / 6)


def test_weighted_f1_unmatched_and_never_predicted_labels_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no UndefinedMetricWarning for 0/0 precision or recall
        # 9 is left unmatched (-1): label 1 keeps P 1 but has R 2/3 -> F1 0.8; label 0 is exact.
        scores = metrics.score_episodes([np.array([0, 0, 1, 1, 1])], [np.array([5, 5, 7, 7, 9])])
        assert scores["weighted_f1"] == pytest.approx((2 * 1.0 + 3 * 0.8) / 5)
        # Label 1 is never predicted: its F1 is 0; label 0 has P 3/4, R 1 -> F1 6/7.
        assert metrics.weighted_f1(np.array([0, 0, 0, 1]), np.array([0, 0, 0, 0])) == pytest.approx(3 * 6 / 7 / 4)


def test_weighted_f1_matches_sklearn_with_the_unmatched_label_included():
    from sklearn.metrics import f1_score

    rng = np.random.default_rng(1)
    true = rng.integers(0, 3, 200)
    pred = np.where(rng.random(200) < 0.7, true, rng.integers(-1, 3, 200))  # -1: unmatched frames
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # sklearn warns that label -1's recall is 0/0; its weight is 0
        expected = f1_score(true, pred, average="weighted")  # REDSDS's call
    assert metrics.weighted_f1(true, pred) == pytest.approx(expected)


def test_pooled_metrics_hand_computed_and_differ_from_the_episode_means():
    # Episode 1: 2 frames, both right; episode 2: 8 frames, 4 right (one mapping: identity).
    true = [np.array([0, 1]), np.array([0, 0, 0, 0, 1, 1, 1, 1])]
    pred = [np.array([0, 1]), np.array([0, 0, 1, 1, 1, 1, 0, 0])]
    scores = metrics.score_episodes(true, pred)
    assert scores["accuracy"] == pytest.approx((1.0 + 0.5) / 2)
    assert scores["pooled_accuracy"] == pytest.approx(6 / 10)
    pooled_t, pooled_p = np.concatenate(true), np.concatenate(pred)
    # Pooled: 0 -> P 3/5, R 3/5; 1 -> P 3/5, R 3/5 (5 frames each), so weighted F1 = 0.6.
    assert scores["pooled_weighted_f1"] == pytest.approx(0.6)
    assert scores["weighted_f1"] == pytest.approx((1.0 + 0.5) / 2)
    # Pooled NMI/ARI are those of the concatenated frames, not the mean of episodes' (1.0 and 0.0).
    assert scores["pooled_nmi"] == pytest.approx(metrics.nmi(pooled_t, pooled_p))
    assert scores["pooled_ari"] == pytest.approx(metrics.ari(pooled_t, pooled_p))
    assert scores["nmi"] == pytest.approx((1.0 + metrics.nmi(true[1], pred[1])) / 2)
    assert abs(scores["pooled_nmi"] - scores["nmi"]) > 0.1 and abs(scores["pooled_ari"] - scores["ari"]) > 0.1


def test_pooled_scores_use_one_mapping_for_all_frames():
    # Per episode, the best map would swap episode 2's labels; the run's one mapping does not.
    true = [np.array([0, 0, 0, 0, 1, 1]), np.array([0, 0, 1, 1])]
    pred = [np.array([0, 0, 0, 0, 1, 1]), np.array([1, 1, 0, 0])]
    scores = metrics.score_episodes(true, pred)
    assert scores["pooled_accuracy"] == pytest.approx(6 / 10) and scores["accuracy"] == pytest.approx(0.5)
    assert scores["pooled_weighted_f1"] < 1.0 and scores["weighted_f1"] == pytest.approx(0.5)
    # NMI and ARI need no mapping: episode 2 is a perfect relabelling on its own.
    assert scores["nmi"] == pytest.approx(1.0) and scores["ari"] == pytest.approx(1.0)


def test_pooled_nmi_and_ari_read_the_raw_labels_like_redsds():
    # Four predicted clusters for two modes: matching merges the two surplus clusters (5, 7) into
    # -1, which pooled NMI/ARI (computed on the raw labels, as REDSDS does) do not.
    true = [np.array([0, 0, 0, 0, 1, 1, 1, 1])]
    pred = [np.array([4, 4, 4, 5, 6, 6, 6, 7])]
    merged = metrics.apply_mapping(pred[0], metrics.match_labels(true, pred))
    assert merged.tolist() == [0, 0, 0, -1, 1, 1, 1, -1]
    scores = metrics.score_episodes(true, pred)
    assert scores["pooled_nmi"] == pytest.approx(metrics.nmi(true[0], pred[0]))
    assert scores["pooled_ari"] == pytest.approx(metrics.ari(true[0], pred[0]))
    assert scores["pooled_nmi"] != pytest.approx(metrics.nmi(true[0], merged))
    assert scores["pooled_ari"] != pytest.approx(metrics.ari(true[0], merged))
    assert scores["pooled_accuracy"] == pytest.approx(6 / 8) and scores["accuracy"] == pytest.approx(6 / 8)


def test_a_renamed_truth_scores_exactly_one_pooled():
    # Exactly, not approximately: the oracle's record must read 1.0 (tests/test_harness.py).
    true = [np.array([2, 2, 0, 0, 1]), np.array([1, 1, 1, 0, 2, 2])]
    for pred in (true, [np.array([9, 4, 6])[t] for t in true]):
        scores = metrics.score_episodes(true, pred)
        assert all(scores[k] == 1.0 for k in metrics.POOLED_METRIC_KEYS), scores


def test_pooled_keys_are_reported_and_bounded():
    rng = np.random.default_rng(0)
    true = [rng.integers(0, 3, n) for n in (10, 50, 120)]
    pred = [np.where(rng.random(len(t)) < 0.6, t, rng.integers(0, 4, len(t))) for t in true]
    scores = metrics.score_episodes(true, pred)
    assert set(scores) == set(metrics.METRIC_KEYS) == set(metrics.EPISODE_METRIC_KEYS) | set(metrics.POOLED_METRIC_KEYS)
    assert all(0.0 <= scores[k] <= 1.0 for k in metrics.METRIC_KEYS if not k.endswith("ari"))
    assert metrics.score_episodes(true, [np.array([3, 1, 0, 2])[p] for p in pred]) == pytest.approx(scores)


def test_per_group_scores_use_the_runs_one_mapping():
    """Agent 1 alone would be matched 1 -> 0 (perfect), but the run's mapping (from both agents'
    frames, dominated by agent 0) maps 1 -> 1, so agent 1 scores 0 under it."""
    from bench.metrics import score_episodes, score_groups

    true = [np.array([0, 0, 0, 0, 1, 1]), np.array([0, 0, 0])]
    pred = [np.array([0, 0, 0, 0, 1, 1]), np.array([1, 1, 1])]
    scores = score_groups(true, pred, [0, 1])
    assert scores[0]["accuracy"] == 1.0 and scores[1]["accuracy"] == 0.0
    assert score_episodes(true[1:], pred[1:])["accuracy"] == 1.0  # its own mapping would differ


def test_switch_distance_counts_steps_to_the_nearest_switch_in_the_episode():
    assert metrics.switch_distance(np.array([0, 0, 0, 1, 1, 0])).tolist() == [2, 1, 0, 0, 0, 0]
    assert metrics.switch_distance(np.array([1, 1, 1])).tolist() == [3, 3, 3]


def test_errors_by_switch_distance_separates_a_late_switch_from_a_wrong_stretch():
    """A switch placed 20 steps late puts its errors within 20 steps of the true switch; a wrong
    stretch in an episode without switches puts them in the last bin."""
    true = [np.repeat([0, 1], 100), np.zeros(300, dtype=np.int64)]
    late = true[0].copy()
    late[100:120] = 0
    stretch = true[1].copy()
    stretch[100:130] = 1
    out = metrics.errors_by_switch_distance(true, [late, stretch])
    assert list(out) == ["0-9", "10-49", "50-199", "200+"]
    assert out["0-9"]["errors"] == pytest.approx(10 / 50) and out["10-49"]["errors"] == pytest.approx(10 / 50)
    assert out["200+"]["errors"] == pytest.approx(30 / 50) and out["200+"]["error_rate"] == pytest.approx(30 / 300)
    assert out["50-199"]["errors"] == 0.0
    assert sum(b["frames"] for b in out.values()) == pytest.approx(1.0)
    assert out["0-9"]["frames"] == pytest.approx(20 / 500)
    perfect = metrics.errors_by_switch_distance(true, true)
    assert all(b["errors"] == 0.0 and b["error_rate"] == 0.0 for b in perfect.values())
