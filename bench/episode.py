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

    @classmethod
    def from_arrays(cls, observations: Any, actions: Any, rewards: Any, terminations: Any, truncations: Any,
                    modes: Any, variant: str = "", extra: dict[str, Any] | None = None) -> Episode:
        """An episode from array-likes, in the suite's dtypes (float32 observations and (T, act_dim)
        actions, float64 rewards, bool flags, int64 labels)."""
        return cls(
            observations=np.asarray(observations, dtype=np.float32),
            actions=np.asarray(actions, dtype=np.float32).reshape(len(actions), -1),
            rewards=np.asarray(rewards, dtype=np.float64),
            terminations=np.asarray(terminations, dtype=bool),
            truncations=np.asarray(truncations, dtype=bool),
            modes=None if modes is None else np.asarray(modes, dtype=np.int64),
            variant=variant,
            extra={k: np.asarray(v, dtype=np.int64) for k, v in (extra or {}).items()},
        )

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


@dataclass
class Transitions:
    """Stacked transitions of several episodes, with episode boundaries.

    Attributes:
        obs, act, nxt: (N, obs_dim), (N, act_dim), (N, obs_dim) float64 raw arrays.
        starts: (E + 1,) int offsets; episode e holds rows ``starts[e]:starts[e + 1]``.
    """

    obs: np.ndarray
    act: np.ndarray
    nxt: np.ndarray
    starts: np.ndarray

    @classmethod
    def of(cls, episodes: Sequence[Episode]) -> Transitions:
        parts = [ep.transitions() for ep in episodes]
        lengths = [len(p[1]) for p in parts]
        cat = [np.concatenate([p[i] for p in parts]).astype(np.float64) for i in range(3)]
        return cls(*cat, starts=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64))

    def __len__(self) -> int:
        return len(self.act)

    def episode_slices(self) -> list[slice]:
        return [slice(int(a), int(b)) for a, b in zip(self.starts[:-1], self.starts[1:], strict=True)]

    def split(self, values: np.ndarray) -> list[np.ndarray]:
        """Cut a per-transition array (N, ...) into per-episode pieces."""
        return [values[s] for s in self.episode_slices()]

    def consecutive_pairs(self) -> np.ndarray:
        """(P,) indices i such that transitions i and i + 1 belong to the same episode."""
        last = np.zeros(len(self), dtype=bool)
        last[self.starts[1:] - 1] = True
        return np.flatnonzero(~last)


def stack_transitions(episodes: Sequence[Episode]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate (o_t, a_t, o_{t+1}) over episodes: (N, obs_dim), (N, act_dim), (N, obs_dim) float64."""
    t = Transitions.of(episodes)
    return t.obs, t.act, t.nxt


def transition_features(episodes: Sequence[Episode]) -> np.ndarray:
    """Per-transition features [o_t, a_t, o_{t+1} - o_t], shape (N, 2 * obs_dim + act_dim)."""
    obs, act, nxt = stack_transitions(episodes)
    return np.hstack([obs, act, nxt - obs])
