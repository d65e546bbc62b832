"""three-mode: REDSDS's three-mode switching linear system with explicit durations; no actions.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``three-mode`` | ``modebench/ThreeMode-v0`` | Box(-20, 20, (1,)) the emission y | Box(-1, 1, (0,)) none | ``mode-0``, ``mode-1``, ``mode-2`` |

Source protocol: the 3-mode system of REDSDS (Ansari et al. 2021, "Deep Explicit Duration
Switching Models", notebook ``data/3modesystem.ipynb`` of amazon-science/redsds, after pyslds'
example). A recurrent-free SLDS with a 2-D latent x, a 1-D emission y and an explicit-duration
(semi-Markov) switch z:

- parameters: drawn once as REDSDS draws them from ``np.random.seed(42)`` (``system_seed``), so
  they are REDSDS's numbers: mode k's dynamics ``A_k = Q_k (0.99 R(theta_k)) Q_k^T``, a rotation
  by ``theta_k = 0, pi/8, pi/4`` conjugated by a random orthogonal ``Q_k``, with offset ``b_0 = 0``,
  ``b_k ~ 0.25 N(0, I)``; per-mode emission ``C_k ~ N(0, I)`` (1 x 2) and ``d_k ~ randint(3)``.
- durations: a segment of mode k lasts ``D + 1`` steps, ``D ~ rho_k`` on 0..19 (REDSDS's table:
  mode 0 lasts 6, 11, 16 or 20 steps, mode 1 8, 17, 19 or 20, mode 2 13, 16, 18 or 20), so at
  most ``D_MAX`` = 20. The count ``c`` (REDSDS's counter, ``info["duration_count"]``) goes up
  with probability ``1 - rho_k(c) / rho_k(>= c)``, else resets to 0 and the next segment's mode is
  drawn from row z of the transition matrix (self-transitions allowed, so a run of one mode may
  be several segments long).
- reset: ``z ~ randint(3)``, ``c = 0``, ``x ~ N((2, 0), 0.1^2 I)``.
- emission at every step: ``y = C_z x + d_z + N(0, 0.2^2)`` (clipped to the observation box,
  never reached in practice: |y| stays below about 10).
- step: update (c, z) as above, then ``x <- A_z x + b_z + N(0, 0.1^2 I)`` under the new z, then
  emit. This is REDSDS's order: the label of observation t is the mode that emitted it, and the
  transition o_t -> o_{t+1} is labelled ``modes[t]`` as everywhere in the suite.

Modes: ``info["mode"]`` = z. Mode 0 contracts towards the origin without turning (theta 0), mode
1 turns by pi/8 and mode 2 by pi/4 per step, about their own fixed points; their emissions
differ too. The latent is never observed, so no single transition identifies a mode: a method
has to filter over several steps.

Task: none. No actions (an empty action space), no control task (``rl_steps`` = 0): reward 0,
never terminates (the time limit, T = 200 as in REDSDS, truncates); ``reward_fn`` and
``termination_fn`` return those zeros and Falses.

Variants: the transition matrix between segments; the modes' dynamics, emissions and duration
distributions are the same in all. Offline ``cyclic`` (0 -> 1 -> 2 -> 0 with probability 0.8)
and ``reverse`` (0 -> 2 -> 1 -> 0 with 0.8); the held-out active variant ``active-redsds`` is
REDSDS's matrix ``[[0.1, 0.2, 0.7], [0.3, 0.5, 0.2], [0.3, 0.3, 0.4]]``. All three modes occur
in every variant.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from envs._common import never_terminates, no_reward

MODE_NAMES = ("mode-0", "mode-1", "mode-2")
K = 3
X_DIM = 2
D_MAX = 20
LATENT_NOISE = 0.1
EMISSION_NOISE = 0.2
OBS_LIMIT = 20.0
REDSDS_TRANSITIONS = ((0.1, 0.2, 0.7), (0.3, 0.5, 0.2), (0.3, 0.3, 0.4))
CYCLIC_TRANSITIONS = ((0.1, 0.8, 0.1), (0.1, 0.1, 0.8), (0.8, 0.1, 0.1))
REVERSE_TRANSITIONS = ((0.1, 0.1, 0.8), (0.8, 0.1, 0.1), (0.1, 0.8, 0.1))


def duration_weights() -> np.ndarray:
    """REDSDS's (K, D_MAX) duration distributions rho[k, D]: a segment lasts D + 1 steps."""
    rho = np.zeros((K, D_MAX))
    for k, weights in enumerate(({5: 2, 10: 5, 15: 7, 19: 3}, {7: 5, 16: 8, 18: 6, 19: 1},
                                 {12: 3, 15: 7, 17: 5, 19: 2})):
        for d, w in weights.items():
            rho[k, d] = w
    return rho / rho.sum(-1, keepdims=True)


def stay_probabilities(rho: np.ndarray) -> np.ndarray:
    """(K, D_MAX) probability that a segment at count c goes on: 1 - rho(c) / rho(>= c)."""
    tail = np.cumsum(rho[:, ::-1], 1)[:, ::-1]
    with np.errstate(invalid="ignore", divide="ignore"):
        stay = 1.0 - np.where(tail > 0, rho / tail, 1.0)
    return stay


def redsds_system(system_seed: int = 42) -> dict[str, np.ndarray]:
    """The modes' parameters, drawn in REDSDS's order from ``np.random.seed(system_seed)``:
    A (K, 2, 2), b (K, 2), C (K, 1, 2), d (K, 1)."""
    rng = np.random.RandomState(system_seed)  # the legacy stream np.random.seed drives
    thetas = np.linspace(0.0, np.pi / 4.0, K)
    A = []
    for theta in thetas:
        rot = 0.99 * np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        q = np.linalg.qr(rng.randn(X_DIM, X_DIM))[0]
        A.append(q @ rot @ q.T)
    b = [np.zeros(X_DIM)] + [0.25 * rng.randn(1, X_DIM)[0] for _ in range(K - 1)]
    C = [rng.randn(1, X_DIM) for _ in range(K)]
    d = [rng.randint(3, size=(1, 1))[0].astype(np.float64) for _ in range(K)]
    return {"A": np.stack(A), "b": np.stack(b), "C": np.stack(C), "d": np.stack(d)}


class ThreeModeEnv(gym.Env):
    """REDSDS's 3-mode explicit-duration SLDS; ``info["mode"]`` = z, ``info["duration_count"]`` = c."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    mode_names = MODE_NAMES

    def __init__(self, transitions: tuple[tuple[float, ...], ...] = REDSDS_TRANSITIONS, system_seed: int = 42,
                 render_mode: str | None = None):
        tr = np.asarray(transitions, dtype=np.float64)
        if tr.shape != (K, K) or (tr < 0).any() or not np.allclose(tr.sum(1), 1.0):
            raise ValueError(f"transitions must be a {K}x{K} row-stochastic matrix, got {transitions}")
        self.transitions = tr
        self.system_seed = system_seed
        self.render_mode = render_mode
        self.system = redsds_system(system_seed)
        self.rho = duration_weights()
        self.stay = stay_probabilities(self.rho)
        self.observation_space = gym.spaces.Box(-OBS_LIMIT, OBS_LIMIT, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (0,), np.float32)
        self._x = np.zeros(X_DIM)
        self._z = 0
        self._c = 0
        self._y = np.zeros(1)

    def _info(self) -> dict[str, int]:
        return {"mode": int(self._z), "duration_count": int(self._c)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._z, self._c = int(self.np_random.integers(K)), 0
        self._x = np.array([2.0, 0.0]) + LATENT_NOISE * self.np_random.standard_normal(X_DIM)
        return self._emit(), self._info()

    def step(self, action):
        if self.np_random.random() < self.stay[self._z, self._c]:
            self._c += 1
        else:
            self._c = 0
            self._z = int(self.np_random.choice(K, p=self.transitions[self._z]))
        s = self.system
        self._x = s["A"][self._z] @ self._x + s["b"][self._z] + LATENT_NOISE * self.np_random.standard_normal(X_DIM)
        return self._emit(), 0.0, False, False, self._info()

    def _emit(self) -> np.ndarray:
        s = self.system
        self._y = s["C"][self._z] @ self._x + s["d"][self._z] + EMISSION_NOISE * self.np_random.standard_normal(1)
        return np.clip(self._y, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)

    reward_fn = staticmethod(no_reward)

    termination_fn = staticmethod(never_terminates)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        size = 64
        colours = np.array([[200, 40, 40], [40, 120, 200], [60, 160, 60]], np.uint8)
        img = np.full((size, size, 3), 235, np.uint8)
        img[:4] = colours[self._z]  # the mode as a bar along the top
        for value, colour in ((self._x[0], (20, 20, 20)), (self._x[1], (120, 120, 120)), (self._y[0], colours[self._z])):
            row = int(np.clip((1.0 - (value + 10.0) / 20.0) * (size - 1), 6, size - 1))
            img[max(row - 1, 0) : row + 2, :] = colour
        return img


def behaviour_policy(env: gym.Env, seed: int):
    """The empty action: the system evolves on its own."""
    empty = np.zeros(env.action_space.shape, dtype=np.float32)
    return lambda obs: empty
