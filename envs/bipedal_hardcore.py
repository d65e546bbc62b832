"""bipedal-hardcore: gymnasium's BipedalWalkerHardcore-v3 with the terrain under the hull as the mode.

Mode = terrain under the hull; identifiable from observations (0.96), not distinct in the
walker's own dynamics (``EnvSpec.observational_modes``; measured below). The terrain is kept as
the SWMPO paper used it: its modes are observational, a different kind of mode-switching than
the other envs' physics regimes, and the suite's contract tests check what holds for it.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``bipedal-hardcore`` | ``modebench/BipedalHardcore-v0`` | Box(32,) | Box(-1, 1, (4,)) | 4 (below) |

Observation: entries 0..23 are gymnasium's (hull angle and velocities, joint angles and speeds,
leg contacts, 10 lidar ranges ahead); 24..28 five rear rangefinders; 29 ``progress``; 30
``fallen``; 31 ``finished`` (below). Action: hip and knee motor speeds, as in gymnasium.

Physics, terrain generator, gymnasium's 24 observation entries and reward are
``BipedalWalker(hardcore=True)`` unchanged. The class is a subclass rather than a
``gymnasium.Wrapper`` so that ``env.unwrapped`` (where the suite reads ``mode_names``,
``reward_fn`` and ``termination_fn``, and check_env reads the RNG) is this class; it also inherits
``RecordConstructorArgs``. The label replay depends on the generator's exact sequence of random
draws, so gymnasium is pinned (``gymnasium==1.4.0``, ``GYMNASIUM_VERSION``).

Modes: the generator's state of the terrain column under the hull centre at o_t, so the label of
transition t is the terrain in force when a_t is taken. The env never stores these states: at each
reset the RNG state is copied before the terrain is generated (a fresh seeding for a seeded reset,
a deep copy otherwise) and the generator's sequence of draws is replayed in pure Python
(``replay_terrain``); the replayed heights must equal the env's ``terrain_y`` exactly, which every
reset asserts. What distinguishes the modes physically:

| mode | terrain | what the walker meets |
|------|---------|-----------------------|
| grass | smooth random slope | walks; the rangefinders see a smooth profile |
| stump | a box 1 or 2 columns wide and as high | feet hit it or stand on it; short downward ranges |
| stairs | 3 or 4 steps, 4 columns each, up or down | feet hit risers or drop down steps; stepped profile |
| pit | 2 or 3 columns sunk by 4 columns, between two walls | the legs drop in, the hull falls onto the edge |

Added observation entries. Gymnasium's lidar only looks ahead (0 to 1.35 rad from the vertical),
so the terrain behind the hull centre, half of what is "under the hull", is unobserved; entries
24..28 are vertical ranges (fractions of the lidar range) from the hull down to the topmost
terrain surface 0.25, 0.75, 1.25, 1.75 and 2.5 units behind the hull centre. They are read from a
height map built from the replay at reset (no ray casting, to keep the overhead low); a test checks
it against Box2D ray casts. Without them a random forest on [o, a, o' - o] identified the mode
with 0.88 accuracy, with them 0.95 (majority share 0.64; 300 offline, 100 active episodes).
Entries 29..31 make reward and termination exact functions of (o, a, o'): ``progress`` = 6 *
(hull x change over the step), the normalisation of the hull velocity entry; ``fallen`` = 1 when
the hull touched the ground or left the terrain on the left (reward -100, terminated);
``finished`` = 1 past the finish line (terminated). No absolute position is observed.

Dynamics entries and how distinct the modes are. ``env.dynamics_dims`` = 0..13, the walker's own
state (hull angle, angular velocity, vx, vy; per leg hip and knee angle and speed, contact); the
lidar and rear ranges change with the terrain's geometry as the walker moves (as lidar-racing's
LiDAR does), ``progress`` repeats vx and ``fallen``/``finished`` are flags. All four terrains are
the same rigid Box2D ground with the same friction: they differ only in geometry, and the geometry
is in the observation, so the mode is a property of o rather than of the map (o, a) -> o'. Measured
(forests as in ``bench.diagnostics``; 300 offline episodes per variant, 30 active episodes): the mode
follows from o alone with accuracy 0.96; a forest for o' - o on dims 0..13 has the same error without
the mode as with it as an extra input (0.314/0.398/0.288/0.307 vs 0.314/0.397/0.286/0.307 for
grass/stump/stairs/pit), and one forest on all modes predicts each mode at least as well as that
mode's own forest (own 0.321/0.428/0.372/0.382). So per-mode forward models are only weakly
distinct (own error 0.80 to 1.26 times the best other model's at the quick budget, where the suite
asks < 0.7), so the contract tests check that o alone identifies the mode (``bench diagnose``
reports both) instead of distinct forward models. Labelling
by the terrain under the hull's whole length, under the feet or under hull and feet, labelling by
o_{t+1}, five times the data, balanced mode samples, and behaviour policies with more action noise
or obstacle-heavy starts were measured too: in each, some mode's own model was at best 0.97 times
the best other model's error (see ``WEAK_DISTINCTNESS`` in tests/test_envs.py).

Task: gymnasium's: walk right. Reward ``130/30 * dx - 5 (|angle'| - |angle|) - 0.028 sum|a|``, or
-100 on a fall; a fall or reaching the end terminates.

Start positions and variants. Random actions never leave the flat start pad and gymnasium's
heuristic walker falls at the first obstacle, so each reset chooses where the walker starts: with
probabilities ``start_mix`` = (pad, stump, stairs, pit) on the start pad as gymnasium does, or
at a uniformly drawn obstacle of that kind, uniformly from ``start_lead`` columns before it to its
far end, dropped from just above the highest terrain under the walker. Reset then takes one more
zero-action step (gymnasium's reset ends with one too) so the observation is of the final start.
``info["start"]`` names the choice (0 pad, 1 stump, 2 stairs, 3 pit). The terrain is gymnasium's for a seed mixed from (``layout_seed``, reset seed), so layouts
see different terrains for the same reset seeds. Offline variants (see ``envs/__init__.py``)
differ in which obstacle kinds the walker meets first and how often; the held-out active variant
has another mix (pit-heavy) and layout seed. Every terrain holds every obstacle kind (almost
surely), so the active modes are a subset of the offline ones. The behaviour policy is gymnasium's
heuristic walker with per-episode Gaussian action noise.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from typing import Any, NamedTuple

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # headless rgb_array rendering with pygame

import Box2D
import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d import bipedal_walker as bw
from gymnasium.utils import EzPickle, RecordConstructorArgs, seeding

GYMNASIUM_VERSION = "1.4.0"  # the replay below mirrors this version's _generate_terrain
MODE_NAMES = ("grass", "stump", "stairs", "pit")
GRASS, STUMP, STAIRS, PIT = range(4)
START_KINDS = ("pad", "stump", "stairs", "pit")
PROGRESS_SCALE = 0.3 * (bw.VIEWPORT_W / bw.SCALE)  # = 6, the same normalisation as obs[2] * FPS
FINISH_X = (bw.TERRAIN_LENGTH - bw.TERRAIN_GRASS) * bw.TERRAIN_STEP
TORQUE_COST = 0.00035 * bw.MOTORS_TORQUE
PROGRESS, FALLEN, FINISHED = 29, 30, 31  # observation indices of the added entries
OBS_DIM = 32
DYNAMICS_DIMS = tuple(range(14))  # gymnasium's hull and joint entries; not the lidar (14..23) or ours


class Terrain(NamedTuple):
    """A replayed terrain.

    Attributes:
        states: (TERRAIN_LENGTH,) int generator state per column (0 grass, 1 stump, 2 stairs, 3 pit).
        y: (TERRAIN_LENGTH,) float heights of the ground polyline; must equal the env's ``terrain_y``.
        boxes: (K, 3) float ``(x0, x1, top)`` of the solid polygons (stumps, stair steps, pit walls).
    """

    states: np.ndarray
    y: np.ndarray
    boxes: np.ndarray


def replay_terrain(rng: np.random.Generator, hardcore: bool = True) -> Terrain:
    """Replay ``BipedalWalker._generate_terrain``'s draws from ``rng`` (positioned as at its start)."""
    # Mirrors gymnasium 1.4.0 statement by statement (same float operations, same draws).
    step = bw.TERRAIN_STEP
    state, velocity, y = GRASS, 0.0, bw.TERRAIN_HEIGHT
    counter, oneshot = bw.TERRAIN_STARTPAD, False
    stair_steps, stair_width, stair_height, original_y = 0, 0, 0, 0
    states, ys, boxes = [], [], []
    for i in range(bw.TERRAIN_LENGTH):
        x = i * step
        if state == GRASS and not oneshot:
            velocity = 0.8 * velocity + 0.01 * np.sign(bw.TERRAIN_HEIGHT - y)
            if i > bw.TERRAIN_STARTPAD:
                velocity += rng.uniform(-1, 1) / bw.SCALE
            y += velocity
        elif state == PIT and oneshot:
            counter = rng.integers(3, 5)
            boxes += [(x, x + step, y), (x + counter * step, x + (counter + 1) * step, y)]
            counter += 2
            original_y = y
        elif state == PIT and not oneshot:
            y = original_y
            if counter > 1:
                y -= 4 * step
        elif state == STUMP and oneshot:
            counter = rng.integers(1, 3)
            boxes.append((x, x + counter * step, y + counter * step))
        elif state == STAIRS and oneshot:
            stair_height = +1 if rng.random() > 0.5 else -1
            stair_width = rng.integers(4, 5)
            stair_steps = rng.integers(3, 5)
            original_y = y
            for k in range(stair_steps):
                x0 = x + k * stair_width * step
                boxes.append((x0, x0 + stair_width * step, y + k * stair_height * step))
            counter = stair_steps * stair_width
        elif state == STAIRS and not oneshot:
            s = stair_steps * stair_width - counter - stair_height
            n = s / stair_width
            y = original_y + (n * stair_height) * step
        oneshot = False
        states.append(int(state))
        ys.append(y)
        counter -= 1
        if counter == 0:
            counter = rng.integers(bw.TERRAIN_GRASS // 2, bw.TERRAIN_GRASS)
            if state == GRASS and hardcore:
                state = rng.integers(1, 4)  # 1..3: stump, stairs, pit
            else:
                state = GRASS
            oneshot = True
    boxes_array = np.asarray(boxes, np.float64).reshape(-1, 3)
    return Terrain(np.asarray(states, np.int64), np.asarray(ys, np.float64), boxes_array)


SURFACE_DX = bw.TERRAIN_STEP / 8  # resolution of the height map the rear rangefinders read


def surface_profile(terrain: Terrain) -> np.ndarray:
    """Height of the topmost solid surface at x = (j + 0.5) * SURFACE_DX, the ground a vertical ray hits."""
    x = (np.arange(bw.TERRAIN_LENGTH * 8) + 0.5) * SURFACE_DX
    height = np.interp(x, np.arange(bw.TERRAIN_LENGTH) * bw.TERRAIN_STEP, terrain.y)
    for x0, x1, top in terrain.boxes:
        inside = (x >= x0) & (x < x1)
        height[inside] = np.maximum(height[inside], top)
    return height


def obstacles(states: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of non-grass columns as (kind, first column, end column exclusive)."""
    runs, i, n = [], 0, len(states)
    while i < n:
        j = i
        while j < n and states[j] == states[i]:
            j += 1
        if states[i] != GRASS:
            runs.append((int(states[i]), i, j))
        i = j
    return runs


# Rear rangefinders: vertical distances (as fractions of the lidar range) from the hull down to the
# ground at these distances behind the hull centre; gymnasium's lidar only looks ahead.
REAR_OFFSETS = (0.25, 0.75, 1.25, 1.75, 2.5)


class BipedalHardcoreEnv(bw.BipedalWalker, RecordConstructorArgs):
    """BipedalWalkerHardcore with ``info["mode"]`` = terrain under the hull, at reset and every step."""

    mode_names = MODE_NAMES

    def __init__(
        self,
        layout_seed: int = 0,
        render_mode: str | None = None,
        start_mix: tuple[float, float, float, float] = (0.1, 0.3, 0.3, 0.3),
        start_lead: int = 6,
    ) -> None:
        RecordConstructorArgs.__init__(
            self, layout_seed=layout_seed, render_mode=render_mode, start_mix=start_mix, start_lead=start_lead
        )
        super().__init__(render_mode=render_mode, hardcore=True)
        EzPickle.__init__(self, layout_seed, render_mode, start_mix, start_lead)
        mix = np.asarray(start_mix, dtype=np.float64)
        if mix.shape != (4,) or (mix < 0).any() or mix.sum() <= 0:
            raise ValueError(f"start_mix must be 4 weights >= 0 (pad, stump, stairs, pit), got {start_mix}")
        self.layout_seed = int(layout_seed)
        self.start_mix = mix / mix.sum()
        self.start_lead = int(start_lead)
        extra_low = np.array([0.0] * len(REAR_OFFSETS) + [-5.0, 0.0, 0.0], dtype=np.float32)
        extra_high = np.array([1.0] * len(REAR_OFFSETS) + [5.0, 1.0, 1.0], dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            np.concatenate([self.observation_space.low, extra_low]),
            np.concatenate([self.observation_space.high, extra_high]),
            dtype=np.float32,
        )
        self.terrain_replay: Terrain | None = None
        self.column_states = np.zeros(bw.TERRAIN_LENGTH, dtype=np.int64)
        self.surface = np.zeros(bw.TERRAIN_LENGTH * 8)
        self.start_kind = 0
        self._in_reset = False
        # The walker's own state (hull angle and velocities, joint angles and speeds, contacts): the
        # lidar and rear rangefinders change with the terrain's geometry as the walker moves, as the
        # LiDAR ranges of lidar-racing do, so forward-model diagnostics leave them out.
        self.dynamics_dims = DYNAMICS_DIMS

    # -- labels ---------------------------------------------------------------------------------
    def mode_at(self, x: float) -> int:
        """Mode of the terrain column under world x."""
        col = min(max(int(x / bw.TERRAIN_STEP), 0), bw.TERRAIN_LENGTH - 1)
        return int(self.column_states[col])

    def _info(self) -> dict[str, Any]:
        return {"mode": self.mode_at(float(self.hull.position[0])), "start": self.start_kind}

    # -- reset ------------------------------------------------------------------------------------
    def _terrain_seed(self, seed: int) -> int:
        return int(np.random.SeedSequence([self.layout_seed, seed]).generate_state(1, np.uint32)[0])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        inner_seed = None if seed is None else self._terrain_seed(seed)
        # The RNG state the terrain generator will start from: a fresh seeding, or a copy.
        rng = seeding.np_random(inner_seed)[0] if inner_seed is not None else copy.deepcopy(self.np_random)
        self.terrain_replay = replay_terrain(rng)
        self.column_states = self.terrain_replay.states
        self.surface = surface_profile(self.terrain_replay)
        # A fresh Box2D world per reset: a reused one keeps contact and broad-phase state from the
        # last episode, so a used instance diverged from a fresh one under the same seed after
        # ~40-130 steps. gymnasium's reset then finds nothing to destroy and builds in the new world.
        self._destroy()
        self.world = Box2D.b2World()
        self._in_reset = True
        try:
            super().reset(seed=inner_seed)
        finally:
            self._in_reset = False
        if not np.array_equal(self.terrain_replay.y, np.asarray(self.terrain_y, dtype=np.float64)):
            raise RuntimeError(
                f"terrain replay diverged from gymnasium's generator (installed {gym.__version__}, "
                f"replay written for {GYMNASIUM_VERSION})"
            )
        self._place_walker()
        obs, *_ = self._step(np.zeros(4))
        return obs, self._info()

    def _place_walker(self) -> None:
        """Move the walker to a start drawn from ``start_mix`` (the pad: gymnasium's start)."""
        rng = self.np_random
        kind = int(rng.choice(4, p=self.start_mix))
        runs = [r for r in obstacles(self.column_states) if r[0] == kind and r[2] < bw.TERRAIN_LENGTH - 15]
        self.start_kind = kind
        if kind == 0 or not runs:
            self.start_kind = 0
            return
        _, first, end = runs[int(rng.integers(len(runs)))]
        col = rng.uniform(first - self.start_lead, end)
        x = (col + 0.5) * bw.TERRAIN_STEP
        top = self.surface_height(np.linspace(x - 1.1, x + 1.2, 40)).max()  # clear of the whole walker
        dx = x - float(self.hull.position[0])
        dy = top - bw.TERRAIN_HEIGHT + 0.05
        for body in [self.hull, *self.legs]:
            body.position = (body.position[0] + dx, body.position[1] + dy)
            body.awake = True

    def surface_height(self, x: np.ndarray) -> np.ndarray:
        """Height of the topmost terrain surface at world x (from the replay, no ray casting)."""
        j = np.clip((np.asarray(x) / SURFACE_DX).astype(np.int64), 0, len(self.surface) - 1)
        return self.surface[j]

    # -- step -------------------------------------------------------------------------------------
    def _step(self, action):
        x0 = float(self.hull.position[0])
        obs, reward, terminated, truncated, info = super().step(action)
        x1, y1 = self.hull.position
        out = np.empty(OBS_DIM, dtype=np.float32)
        out[:24] = obs
        surface, last = self.surface, len(self.surface) - 1
        for k, offset in enumerate(REAR_OFFSETS):  # scalar Python: cheaper than numpy for 5 values
            j = min(max(int((x1 - offset) / SURFACE_DX), 0), last)
            out[24 + k] = min(max((y1 - surface[j]) / bw.LIDAR_RANGE, 0.0), 1.0)
        out[PROGRESS] = PROGRESS_SCALE * (x1 - x0)
        out[FALLEN] = self.game_over or x1 < 0
        out[FINISHED] = x1 > FINISH_X
        return out, reward, terminated, truncated, info

    def step(self, action):
        if self._in_reset:  # gymnasium's reset ends with one zero-action step
            return super().step(action)
        obs, reward, terminated, truncated, _ = self._step(action)
        info = self._info()
        return obs, float(reward), terminated, truncated, info

    # -- model-based RL -----------------------------------------------------------------------------
    @staticmethod
    def reward_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched reward, (N, 32), (N, 4), (N, 32) -> (N,), as ``step`` computes it."""
        obs, action, next_obs = (np.asarray(v, dtype=np.float64) for v in (obs, action, next_obs))
        dx = next_obs[:, PROGRESS] / PROGRESS_SCALE
        reward = 130.0 * dx / bw.SCALE - 5.0 * (np.abs(next_obs[:, 0]) - np.abs(obs[:, 0]))
        reward -= TORQUE_COST * np.clip(np.abs(action), 0, 1).sum(axis=1)
        return np.where(next_obs[:, FALLEN] > 0.5, -100.0, reward)

    @staticmethod
    def termination_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched termination, (N,) bool: fell or finished."""
        next_obs = np.asarray(next_obs)
        return (next_obs[:, FALLEN] > 0.5) | (next_obs[:, FINISHED] > 0.5)


def behaviour_policy(env: gym.Env, seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """Gymnasium's heuristic walker with per-episode speed and Gaussian action noise.

    Built after each reset. Together with the env's start-position choice it visits every mode;
    the heuristic keeps its own gait state, so one is made per episode.
    """
    rng = np.random.default_rng(seed)
    walker = bw.BipedalWalkerHeuristics()
    walker.a = np.zeros(4)
    noise = rng.uniform(0.05, 0.4)

    def policy(obs: np.ndarray) -> np.ndarray:
        a = walker.step_heuristic(obs) + noise * rng.standard_normal(4)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    return policy
