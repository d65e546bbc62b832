"""Stage 2, partition: k-means on the soft modes z gives each offline transition a symbolic mode.

scikit-learn ``KMeans`` with k-means++ seeding, ``n_init`` restarts and ``random_state=seed``, so
the partition is a deterministic function of (z, k, seed). z is clustered as it comes out of the
encoder, not rescaled: the KL bottleneck shrinks uninformative dimensions towards a constant, and
standardising them would blow their noise back up.

``n_modes="auto"`` (option) picks k in ``candidates`` by the silhouette score of the k-means
partition on a random subsample of z.

Stage 1 (``mode_inference.eq1_points``, or ``residual.residual_points`` with
``partition_input="residual"``) hands this stage a ``PartitionInput``: the points to cluster and
the offline transition each one labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from sklearn.cluster import KMeans
from sklearn.metrics import silhouette_score

if TYPE_CHECKING:
    from methods.swmpo.mode_inference import ModeInferenceResult


@dataclass
class PartitionInput:
    """What stage 1 produced for k-means.

    Attributes:
        points: (P, d) the rows k-means clusters.
        rows: (P,) the offline transition each point labels.
        eq1: the trained Eq. 1 model and its losses, where stage 1 trained one (else None).
        eq1_steps: the Adam steps Eq. 1 trained for (0 where it trained none).
    """

    points: np.ndarray
    rows: np.ndarray
    eq1: ModeInferenceResult | None
    eq1_steps: int


@dataclass
class Partition:
    """Stage 2: k and a mode per offline transition; ``auto_scores`` the silhouette per candidate k
    (``n_modes="auto"``, else None)."""

    k: int
    labels: np.ndarray
    auto_scores: dict[int, float] | None


def kmeans_modes(z: np.ndarray, k: int, seed: int = 0, n_init: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Cluster (N, z_dim) soft modes into k modes.

    Returns:
        labels (N,) int in [0, k) and centres (k, z_dim).
    """
    km = KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(z)
    return km.labels_.astype(np.int64), km.cluster_centers_


def choose_n_modes(z: np.ndarray, candidates: Sequence[int] = (2, 3, 4, 5, 6), seed: int = 0,
                   sample: int = 5000) -> tuple[int, dict[int, float]]:
    """The k of highest silhouette score among ``candidates``, and every candidate's score."""
    rng = np.random.default_rng(seed)
    sub = z[rng.choice(len(z), size=min(sample, len(z)), replace=False)]
    scores = {}
    for k in candidates:
        if k >= len(sub):
            continue
        labels, _ = kmeans_modes(sub, k, seed, n_init=3)
        scores[int(k)] = float(silhouette_score(sub, labels)) if len(np.unique(labels)) > 1 else -1.0
    return max(scores, key=scores.get), scores


def kmeans_partition(points: PartitionInput, n_modes: int | str | None, candidates: Sequence[int],
                     dataset_n_modes: int, starts: np.ndarray, seed: int) -> Partition:
    """k-means on the points, with k = ``n_modes`` (None: ``dataset_n_modes``; ``"auto"``: by
    silhouette among ``candidates``), as a label per offline transition (``transition_labels``)."""
    auto_scores = None
    if n_modes == "auto":
        k, auto_scores = choose_n_modes(points.points, candidates, seed)
    else:
        k = int(n_modes) if n_modes is not None else int(dataset_n_modes)
    cluster, _ = kmeans_modes(points.points, k, seed)
    return Partition(k, transition_labels(cluster, points.rows, starts), auto_scores)


def transition_labels(cluster: np.ndarray, rows: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """(P,) point labels -> (N,) a label per transition (``starts`` as ``Transitions.starts``). An
    episode's first transition without a point (Eq. 1's z of t - 1 labels t) takes its successor's."""
    labels = np.zeros(int(starts[-1]), dtype=np.int64)
    labels[rows] = cluster
    firsts, ends = starts[:-1], starts[1:]
    bare = (ends > firsts) & ~np.isin(firsts, rows)
    labels[firsts[bare]] = labels[np.minimum(firsts + 1, ends - 1)[bare]]
    return labels
