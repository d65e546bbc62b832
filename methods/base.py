"""Base classes for suite methods, following scikit-learn estimator conventions.

Hyperparameters are explicit keyword arguments of ``__init__`` stored unchanged; ``__init__``
does no work; fitted attributes end in ``_``; ``fit`` / ``learn`` return ``self``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
from sklearn.base import BaseEstimator

from bench.episode import Episode, ModeDataset


class ModeMethod(BaseEstimator):
    """Capability ``modes``: ``fit(dataset) -> self``, ``predict_modes(episode) -> (T,) int``.

    Subclasses take ``n_modes`` (None: the dataset's true count) and ``seed`` keyword arguments.
    """

    # Hyperparameters only one task reads, by task (e.g. a method with both capabilities keeps
    # its RL settings out of its ``modes`` runs' records and run ids).
    task_params: ClassVar[dict[str, tuple[str, ...]]] = {}

    def fit(self, dataset: ModeDataset) -> ModeMethod:
        raise NotImplementedError

    def predict_modes(self, episode: Episode) -> np.ndarray:
        raise NotImplementedError

    def run_info(self) -> dict[str, Any]:
        """Extra JSON-serialisable facts about the fitted model for the run record."""
        return {}

    def stage_labels(self) -> dict[str, dict[str, np.ndarray]]:
        """Labels the fitted method gave its own training transitions at each of its stages:
        ``{"offline": {stage: (N,) over dataset.offline's transitions in order}, "active": {...}}``.
        The harness scores them against the true modes, for diagnosis only; the method never
        sees that score."""
        return {}

    def _resolved_n_modes(self, dataset: ModeDataset) -> int:
        n = getattr(self, "n_modes", None)
        return int(n) if n is not None else int(dataset.n_modes)


class WorldModel(Protocol):
    """A learnt, batched model of the env's observation dynamics (numpy float32 in and out).

    ``state`` is whatever the model carries along a rollout besides the observation (the FSM's
    current state; None for a memoryless model).
    """

    def initial_state(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> Any:
        """State at ``next_obs`` of B rollouts branched after the real transitions (B, ...)."""

    def step(self, state: Any, obs: np.ndarray, action: np.ndarray,
             rng: np.random.Generator | None = None) -> tuple[np.ndarray, Any]:
        """(B, obs_dim), (B, act_dim) -> predicted (B, obs_dim) next observations and next state.
        ``rng`` None: the model's deterministic (mean) prediction; else it may sample."""


class ControlMethod(BaseEstimator):
    """Capability ``control``: ``learn(env_factory, budget, dataset, callback) -> self`` and
    ``act(obs) -> action`` (deterministic).

    ``env_factory(seed)`` makes the held-out active variant (the harness counts its steps;
    exceeding ``budget`` real steps raises). ``dataset`` is the unlabelled offline ModeDataset
    of the ``modes`` task (model-based methods may pre-train on it). ``callback(n)`` must be
    called after every real env step with the number of real steps taken so far; the harness
    evaluates ``act`` from it. Subclasses take a ``seed`` keyword argument.
    """

    task_params: ClassVar[dict[str, tuple[str, ...]]] = {}

    def learn(self, env_factory: Callable[[int], gym.Env], budget: int, dataset: ModeDataset,
              callback: Callable[[int], None]) -> ControlMethod:
        raise NotImplementedError

    @classmethod
    def learn_block(cls, methods: list[ControlMethod], env_factories: list[Callable[[int], gym.Env]], budget: int,
                    datasets: list[ModeDataset], callbacks: list[Callable[[int], None]]) -> list[BaseException | None]:
        """Train several seeds of one configuration (the harness's stacked blocks); per method None
        or the exception that ended it, the others going on. Here: one after another."""
        errors: list[BaseException | None] = []
        for method, factory, dataset, callback in zip(methods, env_factories, datasets, callbacks, strict=True):
            try:
                method.learn(factory, budget, dataset, callback)
                errors.append(None)
            except Exception as exc:  # noqa: BLE001 - this seed's failure, recorded by the harness
                errors.append(exc)
        return errors

    def stacks(self) -> bool:
        """Whether ``learn_block`` trains seeds of this configuration together (then the harness
        runs them in blocks)."""
        return False

    def act(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def world_model(self) -> WorldModel | None:
        """The model the policy is trained in, if any (the harness scores its open-loop error)."""
        return None

    def run_info(self) -> dict[str, Any]:
        return {}
