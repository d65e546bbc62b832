"""supervised: the ceiling reference, a classifier trained on the labelled offline transitions.

It is the only non-oracle method handed training labels (``MethodSpec.train_labels``): the
offline episodes keep their modes, the active budget and the test episodes do not. It labels
each test transition from [o_t, a_t, o_{t+1} - o_t] alone, with one of ``bench.diagnostics``'
classifiers: ``classifier="qda"``, ``"forest"``, or ``"best"`` (default), the one of higher
leave-one-offline-variant-out accuracy (no test labels are read to choose). Its score bounds what
a method that identifies modes from single transitions can reach on an env, as ``random`` is the
floor.

``decode="viterbi"`` (choice; default ``"independent"``, one label per transition) reads the
sequence too: the classifier's posteriors divided by the training class shares (scaled
likelihoods) are decoded per episode by a sticky chain whose switch rate is that of the labelled
offline episodes, so it bounds methods that decode whole episodes (hmm, swmpo's Viterbi) rather
than single transitions. Per-transition labels can fall below such methods where single
transitions are ambiguous but stays are long (three-mode, quick: 0.739 vs hmm's 0.755).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.base import clone

from bench.diagnostics import mode_classifiers
from bench.episode import Episode, ModeDataset, transition_features
from methods.base import ModeMethod
from methods.swmpo.decoding import switch_rate, viterbi

CLASSIFIERS = ("best", "qda", "forest")
DECODES = ("independent", "viterbi")
_MIN_PROBA = 1e-6  # a forest's zero votes must not forbid a state outright


class SupervisedModes(ModeMethod):
    """A supervised per-transition mode classifier (reference ceiling)."""

    param_constraints = {"classifier": set(CLASSIFIERS), "decode": set(DECODES)}

    def __init__(self, n_modes: int | None = None, classifier: str = "best", decode: str = "independent",
                 seed: int = 0):
        self.n_modes = n_modes
        self.classifier = classifier
        self.decode = decode
        self.seed = seed

    def fit(self, dataset: ModeDataset) -> SupervisedModes:
        if self.classifier not in CLASSIFIERS:
            raise ValueError(f"classifier must be one of {CLASSIFIERS}, got {self.classifier!r}")
        if self.decode not in DECODES:
            raise ValueError(f"decode must be one of {DECODES}, got {self.decode!r}")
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
        shares = np.array([np.mean(y == c) for c in self.model_.classes_])
        self.log_shares_ = np.log(shares)
        self.switch_rate_ = switch_rate([ep.transition_modes for ep in episodes])
        return self

    def predict_modes(self, episode: Episode) -> np.ndarray:
        if len(episode) == 0:
            return np.zeros(0, dtype=np.int64)
        x = transition_features([episode])
        if self.decode == "independent":
            return self.model_.predict(x).astype(np.int64)
        log_lik = np.log(np.clip(self.model_.predict_proba(x), _MIN_PROBA, None)) - self.log_shares_
        return np.asarray(self.model_.classes_, dtype=np.int64)[viterbi(log_lik, self.switch_rate_)]

    def run_info(self) -> dict[str, Any]:
        return {"classifier": self.chosen_, "validation_accuracy": self.validation_,
                "switch_rate": self.switch_rate_}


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
