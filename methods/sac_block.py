"""Seeds trained together: K agents of one configuration (``sac``, ``mbrl`` or ``swmpo`` with
``sac_trainer="stacked"``) step their own envs in lockstep and share one ``StackedSAC`` update.

``train_block(agents, env_factories, budget, datasets, callbacks)``, per real step n = 1..budget:

1. every live seed acts (uniform random actions in SAC's [-1, 1] scale before its learning start,
   else its policy's sampled action: one batched forward for all K), steps its own env, stores
   the transition in its own replay buffer (resetting its env at the end of an episode) and
   calls its callback with n;
2. model-based agents (``ModelBasedSAC``), from the learning start and every
   ``model_update_every`` steps: each seed's ``_update_world_model`` on its own real episodes,
   then ``rollout_batch_size`` branched ``model_rollout``s into its own model store (the MBPO
   loop of ``methods.model_based``, with the same hooks and rollout function);
3. once n > the learning start, ``gradient_steps`` updates, each on one minibatch per seed of
   which ``real_ratio`` is real and the rest model data (all real for ``sac``).

A seed's data, noise and weights are its own (``methods.stacked_sac``), so its record does not
depend on which seeds shared its block. A seed whose env, world model or losses fail stops alone:
its exception is returned and the others go on.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from bench.episode import Episode, ModeDataset
from methods.sac import ent_coef_value
from methods.stacked_sac import StackedSAC


class StackedReplay:
    """K replay buffers of one capacity in (K, N, .) arrays; actions stored in [-1, 1]."""

    def __init__(self, k: int, capacity: int, obs_dim: int, act_dim: int):
        self.obs = np.zeros((k, capacity, obs_dim), np.float32)
        self.actions = np.zeros((k, capacity, act_dim), np.float32)
        self.next_obs = np.zeros((k, capacity, obs_dim), np.float32)
        self.rewards = np.zeros((k, capacity), np.float32)
        self.terminated = np.zeros((k, capacity), bool)
        self.truncated = np.zeros((k, capacity), bool)
        self.size = 0  # every live seed stores one transition per real step

    def add(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, rewards: np.ndarray,
            terminated: np.ndarray, truncated: np.ndarray) -> None:
        i = self.size
        self.obs[:, i], self.actions[:, i], self.next_obs[:, i] = obs, actions, next_obs
        self.rewards[:, i], self.terminated[:, i], self.truncated[:, i] = rewards, terminated, truncated
        self.size += 1

    def episodes(self, k: int, unscale: Callable[[np.ndarray], np.ndarray]) -> list[Episode]:
        """Seed k's real transitions as unlabelled Episodes (the last one may be partial)."""
        from methods.model_based import episodes_from_transitions

        n = self.size
        return episodes_from_transitions(self.obs[k, :n], unscale(self.actions[k, :n]), self.next_obs[k, :n],
                                         self.rewards[k, :n], self.terminated[k, :n], self.truncated[k, :n])


class ActionScale:
    """SB3's mapping between an env's Box action space and SAC's [-1, 1]."""

    def __init__(self, space: gym.spaces.Box):
        self.low, self.high = space.low.astype(np.float32), space.high.astype(np.float32)

    def unscale(self, scaled: np.ndarray) -> np.ndarray:
        return self.low + 0.5 * (scaled + 1.0) * (self.high - self.low)

    def scale(self, action: np.ndarray) -> np.ndarray:
        return 2.0 * (action - self.low) / (self.high - self.low) - 1.0


def _batch(agent: Any, replay: StackedReplay, store: Any, k: int, rng: np.random.Generator) -> tuple:
    """Seed k's minibatch: ``real_ratio`` real, the rest model transitions (all real without them)."""
    size = agent.sac_batch_size
    n_model = size - round(agent.real_ratio * size) if store is not None and len(store) else 0
    i = rng.integers(0, replay.size, size=size - n_model)
    parts = [replay.obs[k, i], replay.actions[k, i], replay.rewards[k, i], replay.next_obs[k, i],
             replay.terminated[k, i].astype(np.float32)]
    if n_model:
        obs, act, nxt, done, rew = store.sample(n_model, rng)
        parts = [np.concatenate([a, b]) for a, b in zip(parts, [obs, act, rew[:, 0], nxt, done[:, 0]], strict=True)]
    return tuple(parts)


def train_block(agents: Sequence[Any], env_factories: Sequence[Callable[[int], gym.Env]], budget: int,
                datasets: Sequence[ModeDataset | None],
                callbacks: Sequence[Callable[[int], None]]) -> list[BaseException | None]:
    """Train K agents of one configuration together (module doc); per agent, None or the
    exception that stopped it. Each agent is left ready to ``act`` and to report ``run_info``."""
    from methods.model_based import ModelBasedSAC

    start = time.perf_counter()
    k_all = len(agents)
    first = agents[0]
    errors: list[BaseException | None] = [None] * k_all
    envs = [f(a.seed) for f, a in zip(env_factories, agents, strict=True)]
    scale = ActionScale(envs[0].action_space)
    obs_dim, act_dim = envs[0].observation_space.shape[0], envs[0].action_space.shape[0]
    ent_coef = ent_coef_value(first.sac_ent_coef)
    sac = StackedSAC([a.seed for a in agents], obs_dim, act_dim, first.sac_net_width, first.sac_learning_rate,
                     first.sac_gamma, first.sac_tau, ent_coef)
    replay = StackedReplay(k_all, budget, obs_dim, act_dim)
    learning_starts = min(first.sac_learning_starts, budget // 3)
    model_based = isinstance(first, ModelBasedSAC)
    batch_rngs = [np.random.default_rng([a.seed, 3]) for a in agents]
    explore_rngs = [np.random.default_rng([a.seed, 4]) for a in agents]
    stores: list[Any] = [None] * k_all

    def fail(k: int, exc: BaseException) -> None:
        if errors[k] is None:
            errors[k] = exc

    for k, agent in enumerate(agents):
        agent.block_, agent.block_index_, agent.action_scale_ = sac, k, scale
        base = envs[k].unwrapped  # termination_fn may be an instance method (lidar-racing)
        agent.env_functions_ = (base.reward_fn, base.termination_fn)
        agent.model_time_s_, agent.rollout_time_s_ = 0.0, 0.0
        agent.n_model_updates_, agent.model_transitions_ = 0, 0
        if model_based:
            try:
                agent.wm_ = agent._init_world_model(datasets[k], envs[k])
                agent.model_rng_ = np.random.default_rng([agent.seed, 1])
                from methods.model_based import TransitionStore

                stores[k] = TransitionStore(agent.model_buffer_size, obs_dim, act_dim)
            except Exception as exc:  # noqa: BLE001 - recorded as this seed's failure
                fail(k, exc)
    current = np.zeros((k_all, obs_dim), np.float32)
    for k, env in enumerate(envs):
        if errors[k] is None:
            current[k] = env.reset()[0]

    for n in range(1, budget + 1):
        if n <= learning_starts:
            scaled = np.stack([rng.uniform(-1.0, 1.0, act_dim) for rng in explore_rngs]).astype(np.float32)
        else:
            scaled = sac.explore(current)
        actions = scale.unscale(scaled)
        nxt = current.copy()
        rewards = np.zeros(k_all, np.float32)
        terminated, truncated = np.zeros(k_all, bool), np.zeros(k_all, bool)
        for k, env in enumerate(envs):
            if errors[k] is not None:
                continue
            try:
                o, r, term, trunc, _ = env.step(actions[k])
                nxt[k], rewards[k], terminated[k], truncated[k] = o, r, term, trunc
            except Exception as exc:  # noqa: BLE001
                fail(k, exc)
        replay.add(current, scaled, nxt, rewards, terminated, truncated)
        current = nxt
        for k, env in enumerate(envs):
            if errors[k] is not None:
                continue
            try:
                if terminated[k] or truncated[k]:
                    current[k] = env.reset()[0]
                callbacks[k](n)
            except Exception as exc:  # noqa: BLE001
                fail(k, exc)
        if model_based and n >= learning_starts and (n - learning_starts) % first.model_update_every == 0:
            for k, agent in enumerate(agents):
                if errors[k] is None:
                    try:
                        _model_phase(agent, replay, stores[k], k, n)
                    except Exception as exc:  # noqa: BLE001
                        fail(k, exc)
        if n > learning_starts:
            for _ in range(first.gradient_steps):
                batch = [_batch(a, replay, stores[k], k, batch_rngs[k]) for k, a in enumerate(agents)]
                tensors = [torch.as_tensor(np.stack(x)) for x in zip(*batch, strict=True)]
                losses = sac.update(*tensors)
                bad = ~torch.isfinite(losses["critic_loss"] + losses["actor_loss"])
                for k in torch.nonzero(bad).flatten().tolist():
                    fail(k, FloatingPointError(f"seed {agents[k].seed}: the SAC losses are not finite at real "
                                               f"step {n}"))
        if all(e is not None for e in errors):
            break
    elapsed = time.perf_counter() - start
    for k, agent in enumerate(agents):
        agent.env_steps_ = n if errors[k] is None else None
        agent.learning_starts_ = learning_starts
        agent.sac_updates_ = sac.n_updates
        agent.learn_time_s_ = elapsed
        agent.block_seeds_ = [a.seed for a in agents]
    for env in envs:
        env.close()
    return errors


def _model_phase(agent: Any, replay: StackedReplay, store: Any, k: int, n: int) -> None:
    """Seed k's world-model update and rollouts into its model store (``methods.model_based``)."""
    from methods.model_based import _data_bounds, model_rollout

    sac, scale = agent.block_, agent.action_scale_
    t0 = time.perf_counter()
    agent._update_world_model(replay.episodes(k, scale.unscale), n)
    t1 = time.perf_counter()
    size = replay.size
    starts = np.flatnonzero(~replay.terminated[k, :size])
    if len(starts):
        i = agent.model_rng_.choice(starts, size=agent.rollout_batch_size)
        env = agent.env_functions_
        out = model_rollout(agent.wm_, lambda o: scale.unscale(sac.sample_member(k, o, agent.model_rng_)),
                            env[0], env[1], replay.obs[k, i], scale.unscale(replay.actions[k, i]),
                            replay.next_obs[k, i], agent.rollout_horizon, agent.model_rng_,
                            _data_bounds(replay.next_obs[k, :size]))
        store.add(out["obs"], scale.scale(out["actions"]), out["next_obs"], out["rewards"], out["terminations"])
        agent.model_transitions_ += len(out["obs"])
    agent.n_model_updates_ += 1
    agent.model_time_s_ += t1 - t0
    agent.rollout_time_s_ += time.perf_counter() - t1
