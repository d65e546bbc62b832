"""In-memory episodes and datasets: the only data types methods see."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Episode:
    """One episode of T transitions.

    Attributes:
        observations: (T + 1, obs_dim) float; observations[0] is the reset observation.
        actions: (T, act_dim) float.
        rewards: (T,) float.
        terminations: (T,) bool.
        truncations: (T,) bool.
        modes: (T + 1,) int or None; modes[t] is ``info["mode"]`` returned with observations[t].
            The label of transition t (o_t, a_t, o_{t+1}) is modes[t]: the mode in force when
            the action was taken. The harness sets it to None before a method sees training
            data, so no method can read labels it is not allowed.
        variant: the env variant this episode came from.
        extra: other per-step labels (T + 1,), e.g. ``{"segment": ...}``.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    modes: np.ndarray | None
    variant: str = ""
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def transition_modes(self) -> np.ndarray:
        """(T,) int ground-truth label per transition."""
        if self.modes is None:
            raise ValueError("this episode's labels were withheld")
        return self.modes[:-1]

    def without_labels(self) -> Episode:
        return dataclasses.replace(self, modes=None, extra={})

    def transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(o_t, a_t, o_{t+1}) arrays of shapes (T, obs_dim), (T, act_dim), (T, obs_dim)."""
        return self.observations[:-1], self.actions, self.observations[1:]


@dataclass
class ModeDataset:
    """What a ``modes`` method is fitted on.

    Attributes:
        offline: episodes of the offline variants.
        active: the small budget of unlabelled active-variant episodes the protocol allows.
        n_modes: true number of modes of the env (methods default to it).
        env_id: the suite env id.
    """

    offline: list[Episode]
    active: list[Episode]
    n_modes: int
    env_id: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def episodes(self) -> list[Episode]:
        return [*self.offline, *self.active]

    def __iter__(self) -> Iterator[Episode]:
        return iter(self.episodes)


def stack_transitions(episodes: Sequence[Episode]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate (o_t, a_t, o_{t+1}) over episodes: (N, obs_dim), (N, act_dim), (N, obs_dim)."""
    parts = [ep.transitions() for ep in episodes]
    return tuple(np.concatenate([p[i] for p in parts]).astype(np.float64) for i in range(3))  # type: ignore[return-value]


def transition_features(episodes: Sequence[Episode]) -> np.ndarray:
    """Per-transition features [o_t, a_t, o_{t+1} - o_t], shape (N, 2 * obs_dim + act_dim)."""
    obs, act, nxt = stack_transitions(episodes)
    return np.hstack([obs, act, nxt - obs])
