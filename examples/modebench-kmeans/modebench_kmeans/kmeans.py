"""k-means modes: cluster every transition's standardised [o, a, o' - o] into ``n_modes`` groups.

A memoryless baseline: each step is labelled on its own, with no temporal smoothing.
"""

from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans

from bench.episode import Episode, ModeDataset, transition_features
from methods.base import ModeMethod


class KMeansModes(ModeMethod):
    """k-means on standardised [o, a, o' - o] (example plugin)."""

    param_constraints = {"n_modes": (None, "[1, inf)"), "n_init": "[1, inf)"}

    def __init__(self, n_modes: int | None = None, n_init: int = 4, seed: int = 0):
        self.n_modes = n_modes
        self.n_init = n_init
        self.seed = seed

    def fit(self, dataset: ModeDataset) -> KMeansModes:
        x = transition_features(dataset.offline)
        self.mean_, self.scale_ = x.mean(axis=0), x.std(axis=0) + 1e-8
        self.kmeans_ = KMeans(self._resolved_n_modes(dataset), n_init=self.n_init, random_state=self.seed)
        self.kmeans_.fit((x - self.mean_) / self.scale_)
        return self

    def predict_modes(self, episode: Episode) -> np.ndarray:
        if len(episode) == 0:
            return np.zeros(0, dtype=np.int64)
        x = transition_features([episode])
        return self.kmeans_.predict((x - self.mean_) / self.scale_).astype(np.int64)
