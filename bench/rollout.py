"""Rolling out a policy on a suite env variant into Episodes."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

from bench import suite
from bench.episode import Episode
from bench.registry import load_entry_point


def make_env(env_id: str, variant: str, episode_steps: int | None = None, **kwargs) -> gym.Env:
    """A suite env variant through ``gymnasium.make`` (time limit = ``episode_steps``)."""
    spec = suite.envs().spec(env_id)
    make_kwargs = {**spec.variant_kwargs(variant), **kwargs}
    if episode_steps is not None:
        make_kwargs["max_episode_steps"] = episode_steps
    return gym.make(spec.gym_id, disable_env_checker=True, **make_kwargs)


def dynamics_dims(env: gym.Env) -> tuple[int, ...] | None:
    """The observation dims whose change carries the env's dynamics (``env.dynamics_dims``), or
    None where the env names none (all dims). E.g. LiDAR ranges change with the track's geometry,
    not the surface; PointMass's positions carry no dynamics."""
    dims = getattr(env.unwrapped, "dynamics_dims", None)
    return None if dims is None else tuple(int(d) for d in dims)


def rollout_episode(env: gym.Env, policy: Callable[[np.ndarray], np.ndarray], seed: int,
                    variant: str = "", policy_factory=None) -> Episode:
    """Run one episode until termination or truncation; ``info`` keys other than mode are kept
    in ``Episode.extra`` when they are ints (per-step secondary labels)."""
    obs, info = env.reset(seed=seed)
    if policy_factory is not None:
        policy = policy_factory(env, seed)
    observations, actions, rewards, terms, truncs = [obs], [], [], [], []
    modes = [info["mode"]]
    extra_keys = [k for k, v in info.items() if k != "mode" and isinstance(v, (int, np.integer))]
    extra = {k: [info[k]] for k in extra_keys}
    while True:
        action = policy(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(reward)
        terms.append(terminated)
        truncs.append(truncated)
        modes.append(info["mode"])
        for k in extra_keys:
            extra[k].append(info.get(k, -1))
        if terminated or truncated:
            break
    return Episode.from_arrays(observations, actions, rewards, terms, truncs, modes, variant, extra)


def rollout(env_id: str, variant: str, n_episodes: int, episode_steps: int, seed: int) -> list[Episode]:
    """Roll out the env's documented behaviour policy; episode i is reset with seed + i."""
    spec = suite.envs().spec(env_id)
    factory = load_entry_point(spec.behaviour_policy)
    env = make_env(env_id, variant, episode_steps)
    try:
        return [rollout_episode(env, None, seed + i, variant, factory) for i in range(n_episodes)]
    finally:
        env.close()
