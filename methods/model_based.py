"""model_based: the MBPO loop (Janner et al. 2019) that model-based control methods share.

``ModelBasedSAC.learn(env_factory, budget, dataset, callback)``:

1. ``_init_world_model(dataset, env)`` builds the world model (it may pre-train on ``dataset``).
2. SB3 SAC (the shared hyperparameters of ``methods.sac``) steps the real env exactly ``budget``
   times. After real step n, once n >= the (clipped) ``sac_learning_starts`` and every
   ``model_update_every`` steps from there:
   a. ``_update_world_model(episodes, n)`` with every real transition so far, as unlabelled
      Episodes (finished ones and the current partial one);
   b. ``rollout_batch_size`` real transitions (not terminal ones) are drawn uniformly, the model's
      state at their next observation comes from ``wm.initial_state(obs, act, next_obs)``, and
      ``model_rollout`` runs the model ``rollout_horizon`` steps from there with the current
      policy's stochastic actions (``rng`` given: the model may sample), rewards and terminations
      from ``env.unwrapped.reward_fn / termination_fn``; a row stops when it terminates, and is
      dropped when its prediction is not finite or leaves the real next observations' range
      widened by half its width on each side. The transitions go to a FIFO model buffer of
      ``model_buffer_size``.
3. Each of SB3's own ``gradient_steps`` SAC updates per real step samples a batch of which
   ``real_ratio`` comes from the real replay buffer and the rest from the model buffer (all real
   until the first rollout); ``MixedReplayBuffer`` does the mixing, SB3's ``train`` is unchanged.

``model_rollout`` is a plain function of the model, the policy and the reward/termination
functions; it is never handed the env, so it cannot step or reset it.

mbrl-lib (PyPI ``mbrl`` 0.2.0) implements this loop but pins gymnasium==0.26.3 and
hydra-core==1.0.3, so it cannot be installed beside the suite's gymnasium 1.4; the loop is
written here on top of SB3 instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from bench.episode import Episode, ModeDataset
from bench.threads import single_threaded
from methods.base import WorldModel
from methods.sac import SAC_DEFAULTS, SACAgent, make_sac, sac_kwargs

Array = np.ndarray

# The loop's hyperparameters, shared with the same names and defaults by every subclass and by
# SWMPO's control task.
LOOP_DEFAULTS: dict[str, Any] = {
    "model_update_every": 250,  # real steps between world-model updates and rollout refills
    "rollout_batch_size": 400,  # branched rollouts per refill
    "rollout_horizon": 30,
    "model_buffer_size": 100_000,
    "real_ratio": 0.05,  # share of real transitions in each SAC batch
}


def _take(state: Any, rows: Array) -> Any:
    """Rows of a model state: None, an array / tensor with a leading batch axis, or a tuple,
    list or dict of those."""
    if state is None:
        return None
    if isinstance(state, (tuple, list)):
        return type(state)(_take(s, rows) for s in state)
    if isinstance(state, dict):
        return {k: _take(v, rows) for k, v in state.items()}
    return state[rows]


def _data_bounds(observations: Array, margin: float = 0.5) -> tuple[Array, Array]:
    """The range of the real observations, widened by ``margin`` of its width on each side."""
    low, high = observations.min(axis=0), observations.max(axis=0)
    pad = margin * (high - low) + 1e-6
    return low - pad, high + pad


def model_rollout(wm: WorldModel, policy: Callable[[Array], Array],
                  reward_fn: Callable[[Array, Array, Array], Array],
                  termination_fn: Callable[[Array, Array, Array], Array],
                  obs: Array, action: Array, next_obs: Array, horizon: int,
                  rng: np.random.Generator, bounds: tuple[Array, Array] | None = None) -> dict[str, Array]:
    """Branched model rollouts from B real transitions (o, a, o'): each starts at o'.

    Args:
        wm: the world model (``initial_state`` once, then ``step`` with ``rng``).
        policy: (n, obs_dim) float32 -> (n, act_dim) env-space actions (sampled).
        reward_fn, termination_fn: the env's batched ``(obs, action, next_obs) -> (n,)``.
        obs, action, next_obs: (B, obs_dim), (B, act_dim), (B, obs_dim) real start transitions.
        horizon: model steps per rollout; a row stops after it terminates.
        rng: passed to ``wm.step``.
        bounds: (low, high) per observation dim; a row whose prediction leaves them is dropped (a
            model extrapolating far outside the data it has seen would poison SAC's targets).

    Returns:
        ``obs``, ``actions``, ``next_obs`` (float32), ``rewards`` (float32), ``terminations``
        (bool) of the N <= B * horizon model transitions, concatenated over steps.
    """
    state = wm.initial_state(obs, action, next_obs)
    cur = np.asarray(next_obs, dtype=np.float32)
    parts: list[tuple[Array, ...]] = []
    for _ in range(horizon):
        if not len(cur):
            break
        act = np.asarray(policy(cur), dtype=np.float32)
        nxt, state = wm.step(state, cur, act, rng)
        nxt = np.asarray(nxt, dtype=np.float32)
        ok = np.isfinite(nxt).all(axis=1)
        if bounds is not None:
            ok &= ((nxt >= bounds[0]) & (nxt <= bounds[1])).all(axis=1)
        if not ok.all():  # a diverged or out-of-range prediction is dropped, never trained on
            cur, act, nxt, state = cur[ok], act[ok], nxt[ok], _take(state, np.flatnonzero(ok))
        rew = np.asarray(reward_fn(cur, act, nxt), dtype=np.float32)
        done = np.asarray(termination_fn(cur, act, nxt), dtype=bool)
        parts.append((cur, act, nxt, rew, done))
        keep = np.flatnonzero(~done)
        cur, state = nxt[keep], _take(state, keep)
    if not parts:
        d, k = np.shape(next_obs)[1], np.shape(action)[1]
        f32 = np.float32
        parts = [(np.zeros((0, d), f32), np.zeros((0, k), f32), np.zeros((0, d), f32), np.zeros(0, f32),
                  np.zeros(0, bool))]
    keys = ("obs", "actions", "next_obs", "rewards", "terminations")
    return {key: np.concatenate([p[i] for p in parts]) for i, key in enumerate(keys)}


class TransitionStore:
    """FIFO ring buffer of model transitions (actions in SAC's [-1, 1] scale)."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.actions = np.zeros((self.capacity, act_dim), np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.rewards = np.zeros(self.capacity, np.float32)
        self.dones = np.zeros(self.capacity, np.float32)
        self.pos, self.size = 0, 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: Array, actions: Array, next_obs: Array, rewards: Array, dones: Array) -> None:
        n = min(len(obs), self.capacity)  # only the newest fit
        if n == 0:
            return
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx], self.actions[idx], self.next_obs[idx] = obs[-n:], actions[-n:], next_obs[-n:]
        self.rewards[idx], self.dones[idx] = rewards[-n:], dones[-n:]
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, rng: np.random.Generator) -> tuple[Array, ...]:
        i = rng.integers(0, self.size, size=n)
        return self.obs[i], self.actions[i], self.next_obs[i], self.dones[i, None], self.rewards[i, None]


class MixedReplayBuffer(ReplayBuffer):
    """SB3's real replay buffer plus a ``TransitionStore`` of model transitions; ``sample``
    draws ``real_ratio`` of each batch from the real data and the rest from the model data."""

    def __init__(self, *args: Any, model_buffer_size: int = 100_000, real_ratio: float = 0.05,
                 seed: int = 0, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.model = TransitionStore(model_buffer_size, int(np.prod(self.obs_shape)), self.action_dim)
        self.real_ratio = real_ratio
        self.rng = np.random.default_rng(seed)

    def sample(self, batch_size: int, env: Any = None) -> ReplayBufferSamples:
        n_model = batch_size - round(self.real_ratio * batch_size) if len(self.model) else 0
        real = super().sample(batch_size - n_model, env)
        if n_model == 0:
            return real
        fake = [self.to_torch(x) for x in self.model.sample(n_model, self.rng)]
        return ReplayBufferSamples(*(torch.cat([r, f]) for r, f in zip(real[:5], fake, strict=True)))


def episodes_from_buffer(rb: ReplayBuffer, unscale: Callable[[Array], Array]) -> list[Episode]:
    """The real transitions in an SB3 replay buffer (one env, not wrapped round) as unlabelled
    Episodes (``episodes_from_transitions``)."""
    n = rb.buffer_size if rb.full else rb.pos
    done, timeout = rb.dones[:n, 0] > 0, rb.timeouts[:n, 0] > 0
    return episodes_from_transitions(rb.observations[:n, 0], unscale(rb.actions[:n, 0]), rb.next_observations[:n, 0],
                                     rb.rewards[:n, 0], done & ~timeout, timeout)


def episodes_from_transitions(obs: Array, act: Array, nxt: Array, rew: Array, terminated: Array,
                              truncated: Array) -> list[Episode]:
    """Consecutive real transitions (N, .) as unlabelled Episodes, split after each terminated or
    truncated step; the last one may be partial."""
    ends = np.flatnonzero(terminated | truncated) + 1
    bounds = zip(np.concatenate([[0], ends]), np.concatenate([ends, [len(obs)]]), strict=True)
    act = np.asarray(act, dtype=np.float32)
    episodes = []
    for s, e in bounds:
        if e > s:
            episodes.append(Episode(
                observations=np.concatenate([obs[s:e], nxt[e - 1 : e]]), actions=act[s:e], rewards=rew[s:e],
                terminations=terminated[s:e], truncations=truncated[s:e], modes=None))
    return episodes


class ModelBasedSAC(SACAgent):
    """MBPO: SAC on a mix of real and model transitions. Subclasses implement the two hooks.

    A ``SACAgent`` (its hyperparameters, storage and deterministic ``act``) whose ``learn`` adds
    the world model.

    Subclasses take every argument below (SAC's shared ones and this loop's) plus their own.
    """

    param_constraints = {
        **SACAgent.param_constraints,
        "model_update_every": "[1, inf)",
        "rollout_batch_size": "[1, inf)",
        "rollout_horizon": "[1, inf)",
        "model_buffer_size": "[1, inf)",
        "real_ratio": "[0, 1]",
    }

    def __init__(
        self,
        model_update_every: int = LOOP_DEFAULTS["model_update_every"],
        rollout_batch_size: int = LOOP_DEFAULTS["rollout_batch_size"],
        rollout_horizon: int = LOOP_DEFAULTS["rollout_horizon"],
        model_buffer_size: int = LOOP_DEFAULTS["model_buffer_size"],
        real_ratio: float = LOOP_DEFAULTS["real_ratio"],
        sac_learning_rate: float = SAC_DEFAULTS["sac_learning_rate"],
        sac_batch_size: int = SAC_DEFAULTS["sac_batch_size"],
        sac_gamma: float = SAC_DEFAULTS["sac_gamma"],
        sac_tau: float = SAC_DEFAULTS["sac_tau"],
        sac_net_width: int = SAC_DEFAULTS["sac_net_width"],
        sac_learning_starts: int = SAC_DEFAULTS["sac_learning_starts"],
        sac_ent_coef: str = SAC_DEFAULTS["sac_ent_coef"],
        gradient_steps: int = SAC_DEFAULTS["gradient_steps"],
        sac_trainer: str = SAC_DEFAULTS["sac_trainer"],
        seed: int = 0,
    ):
        self.model_update_every = model_update_every
        self.rollout_batch_size = rollout_batch_size
        self.rollout_horizon = rollout_horizon
        self.model_buffer_size = model_buffer_size
        self.real_ratio = real_ratio
        SACAgent.__init__(self, sac_learning_rate=sac_learning_rate, sac_batch_size=sac_batch_size,
                          sac_gamma=sac_gamma, sac_tau=sac_tau, sac_net_width=sac_net_width,
                          sac_learning_starts=sac_learning_starts, sac_ent_coef=sac_ent_coef,
                          gradient_steps=gradient_steps, sac_trainer=sac_trainer, seed=seed)

    # --- hooks --------------------------------------------------------------------------------
    def _init_world_model(self, dataset: ModeDataset | None, env: gym.Env) -> WorldModel:
        """Build the world model at the start of ``learn`` (may pre-train on ``dataset``)."""
        raise NotImplementedError

    def _update_world_model(self, episodes: list[Episode], n_steps: int) -> None:
        """(Re)train ``self.wm_`` on all real active-env transitions so far (``modes=None``)."""
        raise NotImplementedError

    # --- the loop -----------------------------------------------------------------------------
    def learn(self, env_factory: Callable[[int], gym.Env], budget: int, dataset: ModeDataset | None,
              callback: Callable[[int], None]) -> ModelBasedSAC:
        if self.stacks():  # methods.sac_block runs this loop for stacked seeds
            return SACAgent.learn(self, env_factory, budget, dataset, callback)
        start = time.perf_counter()
        self.model_time_s_, self.rollout_time_s_ = 0.0, 0.0
        self.n_model_updates_, self.model_transitions_ = 0, 0
        with single_threaded():
            env = env_factory(self.seed)
            base = env.unwrapped  # termination_fn may be an instance method (lidar-racing)
            reward_fn, termination_fn = base.reward_fn, base.termination_fn
            self.wm_ = self._init_world_model(dataset, env)
            kwargs = sac_kwargs(self, budget)
            kwargs["replay_buffer_class"] = MixedReplayBuffer
            kwargs["replay_buffer_kwargs"] = {"model_buffer_size": self.model_buffer_size,
                                              "real_ratio": self.real_ratio, "seed": self.seed}
            self.sac_ = make_sac(env, **kwargs)
            first = kwargs["learning_starts"]
            rng = np.random.default_rng([self.seed, 1])

            def after_step(n: int) -> None:
                if n >= first and (n - first) % self.model_update_every == 0:
                    self._model_phase(n, reward_fn, termination_fn, rng)

            self._learn_sb3(budget, callback, after_step)
        self.learn_time_s_ = time.perf_counter() - start
        return self

    def _model_phase(self, n: int, reward_fn: Callable, termination_fn: Callable,
                     rng: np.random.Generator) -> None:
        """Update the world model on the real data, then fill the model buffer with rollouts."""
        rb, policy = self.sac_.replay_buffer, self.sac_.policy
        t0 = time.perf_counter()
        self._update_world_model(episodes_from_buffer(rb, policy.unscale_action), n)
        t1 = time.perf_counter()
        size = rb.buffer_size if rb.full else rb.pos
        starts = np.flatnonzero((rb.dones[:size, 0] * (1 - rb.timeouts[:size, 0])) == 0)
        if len(starts):
            i = rng.choice(starts, size=self.rollout_batch_size)
            out = model_rollout(self.wm_, self._policy_sample, reward_fn, termination_fn,
                                rb.observations[i, 0], policy.unscale_action(rb.actions[i, 0]),
                                rb.next_observations[i, 0], self.rollout_horizon, rng,
                                _data_bounds(rb.next_observations[:size, 0]))
            rb.model.add(out["obs"], policy.scale_action(out["actions"]), out["next_obs"],
                         out["rewards"], out["terminations"])
            self.model_transitions_ += len(out["obs"])
        self.n_model_updates_ += 1
        self.model_time_s_ += t1 - t0
        self.rollout_time_s_ += time.perf_counter() - t1

    def _policy_sample(self, obs: Array) -> Array:
        """SAC's stochastic env-space actions for a batch of observations."""
        with torch.no_grad():
            scaled = self.sac_.actor(torch.as_tensor(obs, dtype=torch.float32), deterministic=False)
        return self.sac_.policy.unscale_action(scaled.numpy())

    def world_model(self) -> WorldModel | None:
        return self.wm_

    def run_info(self) -> dict[str, Any]:
        return {
            "data_access": ["real steps", *self.data_access()],
            "learn_time_s": self.learn_time_s_,
            "model_train_time_s": self.model_time_s_,
            "rollout_time_s": self.rollout_time_s_,
            "env_steps": self.env_steps_,
            "learning_starts": self.learning_starts_,
            "gradient_steps": int(self.gradient_steps),
            "sac_updates": self.sac_updates_,
            "sac_trainer": self.sac_trainer,
            **({"block_seeds": self.block_seeds_} if hasattr(self, "block_seeds_") else {}),
            "model_updates": self.n_model_updates_,
            "model_transitions": self.model_transitions_,
        }
