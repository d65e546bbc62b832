"""Mode-identification metrics: pure functions on integer label sequences.

Predicted labels are arbitrary ids, so they are first mapped to true labels with the Hungarian
algorithm on the contingency matrix pooled over all test frames of a run (one mapping per run).
Predicted labels left unmatched (more clusters than true modes) map to -1 and count as errors.

A run reports two families (``score_episodes``), both under that one mapping:

- per episode (``EPISODE_METRIC_KEYS``), the mean over test episodes of: Levenshtein accuracy of
  the framewise and of the run-length-collapsed sequences, framewise accuracy, NMI, ARI and
  weighted F1 (per-mode F1 averaged with the modes' frame counts as weights, scikit-learn's
  ``f1_score(average="weighted")``), each on the matched labels;
- pooled (``POOLED_METRIC_KEYS``, prefix ``pooled_``): accuracy, NMI, ARI and weighted F1 on all
  test frames concatenated, the protocol of REDSDS (Ansari et al. 2021,
  ``evaluate_segmentation``). Pooled NMI and ARI read the raw predicted labels as REDSDS does
  (they need no matching; they equal the matched ones unless there are more predicted labels
  than true modes, where matching merges the surplus into -1).

The two differ when episodes differ in length or difficulty: a pooled score weights each frame
equally, a per-episode mean each episode; and NMI/ARI of one short episode that stays in one mode
say little (scikit-learn scores two constant labellings 1.0), while pooled they see every mode.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from rapidfuzz.distance import Levenshtein
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import adjusted_rand_score, f1_score, normalized_mutual_info_score

UNMATCHED = -1
EPISODE_METRIC_KEYS = ("levenshtein_accuracy", "segment_levenshtein_accuracy", "accuracy", "nmi", "ari",
                       "weighted_f1")
POOLED_METRIC_KEYS = ("pooled_accuracy", "pooled_nmi", "pooled_ari", "pooled_weighted_f1")
METRIC_KEYS = (*EPISODE_METRIC_KEYS, *POOLED_METRIC_KEYS)  # every modes run reports all of these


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


def weighted_f1(true: np.ndarray, pred: np.ndarray) -> float:
    """F1 of each true label, averaged with the labels' frame counts as weights, on (already
    matched) label sequences (N,), (N,) -> float; scikit-learn's ``f1_score(average="weighted")``.
    A true label never predicted scores 0; a predicted label that is no true label (``UNMATCHED``)
    has no weight of its own but lowers the recall of the labels it took frames from."""
    true, pred = np.asarray(true), np.asarray(pred)
    if len(true) == 0:
        return 1.0
    return float(f1_score(true, pred, labels=np.unique(true), average="weighted", zero_division=0))


def score_pooled(true: np.ndarray, pred: np.ndarray, matched: np.ndarray) -> dict[str, float]:
    """The pooled metrics (``POOLED_METRIC_KEYS``) of all frames of a run.

    Args:
        true: (N,) int ground truth of every test frame, episodes concatenated.
        pred: (N,) int raw predictions (for NMI and ARI, as REDSDS computes them).
        matched: (N,) int predictions under the run's label mapping.
    """
    true, pred, matched = np.asarray(true), np.asarray(pred), np.asarray(matched)
    # The raw partition under canonical ids: a matched label's true label, and for each unmatched
    # one its own id above the true labels (by first appearance). NMI and ARI are those of the raw
    # labels, but with no float rounding that depends on the ids a method happened to use.
    partition = matched.copy()
    surplus = matched == UNMATCHED
    if surplus.any():
        _, first, inverse = np.unique(pred[surplus], return_index=True, return_inverse=True)
        partition[surplus] = int(max(true.max(), 0)) + 1 + np.argsort(np.argsort(first))[inverse.reshape(-1)]
    return {"pooled_accuracy": accuracy(true, matched), "pooled_nmi": nmi(true, partition),
            "pooled_ari": ari(true, partition), "pooled_weighted_f1": weighted_f1(true, matched)}


def score_episodes(true: Sequence[np.ndarray], pred: Sequence[np.ndarray],
                   mapping: dict[int, int] | None = None) -> dict[str, float]:
    """A run's mode metrics: one label mapping pooled over all episodes, then the mean over
    episodes of each per-episode metric, and the pooled metrics of all frames (module docstring).

    Args:
        true: per-episode ground-truth label arrays, each (T_i,).
        pred: per-episode predicted label arrays, each (T_i,).
        mapping: the predicted -> true mapping to use (default: matched on these episodes), e.g.
            the whole run's when scoring a subset of its episodes.
    Returns:
        {metric: value} for ``METRIC_KEYS``: ``EPISODE_METRIC_KEYS`` as means over episodes,
        ``POOLED_METRIC_KEYS`` over the pooled frames.
    """
    if len(true) != len(pred) or not true:
        raise ValueError("need the same, non-zero number of true and predicted episodes")
    for t, p in zip(true, pred):
        if len(t) != len(p):
            raise ValueError(f"an episode has {len(t)} true labels but {len(p)} predictions")
    mapping = match_labels(true, pred) if mapping is None else mapping
    matched = [apply_mapping(p, mapping) for p in pred]
    fns = {
        "levenshtein_accuracy": levenshtein_accuracy,
        "segment_levenshtein_accuracy": segment_levenshtein_accuracy,
        "accuracy": accuracy,
        "nmi": nmi,
        "ari": ari,
        "weighted_f1": weighted_f1,
    }
    scores = {name: float(np.mean([fn(t, m) for t, m in zip(true, matched)])) for name, fn in fns.items()}
    return scores | score_pooled(np.concatenate(true), np.concatenate(pred), np.concatenate(matched))


def score_groups(true: Sequence[np.ndarray], pred: Sequence[np.ndarray], groups: Sequence[int]) -> dict[int, dict]:
    """Per-group metrics of a run (e.g. per agent of a multi-agent env: ``groups[i]`` is episode
    i's agent), each under the run's one label mapping, so a group is scored with the labels the
    method used for all of them."""
    mapping = match_labels(true, pred)
    out = {}
    for g in sorted(set(int(v) for v in groups)):
        idx = [i for i, v in enumerate(groups) if int(v) == g]
        out[g] = score_episodes([true[i] for i in idx], [pred[i] for i in idx], mapping)
    return out


SWITCH_DISTANCE_EDGES = (10, 50, 200)


def switch_distance(true: np.ndarray) -> np.ndarray:
    """(T,) labels -> (T,) steps from each frame to the nearest true switch of its episode (the two
    frames either side of a switch are at 0); episodes without a switch: ``T`` for every frame."""
    true = np.asarray(true)
    switches = np.flatnonzero(true[1:] != true[:-1]) + 0.5  # between frame s and s + 1
    if len(switches) == 0:
        return np.full(len(true), len(true), dtype=np.int64)
    dist = np.abs(np.arange(len(true))[:, None] - switches[None, :]).min(axis=1)
    return (dist - 0.5).astype(np.int64)


def errors_by_switch_distance(true: Sequence[np.ndarray], matched: Sequence[np.ndarray],
                              edges: Sequence[int] = SWITCH_DISTANCE_EDGES) -> dict[str, dict[str, float]]:
    """Where a run's errors lie: matched predictions' frames binned by their distance to the
    nearest true switch (``switch_distance``; bins ``[0, e1)``, ``[e1, e2)``, ..., ``[e_last, inf)``,
    the last holding episodes without a switch). Per bin: ``frames`` (its share of all frames),
    ``error_rate`` (within the bin) and ``errors`` (its share of all errors). Errors in the first bins
    are switches placed early or late; errors far from any switch are stretches given the wrong mode.
    A diagnosis for ``info``, not a leaderboard metric."""
    dist = np.concatenate([switch_distance(t) for t in true])
    wrong = np.concatenate([np.asarray(t) != np.asarray(m) for t, m in zip(true, matched, strict=True)])
    bounds = [0, *edges, np.inf]
    out = {}
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        sel = (dist >= lo) & (dist < hi)
        name = f"{lo}-{int(hi) - 1}" if np.isfinite(hi) else f"{lo}+"
        out[name] = {"frames": float(sel.mean()) if len(sel) else 0.0,
                     "error_rate": float(wrong[sel].mean()) if sel.any() else 0.0,
                     "errors": float(wrong[sel].sum() / wrong.sum()) if wrong.any() else 0.0}
    return out
