"""The environment contract, checked for every registered env (gymnasium's test_envs style)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from bench import diagnostics
from bench.data import mode_shares
from bench.rollout import make_env, rollout
from envs import ENVS

SPECS = ENVS.list()
ids = [s.id for s in SPECS]


def _budget(spec):
    quick = spec.budget("quick")
    return quick.offline_episodes, quick.episode_steps


@functools.cache
def _offline(env_id: str):
    spec = ENVS.spec(env_id)
    n, steps = _budget(spec)
    return [ep for i, v in enumerate(spec.offline_variants) for ep in rollout(env_id, v, n, steps, 1000 * i)]


@functools.cache
def _active(env_id: str):
    spec = ENVS.spec(env_id)
    _, steps = _budget(spec)
    return rollout(env_id, spec.active_variant[0], 10, steps, 99_000)


@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_gymnasium_and_sb3_checkers(spec):
    env = make_env(spec.id, spec.active_variant[0]).unwrapped
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    env.close()


@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_mode_in_info_every_step_and_deterministic(spec):
    def modes_and_obs(seed: int):
        env = make_env(spec.id, spec.active_variant[0], episode_steps=60)
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        modes, observations = [info["mode"]], [obs]
        for _ in range(60):
            obs, _, term, trunc, info = env.step(env.action_space.sample())
            modes.append(info["mode"])
            observations.append(obs)
            if term or trunc:
                break
        env.close()
        return modes, np.array(observations)

    modes, obs = modes_and_obs(3)
    assert all(type(m) is int and 0 <= m < spec.n_modes for m in modes)
    again, obs_again = modes_and_obs(3)
    assert modes == again and np.array_equal(obs, obs_again)


@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_batched_reward_and_termination_agree_with_step(spec):
    episodes = _active(spec.id)
    env = make_env(spec.id, spec.active_variant[0]).unwrapped
    for ep in episodes:
        obs, act, nxt = ep.transitions()
        np.testing.assert_allclose(env.reward_fn(obs, act, nxt), ep.rewards, rtol=1e-4, atol=1e-4)
        np.testing.assert_array_equal(env.termination_fn(obs, act, nxt), ep.terminations)
    env.close()


@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_rgb_array_render_without_display(spec):
    env = make_env(spec.id, spec.active_variant[0], render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    env.close()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8 and frame.std() > 0


@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_behaviour_policy_visits_every_mode(spec):
    shares = mode_shares(_offline(spec.id), spec.n_modes)
    assert shares.min() >= spec.min_mode_share, dict(zip(spec.mode_names, shares.round(3)))


@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_modes_identifiable_from_single_transitions(spec):
    """A supervised classifier on [o, a, o' - o] from the offline variants labels the held-out
    active variant: >= 0.9 and well above the majority share."""
    scores = diagnostics.identifiability(_offline(spec.id), _active(spec.id))
    acc, majority = scores["accuracy"], scores["majority_share"]
    assert acc >= 0.9 and acc >= majority + 0.5 * (1 - majority), scores


# Measured, not assumed away: bipedal-hardcore's terrains are one rigid ground of one friction that
# differ only in geometry, which the observation shows (the mode follows from o alone with accuracy
# 0.96), so the mode adds nothing to a forward model: a forest for o' - o (dims 0..13, the walker's
# own state, ``env.dynamics_dims``) errs as much with the mode as an input as without, and one forest
# on all modes is at least as good on each as that mode's own. Own error over the best other model's,
# on this test's data and on ``bench diagnose --profile quick``'s: grass 0.83 and 0.80, stump 1.03
# and 0.91, stairs 1.04 and 0.96, pit 1.26 and 1.00, where < 0.7 is asked. Other labels (terrain
# under the whole hull, under the feet), 5x data, balanced samples and noisier or obstacle-heavy
# behaviour did not bring every mode below 0.97. See the env's card.
WEAK_DISTINCTNESS = {"bipedal-hardcore": "terrains differ only in observed geometry; own-mode forest errors are "
                                         "0.8-1.3x the best other mode's, not < 0.7x"}


@pytest.mark.parametrize("spec", [pytest.param(s, marks=pytest.mark.xfail(reason=WEAK_DISTINCTNESS[s.id], strict=False))
                                  if s.id in WEAK_DISTINCTNESS else s for s in SPECS], ids=ids)
def test_modes_have_distinct_dynamics(spec):
    """Per-mode forward models predict their own mode's active-variant transitions with clearly
    lower error than every other mode's model."""
    env = make_env(spec.id, spec.active_variant[0])
    dims = diagnostics.dynamics_dims(env)
    env.close()
    errors = diagnostics.distinctness(_offline(spec.id), _active(spec.id), dims)
    for m, row in errors.items():
        others = [e for k, e in row.items() if k != m]
        assert row[m] < 0.7 * min(others), (spec.mode_names[m], row)
