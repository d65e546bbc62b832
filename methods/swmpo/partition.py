"""Stage 2, partition: k-means on the soft modes z gives each offline transition a symbolic mode.

scikit-learn ``KMeans`` with k-means++ seeding, ``n_init`` restarts and ``random_state=seed``, so
the partition is a deterministic function of (z, k, seed). z is clustered as it comes out of the
encoder, not rescaled: the KL bottleneck shrinks uninformative dimensions towards a constant, and
standardising them would blow their noise back up.

``n_modes="auto"`` (option) picks k in ``candidates`` by the silhouette score of the k-means
partition on a random subsample of z.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.cluster import KMeans
from sklearn.metrics import silhouette_score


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
