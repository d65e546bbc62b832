"""multi-pointmass: several point masses share a land / water / ice map; they collide, and a
mass moving through water stirs the current the others feel.

A PettingZoo ``ParallelEnv`` (no gymnasium id). Each agent is a PointMass (``envs/pointmass.py``:
the same terrain maps, modes, gains, drags, current, noise, arena and goal task) with its own goal.

| id | agents | observation (per agent) | action (per agent) | modes (per agent) |
|----|--------|-------------------------|--------------------|-------------------|
| ``multi-pointmass`` | ``agent_0`` .. ``agent_{n-1}`` (``n_agents``, default 2) | Box(6 + 5 (n - 1),) | Box(-1, 1, (2,)) force | ``land``, ``water``, ``ice`` |

Observation of agent i: its own PointMass observation ``x, y, vx, vy, goal_x - x, goal_y - y``,
then for every other agent j in index order ``present_j, x_j - x, y_j - y, vx_j, vy_j``
(``present_j`` = 1 while j is in the arena; the slot is all zeros once j has left). The
ground-truth mode, the terrain under agent i at o_t, is ``infos[agent]["mode"]`` at reset and
every step, never in the observation; ``env.mode_names`` lists the modes, ``env.dynamics_dims``
= (2, 3), the agent's own velocity, as PointMass's.

Dynamics (dt = 0.1): each agent follows PointMass's ``v' = v + dt (k a - c (v - u)) + noise``,
``p' = p + dt v'`` with (k, c, u) from the terrain under it (land 5, 4, 0; water 2, 1, (0.6, -0.3);
ice 1, 0.1, 0), and two couplings between agents:

- wake: an agent in water feels, on top of the water current, ``0.5 sum_j w_ij v_j / max(1, sum_j w_ij)``
  over the other agents j that are in water too, ``w_ij = exp(-|p_i - p_j|^2 / (2 * 0.75^2))``: a mass
  swimming close behind or beside another is carried along (the normalisation keeps a cluster
  of swimmers stable). Land and ice have no current, so no wake.
- collisions: agents are discs of radius 0.3. After the move, every pair closer than 0.6 that is
  approaching collides elastically (equal masses: the velocity components along the line of
  centres are exchanged, which conserves momentum and kinetic energy) and is pushed apart
  symmetrically to touching distance; then the walls stop the masses as in PointMass.

With ``n_agents=1`` the env is PointMass: the same seed and actions give the same observations.

Task: each agent reaches its own goal (resampled at each reset): reward ``-0.1 |goal - p'|`` per
step and +10 on arrival within 0.3, which terminates that agent (PointMass's, per agent:
``reward_fn`` / ``termination_fn`` take one agent's batched (obs, action, next_obs)). A finished
agent leaves the arena (no more collisions or wake; ``present`` 0 in the others' observations);
``max_cycles`` (default 200) truncates every agent still in.

Variants: ``layout_seed`` draws the terrain map as PointMass's does; offline layouts 0, 1, 2, the
held-out active layout 1000, each with 2 agents. ``collisions`` (default True) and ``wake``
(the gain, default 0.5; 0 switches it off) select the couplings.

Behaviour policy: one per agent, PointMass's mode-balanced waypoint steering, where a new
waypoint is, with probability 0.5, another agent in the arena, followed at a distance of 0.9 for
the waypoint's 40 steps, so the agents meet in the offline data: 10-20% of an agent's steps are
within 1.5 of the other, 1-4% in contact. The collision impulses defeat the suite's
single-transition classifiers: on the quick data a QDA on [o, a, o' - o] labels 0.87 of the
held-out transitions (0.96 with collisions off); a sequence model does better (hmm 0.99).

Data: the suite's datasets hold one episode per agent per env episode, in agent order, with the
agent's index as the per-step label ``extra["agent"]`` (``bench.rollout``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from envs.pointmass import (
    COLOURS,
    CURRENT,
    DRAG,
    DT,
    GAIN,
    GOAL_RADIUS,
    GRID,
    MODE_NAMES,
    NOISE,
    SIZE,
    PointMassEnv,
    WaypointPolicy,
    make_layout,
)

RADIUS = 0.3  # agents are discs: two collide closer than 2 * RADIUS
WAKE_GAIN = 0.5
WAKE_SCALE = 0.75  # the wake's Gaussian length scale
MEET = 0.5  # the behaviour policy's chance of heading for another agent
FOLLOW = 0.9  # ... and the distance it then keeps from it
OWN_DIMS = 6  # PointMass's observation
OTHER_DIMS = 5  # present, dx, dy, vx, vy
WATER = MODE_NAMES.index("water")
AGENT_COLOURS = np.array([[20, 20, 20], [200, 40, 160], [240, 150, 20], [30, 160, 160]], dtype=np.uint8)

_GAIN = np.array(GAIN)
_DRAG = np.array(DRAG)
_CURRENT = np.array(CURRENT)


def collide(pos: np.ndarray, vel: np.ndarray, active: np.ndarray, radius: float = RADIUS) -> np.ndarray:
    """Resolve contacts in place: (n, 2) positions and velocities, (n,) bool agents in the arena.

    Each pair of active agents closer than ``2 * radius`` that is approaching exchanges the
    velocity components along the line of centres (an elastic collision of equal masses) and is
    pushed apart symmetrically to touching distance. Returns the (n,) bool agents that collided.
    """
    hit = np.zeros(len(pos), dtype=bool)
    idx = np.flatnonzero(active)
    for a, i in enumerate(idx):
        for j in idx[a + 1:]:
            d = pos[j] - pos[i]
            dist = math.hypot(d[0], d[1])
            if dist >= 2 * radius:
                continue
            normal = d / dist if dist > 0 else np.array([1.0, 0.0])
            approach = float(np.dot(vel[j] - vel[i], normal))
            if approach < 0:
                vel[i] += approach * normal
                vel[j] -= approach * normal
            shift = (2 * radius - dist) / 2 * normal
            pos[i] -= shift
            pos[j] += shift
            hit[i] = hit[j] = True
    return hit


def wake_current(pos: np.ndarray, vel: np.ndarray, swimming: np.ndarray, gain: float = WAKE_GAIN,
                 scale: float = WAKE_SCALE) -> np.ndarray:
    """(n, 2) current each agent feels from the others' wakes (card): nonzero only for agents in
    water, from the other agents in water. ``swimming``: (n,) bool active agents in water."""
    out = np.zeros_like(vel)
    if gain == 0 or swimming.sum() < 2:
        return out
    for i in np.flatnonzero(swimming):
        others = swimming.copy()
        others[i] = False
        d2 = np.sum((pos[others] - pos[i]) ** 2, axis=-1)
        w = np.exp(-d2 / (2 * scale**2))
        out[i] = gain * (w @ vel[others]) / max(1.0, float(w.sum()))
    return out


class MultiPointMassEnv(ParallelEnv):
    """``n_agents`` point masses on one three-terrain map (card); ``infos[agent]["mode"]`` is the
    terrain under that agent."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "name": "multi_pointmass_v0",
                "is_parallelizable": True}
    mode_names = MODE_NAMES
    dynamics_dims = PointMassEnv.dynamics_dims  # the agent's own velocity
    # PointMass's terrain lookups read only ``grid`` / ``_grid_list``: the same map, the same cells.
    mode_at = PointMassEnv.mode_at
    mode_of = PointMassEnv.mode_of

    def __init__(self, layout_seed: int = 0, n_agents: int = 2, max_cycles: int = 200, collisions: bool = True,
                 wake: float = WAKE_GAIN, render_mode: str | None = None):
        if n_agents < 1:
            raise ValueError(f"n_agents must be at least 1, got {n_agents}")
        self.layout_seed = layout_seed
        self.n_agents = n_agents
        self.max_cycles = max_cycles
        self.collisions = collisions
        self.wake = wake
        self.render_mode = render_mode
        self.grid = make_layout(layout_seed)
        self._grid_list = self.grid.tolist()
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        own = [SIZE, SIZE, 10.0, 10.0, SIZE, SIZE]
        other = [1.0, SIZE, SIZE, 10.0, 10.0]
        high = np.array(own + other * (n_agents - 1), dtype=np.float32)
        low = -high
        low[OWN_DIMS::OTHER_DIMS] = 0.0  # the present flags
        # One space object per agent, returned by every call (PettingZoo seeds them per agent).
        self.observation_spaces = {a: gym.spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self.action_spaces = {a: gym.spaces.Box(-1.0, 1.0, (2,), np.float32) for a in self.possible_agents}
        self._np_random: np.random.Generator | None = None
        self._pos = np.zeros((n_agents, 2))
        self._vel = np.zeros((n_agents, 2))
        self._goal = np.zeros((n_agents, 2))
        self._active = np.zeros(n_agents, dtype=bool)
        self._t = 0

    def observation_space(self, agent: str) -> gym.spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gym.spaces.Box:
        return self.action_spaces[agent]

    def _modes(self, pos: np.ndarray) -> np.ndarray:
        """(n,) terrain under (n, 2) float64 positions, as ``mode_at``."""
        idx = np.clip((pos * GRID / SIZE).astype(int), 0, GRID - 1)
        return self.grid[idx[:, 1], idx[:, 0]]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        rng = self._np_random
        draws = rng.uniform(0.5, SIZE - 0.5, size=(self.n_agents, 4))  # x, y, goal x, goal y per agent
        for i in range(1, self.n_agents):  # no two masses start overlapping
            while np.any(np.hypot(*(draws[:i, :2] - draws[i, :2]).T) < 2 * RADIUS):
                draws[i, :2] = rng.uniform(0.5, SIZE - 0.5, size=2)
        self._pos, self._goal = draws[:, :2].copy(), draws[:, 2:].copy()
        self._vel = np.zeros((self.n_agents, 2))
        self._active = np.ones(self.n_agents, dtype=bool)
        self._t = 0
        self.agents = list(self.possible_agents)
        modes = self._modes(self._pos)
        return ({a: self._obs(i) for i, a in enumerate(self.agents)},
                {a: {"mode": int(modes[i])} for i, a in enumerate(self.agents)})

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called with no agent in the arena; call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent(s) {', '.join(missing)}")
        acting = [self.agent_index[a] for a in self.agents]
        force = np.zeros((self.n_agents, 2))
        for a, i in zip(self.agents, acting):
            force[i] = np.clip(np.asarray(actions[a], dtype=np.float32), -1.0, 1.0)
        active = self._active
        pos, vel = self._pos, self._vel
        modes = self._modes(pos)
        k, c = _GAIN[modes][:, None], _DRAG[modes][:, None]
        current = np.where((modes == WATER)[:, None], _CURRENT, 0.0)
        current = current + wake_current(pos, vel, active & (modes == WATER), self.wake)
        noise = self._np_random.standard_normal((self.n_agents, 2))
        new_vel = vel + (DT * (k * force - c * (vel - current)) + NOISE * noise)  # PointMass's rounding
        new_pos = pos + DT * new_vel
        new_vel[~active], new_pos[~active] = vel[~active], pos[~active]  # finished agents stay put
        if self.collisions:
            collide(new_pos, new_vel, active)
        outside = (new_pos < 0.0) | (new_pos > SIZE)
        new_pos = np.clip(new_pos, 0.0, SIZE)
        new_vel[outside] = 0.0
        self._pos, self._vel = new_pos, new_vel
        self._t += 1
        dist = np.array([math.hypot(*g) for g in (self._goal - new_pos).tolist()])  # math's, as PointMass
        arrived = dist < GOAL_RADIUS
        truncate = self._t >= self.max_cycles
        self._active = active & ~arrived  # o_{t+1} shows who is in the arena for the next step
        new_modes = self._modes(new_pos)
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for a, i in zip(self.agents, acting):
            obs[a] = self._obs(i)
            rewards[a] = float(-0.1 * dist[i] + (10.0 if arrived[i] else 0.0))
            terms[a] = bool(arrived[i])
            truncs[a] = bool(truncate)
            infos[a] = {"mode": int(new_modes[i])}
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        if truncate:
            self._active[:] = False
        return obs, rewards, terms, truncs, infos

    def _obs(self, i: int) -> np.ndarray:
        out = np.zeros(OWN_DIMS + OTHER_DIMS * (self.n_agents - 1), dtype=np.float32)
        (x, y), (vx, vy), (gx, gy) = self._pos[i], self._vel[i], self._goal[i]
        out[:OWN_DIMS] = (x, y, vx, vy, gx - x, gy - y)
        slot = OWN_DIMS
        for j in range(self.n_agents):
            if j == i:
                continue
            if self._active[j]:
                dx, dy = self._pos[j] - self._pos[i]
                out[slot:slot + OTHER_DIMS] = (1.0, dx, dy, self._vel[j, 0], self._vel[j, 1])
            slot += OTHER_DIMS
        return out

    @staticmethod
    def reward_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched reward of one agent's transitions (N, d), (N, 2), (N, d) -> (N,), as ``step``
        (PointMass's: it reads the goal vector, dims 4 and 5)."""
        return PointMassEnv.reward_fn(obs, action, next_obs)

    @staticmethod
    def termination_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched termination (N,) bool of one agent's transitions: it reached its goal."""
        return PointMassEnv.termination_fn(obs, action, next_obs)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        scale = 3
        img = np.repeat(np.repeat(COLOURS[self.grid[::-1]], scale, axis=0), scale, axis=1)
        for i in range(self.n_agents):
            colour = AGENT_COLOURS[i % len(AGENT_COLOURS)]
            marks = [(self._goal[i], (colour // 2 + 120).astype(np.uint8), 1)]
            if self._active[i] or not self.agents:
                marks.append((self._pos[i], colour, 2))
            for (px, py), rgb, half in marks:
                col = int(px / SIZE * (GRID * scale - 1))
                row = GRID * scale - 1 - int(py / SIZE * (GRID * scale - 1))
                img[max(row - half, 0): row + half + 1, max(col - half, 0): col + half + 1] = rgb
        return img

    def close(self) -> None:
        pass


class MeetingWaypointPolicy(WaypointPolicy):
    """One agent's behaviour policy: PointMass's waypoint steering (``WaypointPolicy``), where a new
    waypoint is, with probability ``MEET``, another agent in the arena, followed (the waypoint is
    the point ``FOLLOW`` short of it) until the waypoint's 40 steps are up (card)."""

    def __init__(self, env: MultiPointMassEnv, seed: int | list[int], agent: str):
        self.agent = env.unwrapped.agent_index[agent]
        self.chase: int | None = None
        super().__init__(env, seed)

    def _draw(self) -> np.ndarray:
        others = [j for j in np.flatnonzero(self.env._active) if j != self.agent]
        self.chase = None
        if others and self.rng.uniform() < MEET:
            self.chase = int(others[self.rng.integers(len(others))])
            return self.env._pos[self.chase].copy()
        return super()._draw()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.chase is not None and self.env._active[self.chase]:
            other, me = self.env._pos[self.chase], self.env._pos[self.agent]
            away = me - other
            self.target = other + FOLLOW * away / max(float(np.hypot(*away)), 1e-9)
        return super().__call__(obs)


def behaviour_policy(env: MultiPointMassEnv, seed: int, agent: str) -> MeetingWaypointPolicy:
    """Agent ``agent``'s policy for the episode reset with ``seed`` (each agent its own stream)."""
    return MeetingWaypointPolicy(env, [seed, env.unwrapped.agent_index[agent]], agent)
