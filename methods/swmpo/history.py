"""Delay embedding for SWMPO's ``history`` hyperparameter (not in the paper; default 1: off).

The paper's primitives read one observation, so a mode is identifiable only where o_t and a_t
fix the next change. Where the state is partly hidden (three-mode: a 1-D emission of a 2-D
latent), they do not; two observations do (a 2-D linear system's emission obeys a
second-order recurrence). With ``history`` h > 1 every observation o_t is read as
``[o_t, d_t, d_{t-1}, ..., d_{t-h+2}]`` with ``d_t = o_t - o_{t-1}`` (0 before the episode's
first step), and every stage runs unchanged on that wider observation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from bench.episode import Episode, ModeDataset


def embed(observations: np.ndarray, history: int) -> np.ndarray:
    """(T + 1, D) observations -> (T + 1, D * history) ``[o_t, d_t, ..., d_{t-history+2}]``."""
    obs = np.asarray(observations)
    diff = np.vstack([np.zeros_like(obs[:1]), np.diff(obs, axis=0)])
    lags = [np.vstack([np.zeros_like(diff[:j]), diff[:len(diff) - j]]) for j in range(history - 1)]
    return np.hstack([obs, *lags]).astype(obs.dtype)


def embed_episode(episode: Episode, history: int) -> Episode:
    if history <= 1:
        return episode
    return dataclasses.replace(episode, observations=embed(episode.observations, history))


def embed_dataset(dataset: ModeDataset, history: int) -> ModeDataset:
    if history <= 1:
        return dataset
    return dataclasses.replace(dataset, offline=[embed_episode(ep, history) for ep in dataset.offline],
                               active=[embed_episode(ep, history) for ep in dataset.active])


def embedded_input_dims(dims: Sequence[int] | None, obs_dim: int, history: int) -> list[int] | None:
    """``obs_dims`` (the raw observation's indices) -> the embedded columns the networks read:
    each dim with its differences."""
    if dims is None or history <= 1:
        return None if dims is None else list(dims)
    _check("obs_dims", dims, obs_dim)
    return [int(d) + obs_dim * j for j in range(history) for d in dims]


def embedded_error_dims(dims: Sequence[int] | None, obs_dim: int, history: int) -> list[int] | None:
    """``error_dims`` stay the raw observation's indices; None means all of them, not the lags:
    the change of a lagged difference is fixed by the input, and the newest one's is the raw
    change less d_t, so they add no evidence about the mode."""
    if history <= 1:
        return None if dims is None else list(dims)
    if dims is None:
        return list(range(obs_dim))
    _check("error_dims", dims, obs_dim)
    return list(dims)


def _check(name: str, dims: Sequence[int], obs_dim: int) -> None:
    if not len(dims) or min(dims) < 0 or max(dims) >= obs_dim:
        raise ValueError(f"{name} must be observation dims in [0, {obs_dim}), got {list(dims)}")
