"""Mode-identification metrics: pure functions on integer label sequences.

Predicted labels are arbitrary ids, so they are first mapped to true labels with the Hungarian
algorithm on the contingency matrix pooled over all test frames of a run (one mapping per run).
Predicted labels left unmatched (more clusters than true modes) map to -1 and count as errors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from rapidfuzz.distance import Levenshtein
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

UNMATCHED = -1
METRIC_KEYS = ("levenshtein_accuracy", "segment_levenshtein_accuracy", "accuracy", "nmi", "ari")


def contingency(true: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Counts C[i, j] of frames with true label true_ids[i] and predicted label pred_ids[j].

    Args:
        true: (N,) int.
        pred: (N,) int.
    Returns:
        (C of shape (n_true, n_pred), true_ids (n_true,), pred_ids (n_pred,)).
    """
    true, pred = np.asarray(true), np.asarray(pred)
    if true.shape != pred.shape:
        raise ValueError(f"label sequences differ in shape: {true.shape} vs {pred.shape}")
    true_ids, ti = np.unique(true, return_inverse=True)
    pred_ids, pi = np.unique(pred, return_inverse=True)
    counts = np.zeros((len(true_ids), len(pred_ids)), dtype=np.int64)
    np.add.at(counts, (ti, pi), 1)
    return counts, true_ids, pred_ids


def match_labels(true: np.ndarray | Sequence[np.ndarray], pred: np.ndarray | Sequence[np.ndarray]) -> dict[int, int]:
    """Hungarian mapping predicted label -> true label maximising agreeing frames.

    Args:
        true: (N,) int, or a list of per-episode (T_i,) arrays (pooled).
        pred: same shape(s) as ``true``.
    Returns:
        {pred_label: true_label}; predicted labels without a partner map to ``UNMATCHED``.
    """
    if not isinstance(true, np.ndarray):
        true, pred = np.concatenate(list(true)), np.concatenate(list(pred))
    counts, true_ids, pred_ids = contingency(true, pred)
    rows, cols = linear_sum_assignment(counts, maximize=True)
    mapping = {int(p): UNMATCHED for p in pred_ids}
    mapping.update({int(pred_ids[c]): int(true_ids[r]) for r, c in zip(rows, cols)})
    return mapping


def apply_mapping(pred: np.ndarray, mapping: dict[int, int]) -> np.ndarray:
    """Relabel (N,) predictions; labels absent from ``mapping`` become ``UNMATCHED``."""
    return np.array([mapping.get(int(p), UNMATCHED) for p in np.asarray(pred)], dtype=np.int64)


def run_length_collapse(labels: np.ndarray) -> np.ndarray:
    """(N,) -> (S,) the label of each maximal run: [0, 0, 1, 1, 0] -> [0, 1, 0]."""
    labels = np.asarray(labels)
    if len(labels) == 0:
        return labels
    keep = np.concatenate([[True], labels[1:] != labels[:-1]])
    return labels[keep]


def levenshtein_accuracy(true: np.ndarray, pred: np.ndarray) -> float:
    """1 - edit distance / max(len(true), len(pred)) on (already matched) label sequences."""
    true, pred = list(map(int, true)), list(map(int, pred))
    longest = max(len(true), len(pred))
    if longest == 0:
        return 1.0
    return 1.0 - Levenshtein.distance(true, pred) / longest


def segment_levenshtein_accuracy(true: np.ndarray, pred: np.ndarray) -> float:
    """Levenshtein accuracy of the run-length-collapsed sequences (the order of modes visited)."""
    return levenshtein_accuracy(run_length_collapse(true), run_length_collapse(pred))


def accuracy(true: np.ndarray, pred: np.ndarray) -> float:
    """Framewise share of equal labels, (N,), (N,) -> float."""
    true, pred = np.asarray(true), np.asarray(pred)
    return float(np.mean(true == pred)) if len(true) else 1.0


def nmi(true: np.ndarray, pred: np.ndarray) -> float:
    """Normalised mutual information (invariant to relabelling; no matching needed)."""
    return float(normalized_mutual_info_score(true, pred))


def ari(true: np.ndarray, pred: np.ndarray) -> float:
    """Adjusted Rand index (invariant to relabelling; no matching needed)."""
    return float(adjusted_rand_score(true, pred))


def score_episodes(true: Sequence[np.ndarray], pred: Sequence[np.ndarray]) -> dict[str, float]:
    """A run's mode metrics: one label mapping pooled over all episodes, then the mean over
    episodes of each metric.

    Args:
        true: per-episode ground-truth label arrays, each (T_i,).
        pred: per-episode predicted label arrays, each (T_i,).
    Returns:
        {metric: mean over episodes} for ``METRIC_KEYS``.
    """
    if len(true) != len(pred) or not true:
        raise ValueError("need the same, non-zero number of true and predicted episodes")
    for t, p in zip(true, pred):
        if len(t) != len(p):
            raise ValueError(f"an episode has {len(t)} true labels but {len(p)} predictions")
    mapping = match_labels(true, pred)
    matched = [apply_mapping(p, mapping) for p in pred]
    fns = {
        "levenshtein_accuracy": levenshtein_accuracy,
        "segment_levenshtein_accuracy": segment_levenshtein_accuracy,
        "accuracy": accuracy,
        "nmi": nmi,
        "ari": ari,
    }
    return {name: float(np.mean([fn(t, m) for t, m in zip(true, matched)])) for name, fn in fns.items()}
