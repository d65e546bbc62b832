"""bouncing-ball: REDSDS's 1-D bouncing ball, a two-mode system with no actions.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``bouncing-ball`` | ``modebench/BouncingBall-v0`` | Box(-2, 12, (1,)) the noisy position | Box(-1, 1, (0,)) none | ``down``, ``up`` |

Source protocol: the bouncing-ball data of REDSDS (Ansari et al. 2021, "Deep Explicit Duration
Switching Models", notebook ``data/bouncingball.ipynb`` of amazon-science/redsds). A ball moves
at a constant speed between a floor at 0 and a ceiling at ``height`` = 10:

- reset: position ``y ~ randint(height)`` (an integer 0..9), velocity ``v = s * speed`` with a
  fair sign ``s`` and ``speed ~ U(speed_low, speed_high)``; REDSDS's ``v ~ U(-0.5, 0.5)`` is
  ``(speed_low, speed_high) = (0, 0.5)``.
- step: ``y <- y + v``; then if ``y > height`` or ``y < 0``, ``v <- -v`` (as in REDSDS the ball
  is not reflected back inside: it may overshoot the wall by less than ``|v|``).
- observation: ``y + N(0, 0.1^2)``, clipped to the observation box (never reached: the position
  stays within ``[-speed_high, height + speed_high]``).

Modes: ``info["mode"]`` is the direction of the velocity that moves the ball on from the
position just observed, REDSDS's label ``z = 0 if v < 0 else 1``: ``down`` (0) and ``up`` (1).
So the mode of transition t (o_t -> o_{t+1}) is the sign of o_{t+1} - o_t up to noise, and
it flips exactly at the step whose position lies beyond a wall. The speed is constant within
an episode and unknown, so a slow ball's direction is hard to see against the noise in one step:
a single transition gives the mode with probability ``Phi(speed / (0.1 sqrt 2))``, about 0.89
averaged over REDSDS's speeds (``bench diagnose --profile quick``: 0.87); filtering over several
steps does better.

Task: none. The env has no actions (an empty action space) and no control task (``rl_steps`` = 0
in every profile): reward 0 every step, never terminates (the time limit, T = 100 as in REDSDS,
truncates). ``reward_fn`` and ``termination_fn`` return those zeros and Falses.

Variants: the speed distribution, so the bounce rate, and with it the mode-transition
structure, differs. Offline ``slow`` (speed ~ U(0, 0.25): 0 to 3 bounces in 100 steps, 1.3 on
average) and ``fast`` (U(0.25, 0.5): 2 to 5, 3.7 on average); an even mixture of the two is
REDSDS's training distribution. The held-out active variant ``active-redsds`` is REDSDS's
distribution itself, U(0, 0.5). Both modes occur in every variant.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from envs._common import never_terminates, no_reward

MODE_NAMES = ("down", "up")
HEIGHT = 10
NOISE = 0.1
OBS_MARGIN = 2.0  # the observation box is [-margin, height + margin]


class BouncingBallEnv(gym.Env):
    """A ball bouncing between 0 and ``height``; ``info["mode"]`` is its direction (0 down, 1 up)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    mode_names = MODE_NAMES

    def __init__(self, speed_low: float = 0.0, speed_high: float = 0.5, height: int = HEIGHT,
                 noise: float = NOISE, render_mode: str | None = None):
        if not 0.0 <= speed_low <= speed_high <= 1.0:
            raise ValueError(f"need 0 <= speed_low <= speed_high <= 1, got {speed_low}, {speed_high}")
        self.speed_low = speed_low
        self.speed_high = speed_high
        self.height = int(height)
        self.noise = noise
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-OBS_MARGIN, self.height + OBS_MARGIN, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (0,), np.float32)
        self._y = 0.0
        self._v = 0.0

    @property
    def mode(self) -> int:
        return 0 if self._v < 0 else 1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._y = float(self.np_random.integers(self.height))
        speed = self.np_random.uniform(self.speed_low, self.speed_high)
        self._v = float(speed if self.np_random.random() < 0.5 else -speed)
        return self._obs(), {"mode": self.mode}

    def step(self, action):
        self._y += self._v
        if self._y > self.height or self._y < 0:
            self._v = -self._v
        return self._obs(), 0.0, False, False, {"mode": self.mode}

    def _obs(self) -> np.ndarray:
        y = self._y + self.noise * self.np_random.standard_normal()
        return np.clip(np.array([y], dtype=np.float32), self.observation_space.low, self.observation_space.high)

    reward_fn = staticmethod(no_reward)

    termination_fn = staticmethod(never_terminates)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        size = 64
        img = np.full((size, size, 3), 235, np.uint8)
        img[-2:], img[:2] = (90, 90, 90), (90, 90, 90)  # floor and ceiling
        row = size - 3 - int(np.clip(self._y / self.height, 0.0, 1.0) * (size - 6))
        colour = (200, 40, 40) if self.mode == 1 else (40, 60, 200)
        img[max(row - 2, 0) : row + 3, size // 2 - 2 : size // 2 + 3] = colour
        return img


def behaviour_policy(env: gym.Env, seed: int):
    """The empty action: the ball moves on its own."""
    empty = np.zeros(env.action_space.shape, dtype=np.float32)
    return lambda obs: empty
