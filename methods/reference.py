"""Reference methods that bound the leaderboard: the oracle (1.0) and sticky random labels."""

from __future__ import annotations

import numpy as np

from bench.episode import Episode, ModeDataset
from methods.base import ModeMethod


class OracleModes(ModeMethod):
    """Returns the ground-truth mode of every transition (the harness hands it labels)."""

    param_constraints = {"n_modes": (None, "[1, inf)")}

    def __init__(self, n_modes: int | None = None, seed: int = 0):
        self.n_modes = n_modes
        self.seed = seed

    def fit(self, dataset: ModeDataset) -> OracleModes:
        self.n_modes_ = self._resolved_n_modes(dataset)
        return self

    def predict_modes(self, episode: Episode) -> np.ndarray:
        return np.asarray(episode.transition_modes, dtype=np.int64)


class RandomModes(ModeMethod):
    """Labels from a sticky Markov chain over ``n_modes`` labels.

    Each step keeps the previous label with probability ``stickiness`` and otherwise draws one
    uniformly, so segments have a realistic length (mean 1 / (1 - stickiness) steps) and the
    baseline is not trivially bad at segment-level metrics.
    """

    param_constraints = {"n_modes": (None, "[1, inf)"), "stickiness": "[0, 1)"}

    def __init__(self, n_modes: int | None = None, stickiness: float = 0.95, seed: int = 0):
        self.n_modes = n_modes
        self.stickiness = stickiness
        self.seed = seed

    def fit(self, dataset: ModeDataset) -> RandomModes:
        if not 0.0 <= self.stickiness < 1.0:
            raise ValueError(f"stickiness must lie in [0, 1), got {self.stickiness}")
        self.n_modes_ = self._resolved_n_modes(dataset)
        self.rng_ = np.random.default_rng(self.seed)
        return self

    def predict_modes(self, episode: Episode) -> np.ndarray:
        n = len(episode)
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        switch = self.rng_.random(n) >= self.stickiness
        draws = self.rng_.integers(0, self.n_modes_, n)
        labels = np.empty(n, dtype=np.int64)
        current = int(draws[0])
        for t in range(n):
            if t == 0 or switch[t]:
                current = int(draws[t])
            labels[t] = current
        return labels
