"""Small pieces several env modules share."""

from __future__ import annotations

import numpy as np


def never_terminates(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
    """Batched termination of a task that never terminates: (N,) False."""
    return np.zeros(len(next_obs), dtype=bool)


def no_reward(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
    """Batched reward of an env without a task: (N,) zeros."""
    return np.zeros(len(next_obs), dtype=np.float64)
