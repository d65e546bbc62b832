"""Base class for suite methods, following scikit-learn estimator conventions.

Hyperparameters are explicit keyword arguments of ``__init__`` stored unchanged; ``__init__``
does no work; fitted attributes end in ``_``; ``fit`` returns ``self``.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator

from bench.episode import Episode, ModeDataset


class ModeMethod(BaseEstimator):
    """Capability ``modes``: ``fit(dataset) -> self``, ``predict_modes(episode) -> (T,) int``.

    Subclasses take ``n_modes`` (None: the dataset's true count) and ``seed`` keyword arguments.
    """

    def fit(self, dataset: ModeDataset) -> ModeMethod:
        raise NotImplementedError

    def predict_modes(self, episode: Episode) -> np.ndarray:
        raise NotImplementedError

    def run_info(self) -> dict[str, Any]:
        """Extra JSON-serialisable facts about the fitted model for the run record."""
        return {}

    def _resolved_n_modes(self, dataset: ModeDataset) -> int:
        n = getattr(self, "n_modes", None)
        return int(n) if n is not None else int(dataset.n_modes)


def hyperparameter_names(cls: type) -> list[str]:
    """The keyword arguments of ``cls.__init__``: its hyperparameters."""
    sig = inspect.signature(cls.__init__)
    return [p for p in sig.parameters if p != "self"]
