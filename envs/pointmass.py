"""pointmass: a 2-D point mass crossing land, water and ice to reach a goal.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``pointmass`` | ``modebench/PointMass-v0`` | Box(6,): x, y, vx, vy, goal_x - x, goal_y - y | Box(-1, 1, (2,)) force | ``land``, ``water``, ``ice`` |

Dynamics (dt = 0.1, semi-implicit Euler ``v' = v + dt * (k a - c (v - u))``, ``p' = p + dt v'``,
plus N(0, 0.005^2) velocity noise), with the terrain under the mass at o_t selecting (k, c, u):

| mode | control gain k | friction/drag c | current u |
|------|----------------|-----------------|-----------|
| land | 5.0 | 4.0 (velocity follows the action) | 0 |
| water | 2.0 | 1.0 | (0.6, -0.3), the same in every layout |
| ice | 1.0 | 0.1 (keeps sliding) | 0 |

One transition (v, a, v') pins down (k, c, u), so the mode is identifiable from single steps.
``env.dynamics_dims`` = (2, 3), the velocities: the positions and the goal vector carry no dynamics.
The arena is the square [0, 10]^2; the walls stop the mass (the velocity component into a wall
is zeroed).

Task: reach the goal (resampled at each reset). Reward ``-0.1 |goal - p'|`` per step and +10 on
arrival within 0.3, which terminates the episode.

Variants: ``layout_seed`` draws a Voronoi map of 8 sites, each labelled with a mode (every mode at
least twice). Offline layouts 0, 1, 2; the held-out active
layout is 1000. The regions' positions, and so the mode-transition structure, differ between
layouts; the mode set is the same.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

MODE_NAMES = ("land", "water", "ice")
GAIN = (5.0, 2.0, 1.0)
DRAG = (4.0, 1.0, 0.1)
CURRENT = (0.6, -0.3)  # the same in every layout: water is one mode, with one dynamics
DT = 0.1
SIZE = 10.0
GRID = 100  # terrain raster cells per side: mode lookup is one array index
GOAL_RADIUS = 0.3
NOISE = 0.005
N_SITES = 8
COLOURS = np.array([[120, 170, 90], [70, 120, 200], [210, 235, 245]], dtype=np.uint8)


def make_layout(layout_seed: int) -> np.ndarray:
    """Terrain raster (GRID, GRID) of mode ids indexed [row=y, col=x]."""
    rng = np.random.default_rng(layout_seed)
    sites = rng.uniform(0.0, SIZE, size=(N_SITES, 2))
    labels = rng.permutation(np.concatenate([np.arange(3), np.arange(3), rng.integers(0, 3, N_SITES - 6)]))
    centres = (np.arange(GRID) + 0.5) * SIZE / GRID
    gx, gy = np.meshgrid(centres, centres)  # gx varies along columns (x), gy along rows (y)
    d2 = (gx[..., None] - sites[:, 0]) ** 2 + (gy[..., None] - sites[:, 1]) ** 2
    return labels[np.argmin(d2, axis=-1)].astype(np.int64)


class PointMassEnv(gym.Env):
    """Point mass on a three-terrain map; ``info["mode"]`` is the terrain under the mass."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    mode_names = MODE_NAMES
    dynamics_dims = (2, 3)  # the velocities: positions and the goal vector carry no dynamics

    def __init__(self, layout_seed: int = 0, render_mode: str | None = None):
        self.layout_seed = layout_seed
        self.render_mode = render_mode
        self.grid = make_layout(layout_seed)
        self._grid_list = self.grid.tolist()  # python lists index faster than numpy scalars
        high = np.array([SIZE, SIZE, 10.0, 10.0, SIZE, SIZE], dtype=np.float32)
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._state = [0.0, 0.0, 0.0, 0.0]
        self._goal = (0.0, 0.0)

    def mode_at(self, x: float, y: float) -> int:
        col = min(max(int(x * GRID / SIZE), 0), GRID - 1)
        row = min(max(int(y * GRID / SIZE), 0), GRID - 1)
        return self._grid_list[row][col]

    def mode_of(self, obs: np.ndarray) -> np.ndarray:
        """Ground-truth modes of a batch of observations (N, 6) -> (N,) int."""
        obs = np.atleast_2d(obs)
        idx = np.clip((obs[:, :2] * GRID / SIZE).astype(int), 0, GRID - 1)
        return self.grid[idx[:, 1], idx[:, 0]]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        x, y, gx, gy = self.np_random.uniform(0.5, SIZE - 0.5, size=4).tolist()
        self._state = [x, y, 0.0, 0.0]
        self._goal = (gx, gy)
        return self._obs(), {"mode": self.mode_at(x, y)}

    def step(self, action):
        ax, ay = np.clip(action, -1.0, 1.0).tolist()
        x, y, vx, vy = self._state
        m = self.mode_at(x, y)
        k, c = GAIN[m], DRAG[m]
        ux, uy = CURRENT if m == 1 else (0.0, 0.0)
        nx, ny = self.np_random.standard_normal(2).tolist()
        vx += DT * (k * ax - c * (vx - ux)) + NOISE * nx
        vy += DT * (k * ay - c * (vy - uy)) + NOISE * ny
        x += DT * vx
        y += DT * vy
        if not 0.0 <= x <= SIZE:
            x, vx = min(max(x, 0.0), SIZE), 0.0
        if not 0.0 <= y <= SIZE:
            y, vy = min(max(y, 0.0), SIZE), 0.0
        self._state = [x, y, vx, vy]
        dist = math.hypot(self._goal[0] - x, self._goal[1] - y)
        terminated = dist < GOAL_RADIUS
        reward = -0.1 * dist + (10.0 if terminated else 0.0)
        return self._obs(), reward, terminated, False, {"mode": self.mode_at(x, y)}

    def _obs(self) -> np.ndarray:
        x, y, vx, vy = self._state
        return np.array([x, y, vx, vy, self._goal[0] - x, self._goal[1] - y], dtype=np.float32)

    @staticmethod
    def reward_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched reward (N, 6), (N, 2), (N, 6) -> (N,), as in ``step``."""
        dist = np.linalg.norm(np.asarray(next_obs, dtype=np.float64)[:, 4:6], axis=-1)
        return -0.1 * dist + 10.0 * (dist < GOAL_RADIUS)

    @staticmethod
    def termination_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched termination (N,) bool: the goal is reached."""
        return np.linalg.norm(np.asarray(next_obs, dtype=np.float64)[:, 4:6], axis=-1) < GOAL_RADIUS

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        scale = 3
        img = np.repeat(np.repeat(COLOURS[self.grid[::-1]], scale, axis=0), scale, axis=1)
        for (px, py), colour in ((self._goal, (230, 60, 40)), (self._state[:2], (20, 20, 20))):
            col = int(px / SIZE * (GRID * scale - 1))
            row = GRID * scale - 1 - int(py / SIZE * (GRID * scale - 1))
            img[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3] = colour
        return img


class WaypointPolicy:
    """Behaviour policy: steer to waypoints drawn in a uniformly chosen mode's region.

    Choosing the mode first (then a random cell of it) balances the terrain shares, which a
    random policy does not (a prototype spent 96% of its steps on land). The steering is a
    proportional controller on position and velocity with 0.3 action noise; a waypoint is
    replaced when reached or after 40 steps.
    """

    def __init__(self, env: gym.Env, seed: int):
        self.env = env.unwrapped
        self.rng = np.random.default_rng(seed)
        self.cells = [np.argwhere(self.env.grid == m) for m in range(len(MODE_NAMES))]
        self.target = self._draw()
        self.age = 0

    def _draw(self) -> np.ndarray:
        present = [c for c in self.cells if len(c)]
        cells = present[self.rng.integers(len(present))]
        row, col = cells[self.rng.integers(len(cells))]
        return (np.array([col, row]) + self.rng.uniform(0, 1, 2)) * SIZE / GRID

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        pos, vel = obs[:2], obs[2:4]
        self.age += 1
        if np.linalg.norm(self.target - pos) < 0.4 or self.age > 40:
            self.target, self.age = self._draw(), 0
        action = 1.5 * (self.target - pos) - 0.8 * vel + self.rng.normal(0, 0.3, 2)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


def behaviour_policy(env: gym.Env, seed: int) -> WaypointPolicy:
    return WaypointPolicy(env, seed)
