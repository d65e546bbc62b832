"""supervised: the ceiling reference, a classifier trained on the labelled offline transitions.

It is the only non-oracle method handed training labels (``MethodSpec.train_labels``): the
offline episodes keep their modes, the active budget and the test episodes do not. It labels
each test transition from [o_t, a_t, o_{t+1} - o_t] alone, with one of ``bench.diagnostics``'
classifiers: ``classifier="qda"``, ``"forest"``, or ``"best"`` (default), the one of higher
leave-one-offline-variant-out accuracy (no test labels are read to choose). Its score bounds what
a method that identifies modes from single transitions can reach on an env, as ``random`` is the
floor.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.base import clone

from bench.diagnostics import mode_classifiers
from bench.episode import Episode, ModeDataset, transition_features
from methods.base import ModeMethod

CLASSIFIERS = ("best", "qda", "forest")


class SupervisedModes(ModeMethod):
    """A supervised per-transition mode classifier (reference ceiling)."""

    def __init__(self, n_modes: int | None = None, classifier: str = "best", seed: int = 0):
        self.n_modes = n_modes
        self.classifier = classifier
        self.seed = seed

    def fit(self, dataset: ModeDataset) -> SupervisedModes:
        if self.classifier not in CLASSIFIERS:
            raise ValueError(f"classifier must be one of {CLASSIFIERS}, got {self.classifier!r}")
        episodes = dataset.offline
        x = transition_features(episodes)
        y = np.concatenate([ep.transition_modes for ep in episodes])
        candidates = mode_classifiers(self.seed)
        self.validation_ = {}
        if self.classifier == "best":
            groups = np.concatenate([[ep.variant] * len(ep) for ep in episodes])
            self.validation_ = {name: _leave_one_variant_out(clf, x, y, groups) for name, clf in candidates.items()}
            name = max(self.validation_, key=self.validation_.get)
        else:
            name = self.classifier
        self.chosen_ = name
        self.model_ = clone(candidates[name]).fit(x, y)  # "best" never picks a QDA that could not fit
        return self

    def predict_modes(self, episode: Episode) -> np.ndarray:
        if len(episode) == 0:
            return np.zeros(0, dtype=np.int64)
        return self.model_.predict(transition_features([episode])).astype(np.int64)

    def run_info(self) -> dict[str, Any]:
        return {"classifier": self.chosen_, "validation_accuracy": self.validation_}


def _leave_one_variant_out(clf: Any, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> float:
    """Mean accuracy on each offline variant of the classifier fitted on the others."""
    scores = []
    for g in np.unique(groups):
        test = groups == g
        if len(np.unique(y[~test])) < 2:
            continue
        try:
            fitted = clone(clf).fit(x[~test], y[~test])
        except np.linalg.LinAlgError:  # QDA: a class with fewer transitions than features
            return 0.0
        scores.append(float(np.mean(fitted.predict(x[test]) == y[test])))
    return float(np.mean(scores)) if scores else 0.0
