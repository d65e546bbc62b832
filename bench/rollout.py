"""Rolling out a policy on a suite env variant into Episodes.

A parallel (multi-agent, PettingZoo) env gives one Episode per agent per env episode, in agent
order, each with ``extra["agent"]`` = the agent's index in ``possible_agents`` at every step, so
every mode method reads each agent's stream as an ordinary episode.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from bench import suite
from bench.episode import Episode
from bench.registry import load_entry_point


def make_env(env_id: str, variant: str, episode_steps: int | None = None, **kwargs) -> Any:
    """A suite env variant: a gymnasium.Env through ``gymnasium.make`` (time limit =
    ``episode_steps``), or a parallel env built from its entry point (``max_cycles`` =
    ``episode_steps``, PettingZoo's name for the time limit)."""
    spec = suite.envs().spec(env_id)
    make_kwargs = {**spec.variant_kwargs(variant), **kwargs}
    if spec.multi_agent:
        if episode_steps is not None:
            make_kwargs["max_cycles"] = episode_steps
        return load_entry_point(spec.entry_point)(**make_kwargs)
    if episode_steps is not None:
        make_kwargs["max_episode_steps"] = episode_steps
    return gym.make(spec.gym_id, disable_env_checker=True, **make_kwargs)


def n_agents(env: Any) -> int:
    """Agents per env episode: ``len(possible_agents)`` of a parallel env, 1 for a gymnasium.Env."""
    return len(getattr(env.unwrapped, "possible_agents", None) or [None])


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


def rollout_parallel_episode(env: Any, policy_factory: Callable, seed: int, variant: str = "") -> list[Episode]:
    """Run one episode of a parallel env until every agent has terminated or been truncated.

    ``policy_factory(env, seed, agent)`` builds each agent's policy after the reset. Returns one
    Episode per agent, in ``possible_agents`` order, from its reset observation to its last step;
    ``extra["agent"]`` is the agent's index, and ``info`` ints other than mode are kept as in
    ``rollout_episode``.
    """
    obs, infos = env.reset(seed=seed)
    index = {a: i for i, a in enumerate(env.possible_agents)}
    policies = {a: policy_factory(env, seed, a) for a in env.agents}
    streams: dict[str, dict[str, list]] = {}
    for a in env.agents:
        keys = [k for k, v in infos[a].items() if k not in ("mode", "agent") and isinstance(v, (int, np.integer))]
        streams[a] = {"obs": [obs[a]], "act": [], "rew": [], "term": [], "trunc": [], "mode": [infos[a]["mode"]],
                      "extra": {k: [infos[a][k]] for k in keys}}
    while env.agents:
        actions = {a: policies[a](obs[a]) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        for a in actions:
            s = streams[a]
            s["obs"].append(obs[a])
            s["act"].append(actions[a])
            s["rew"].append(rewards[a])
            s["term"].append(terms[a])
            s["trunc"].append(truncs[a])
            s["mode"].append(infos[a]["mode"])
            for k, values in s["extra"].items():
                values.append(infos[a].get(k, -1))
    episodes = []
    for a in sorted(streams, key=index.get):
        s = streams[a]
        extra = {**s["extra"], "agent": [index[a]] * len(s["obs"])}
        episodes.append(Episode.from_arrays(s["obs"], s["act"], s["rew"], s["term"], s["trunc"], s["mode"],
                                            variant, extra))
    return episodes


def rollout(env_id: str, variant: str, n_episodes: int, episode_steps: int, seed: int) -> list[Episode]:
    """Roll out the env's documented behaviour policy; episode i is reset with seed + i. A
    parallel env's episode i gives one Episode per agent (``rollout_parallel_episode``), so the
    list holds ``n_episodes * n_agents`` of them, episode by episode."""
    spec = suite.envs().spec(env_id)
    factory = load_entry_point(spec.behaviour_policy)
    env = make_env(env_id, variant, episode_steps)
    try:
        if spec.multi_agent:
            return [ep for i in range(n_episodes) for ep in rollout_parallel_episode(env, factory, seed + i, variant)]
        return [rollout_episode(env, None, seed + i, variant, factory) for i in range(n_episodes)]
    finally:
        env.close()
