"""toy-switching: a two-mode, region-dependent switching linear system for fast smoke tests.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``toy-switching`` | ``modebench/ToySwitching-v0`` | Box(-10, 10, (2,)) the state x | Box(-1, 1, (1,)) | ``left``, ``right`` |

Dynamics: ``x' = A_m x + B_m a + w``, ``w ~ N(0, noise^2 I)``, with mode ``right`` where
``x[0] > boundary`` and ``left`` elsewhere. Both modes rotate counter-clockwise (so the state
circulates across the boundary instead of chattering on it); ``right`` turns faster, contracts
more and is driven along x[0], ``left`` along x[1], so a single transition tells them apart. The switch depends on the continuous state, the structure that
recurrent SLDS and SWMPO's predicates are built for.

Task: keep the state near the origin: reward ``-|x'|_2``; never terminates (the time limit
truncates).

Variants: ``layout_seed`` draws the boundary; offline layouts 0 and 1 put it left and right of
the origin, the active layout 100 near the origin. The mode set is the same in all.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from envs._common import never_terminates

MODE_NAMES = ("left", "right")


def _rotation(theta: float, scale: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return scale * np.array([[c, -s], [s, c]])


A = np.stack([_rotation(0.2, 0.99), _rotation(0.5, 0.92)])
B = np.array([[[0.0], [0.3]], [[0.4], [0.0]]])
OBS_LIMIT = 10.0


class ToySwitchingEnv(gym.Env):
    """Two-mode switching linear system; ``info["mode"]`` at reset and every step."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    mode_names = MODE_NAMES

    def __init__(self, layout_seed: int = 0, noise: float = 0.01, render_mode: str | None = None):
        self.layout_seed = layout_seed
        self.noise = noise
        self.render_mode = render_mode
        self.boundary = float(np.random.default_rng(layout_seed).uniform(-0.6, 0.6))
        self.observation_space = gym.spaces.Box(-OBS_LIMIT, OBS_LIMIT, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._x = np.zeros(2)

    def mode_of(self, obs: np.ndarray) -> np.ndarray:
        """Ground-truth mode of a batch of observations (..., 2) -> (...) int."""
        return (np.asarray(obs)[..., 0] > self.boundary).astype(np.int64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._x = self.np_random.uniform(-2.0, 2.0, size=2)
        return self._obs(), {"mode": int(self.mode_of(self._x))}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(1), -1.0, 1.0)
        m = int(self.mode_of(self._x))
        x = A[m] @ self._x + B[m] @ a + self.noise * self.np_random.standard_normal(2)
        self._x = np.clip(x, -OBS_LIMIT, OBS_LIMIT)
        obs = self._obs()
        reward = float(self.reward_fn(obs[None], a[None], obs[None])[0])
        return obs, reward, False, False, {"mode": int(self.mode_of(self._x))}

    def _obs(self) -> np.ndarray:
        return self._x.astype(np.float32)

    @staticmethod
    def reward_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched reward, (N, 2), (N, 1), (N, 2) -> (N,)."""
        return -np.linalg.norm(np.asarray(next_obs, dtype=np.float64), axis=-1)

    termination_fn = staticmethod(never_terminates)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        size = 64
        img = np.full((size, size, 3), 230, np.uint8)
        col = int((self.boundary + OBS_LIMIT) / (2 * OBS_LIMIT) * (size - 1))
        img[:, col + 1 :] = (200, 220, 250)
        px = ((self._x + OBS_LIMIT) / (2 * OBS_LIMIT) * (size - 1)).astype(int)
        img[size - 1 - px[1], px[0]] = (200, 30, 30)
        return img


def behaviour_policy(env: gym.Env, seed: int):
    """Uniform random actions: the rotation alone carries the state across the boundary."""
    rng = np.random.default_rng(seed)
    space = env.action_space
    return lambda obs: rng.uniform(space.low, space.high).astype(space.dtype)
