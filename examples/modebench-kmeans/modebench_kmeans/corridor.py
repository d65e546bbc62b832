"""corridor: a point on a line that moves five times faster right of a boundary (example plugin).

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``corridor`` | ``modebench_kmeans/Corridor-v0`` | Box(-3, 3, (1,)) position x | Box(-1, 1, (1,)) | slow, fast |

Dynamics: ``x' = clip(x + g_m a + w, -3, 3)``, ``w ~ N(0, 0.01^2)``, with ``g = 0.2`` in mode
``slow`` (x <= boundary) and ``g = 1.0`` in ``fast``. ``layout_seed`` draws the boundary in
[-0.5, 0.5]. Reward ``-|x'|``; it never terminates (the time limit truncates).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

MODE_NAMES = ("slow", "fast")
GAINS = (0.2, 1.0)
LIMIT = 3.0


class CorridorEnv(gym.Env):
    """Two-mode 1-D corridor; ``info["mode"]`` at reset and every step."""

    metadata = {"render_modes": []}
    mode_names = MODE_NAMES

    def __init__(self, layout_seed: int = 0, noise: float = 0.01):
        self.layout_seed = layout_seed
        self.noise = noise
        self.boundary = float(np.random.default_rng(layout_seed).uniform(-0.5, 0.5))
        self.observation_space = gym.spaces.Box(-LIMIT, LIMIT, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._x = 0.0

    def _mode(self) -> int:
        return int(self._x > self.boundary)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._x = float(self.np_random.uniform(-2.0, 2.0))
        return self._obs(), {"mode": self._mode()}

    def step(self, action):
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        step = GAINS[self._mode()] * a + self.noise * float(self.np_random.standard_normal())
        self._x = float(np.clip(self._x + step, -LIMIT, LIMIT))
        return self._obs(), -abs(self._x), False, False, {"mode": self._mode()}

    def _obs(self) -> np.ndarray:
        return np.array([self._x], dtype=np.float32)


def behaviour_policy(env: gym.Env, seed: int):
    """Uniform random actions: the walk crosses the boundary both ways."""
    rng = np.random.default_rng(seed)
    space = env.action_space
    return lambda obs: rng.uniform(space.low, space.high).astype(space.dtype)
