"""Control methods (methods/sac.py, methods/model_based.py, methods/mbrl.py) on PointMass at tiny
budgets: exact real-step budgets and callbacks, deterministic seeded policies, the MBPO loop's
data flow (real episodes to the model, model rollouts never touching the real env, model-buffer
rewards from ``reward_fn``, the mixed batches) and a world model that beats "no change"."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch

import envs  # noqa: F401  (registers the gymnasium ids)
from bench.episode import stack_transitions
from bench.rollout import rollout
from methods.mbrl import MBRL
from methods.model_based import MixedReplayBuffer, ModelBasedSAC
from methods.sac import SACAgent

torch.set_num_threads(1)

BUDGET = 300
# Three model updates (steps 100, 200, 300: learning starts at 300 // 3) and small rollouts.
FAST_MBRL = dict(model_update_every=100, rollout_batch_size=64, rollout_horizon=10, model_train_steps=50)
METHODS = {"sac": lambda seed: SACAgent(seed=seed), "mbrl": lambda seed: MBRL(seed=seed, **FAST_MBRL)}


def make_env() -> gym.Env:
    return gym.make("modebench/PointMass-v0", layout_seed=1000, max_episode_steps=100)


class Recorder(gym.Wrapper):
    """Counts real steps and records every real transition (o, a, o')."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.steps, self.transitions, self._obs = 0, [], None

    def reset(self, **kwargs):
        self._obs, info = super().reset(**kwargs)
        return self._obs, info

    def step(self, action):
        out = super().step(action)
        self.steps += 1
        self.transitions.append((self._obs, np.asarray(action, np.float32), out[0]))
        self._obs = out[0]
        return out


def probe_obs(n: int = 8) -> np.ndarray:
    env = make_env()
    return np.stack([env.reset(seed=i)[0] for i in range(n)])


@pytest.mark.parametrize("method_id", list(METHODS))
def test_learn_spends_exactly_the_budget(method_id):
    envs_made, calls = [], []

    def factory(seed):
        envs_made.append(Recorder(make_env()))
        return envs_made[-1]

    method = METHODS[method_id](0).learn(factory, BUDGET, None, calls.append)
    assert sum(e.steps for e in envs_made) == BUDGET
    assert calls == list(range(1, BUDGET + 1))
    space = envs_made[0].action_space
    for obs in probe_obs():
        action = method.act(obs)
        assert space.contains(action)
        np.testing.assert_array_equal(action, method.act(obs))
    assert method.run_info()["env_steps"] == BUDGET


@pytest.mark.parametrize("method_id", list(METHODS))
def test_same_seed_same_policy(method_id):
    obs = probe_obs()

    def actions(seed):
        method = METHODS[method_id](seed).learn(lambda s: make_env(), BUDGET, None, lambda n: None)
        return np.stack([method.act(o) for o in obs])

    first = actions(0)
    np.testing.assert_array_equal(first, actions(0))
    assert not np.array_equal(first, actions(1))


@pytest.fixture(scope="module")
def mbrl_run():
    """One MBRL run whose real env raises if stepped or reset during a model phase (the world
    model's update and its rollouts), with every world-model update's input recorded."""
    env = Recorder(make_env())
    base = env.unwrapped
    state = {"armed": False, "phases": 0}

    def guarded(name):
        real = getattr(base, name)

        def call(*args, **kwargs):
            if state["armed"]:
                raise AssertionError(f"the real env's {name} was called during a model phase")
            return real(*args, **kwargs)
        return call

    base.step, base.reset = guarded("step"), guarded("reset")
    updates = []

    class Recording(MBRL):
        def _update_world_model(self, episodes, n_steps):
            updates.append((n_steps, episodes))
            super()._update_world_model(episodes, n_steps)

    original = ModelBasedSAC._model_phase

    def armed(self, *args, **kwargs):
        state["armed"], state["phases"] = True, state["phases"] + 1
        try:
            return original(self, *args, **kwargs)
        finally:
            state["armed"] = False

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ModelBasedSAC, "_model_phase", armed)
        method = Recording(seed=0, **FAST_MBRL).learn(lambda s: env, BUDGET, None, lambda n: None)
    return SimpleNamespace(method=method, env=env, updates=updates, phases=state["phases"])


def test_model_rollouts_never_touch_the_real_env(mbrl_run):
    assert mbrl_run.phases == 3  # the guard was armed three times and never tripped
    assert mbrl_run.env.steps == BUDGET
    assert mbrl_run.method.run_info()["model_transitions"] > 0


def test_world_model_sees_every_real_transition_unlabelled(mbrl_run):
    assert [n for n, _ in mbrl_run.updates] == [100, 200, 300]
    for n, episodes in mbrl_run.updates:
        assert sum(len(ep) for ep in episodes) == n
        assert all(ep.modes is None for ep in episodes)
        assert all(ep.terminations[-1] or ep.truncations[-1] for ep in episodes[:-1])
        obs, act, nxt = stack_transitions(episodes)
        real = mbrl_run.env.transitions[:n]
        np.testing.assert_allclose(obs, np.stack([t[0] for t in real]), atol=1e-6)
        np.testing.assert_allclose(act, np.stack([t[1] for t in real]), atol=1e-6)
        np.testing.assert_allclose(nxt, np.stack([t[2] for t in real]), atol=1e-6)


def test_model_buffer_rewards_come_from_reward_fn(mbrl_run):
    method, base = mbrl_run.method, mbrl_run.env.unwrapped
    store = method.sac_.replay_buffer.model
    n = len(store)
    assert n == method.run_info()["model_transitions"] > 0
    obs, nxt = store.obs[:n], store.next_obs[:n]
    act = method.sac_.policy.unscale_action(store.actions[:n])
    np.testing.assert_allclose(store.rewards[:n], base.reward_fn(obs, act, nxt), rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(store.dones[:n] > 0, base.termination_fn(obs, act, nxt))
    assert not np.allclose(nxt, obs)  # the model moved the mass


def test_world_model_beats_no_change_on_held_out_transitions():
    """Trained through the loop's hooks on behaviour-policy episodes (they cover the map; the
    tiny loop above stays near its start points), scored on other episodes of the layout."""
    train = [ep.without_labels() for ep in rollout("pointmass", "active-1000", 9, 100, seed=0)]
    obs, act, nxt = (x.astype(np.float32) for x in
                     stack_transitions(rollout("pointmass", "active-1000", 3, 100, seed=500)))
    method = MBRL(seed=0)
    method.wm_ = method._init_world_model(None, make_env())
    for k in (3, 6, 9):  # three warm-started updates on the growing data, as in the loop
        method._update_world_model(train[:k], 100 * k)
    wm = method.world_model()
    still = np.mean((obs - nxt) ** 2, axis=0)

    def error_ratio(rng: np.random.Generator | None) -> np.ndarray:  # per dim: x, y, vx, vy, goal vector
        pred, state = wm.step(wm.initial_state(obs, act, nxt), obs, act, rng)
        assert state is None and pred.shape == nxt.shape and pred.dtype == np.float32
        return np.mean((pred - nxt) ** 2, axis=0) / still

    # The elites' mean, and random members: one draw's error is itself noisy (velocities 0.76-1.00
    # over draws 0-7 here), so the samples' expected error is estimated over eight draws.
    # Measured: positions and goal vector <= 0.03 for the mean (seeds 0-2), <= 0.1 for samples;
    # velocities 0.28-0.55 for the mean (seeds 0-2), 0.89 / 0.87 for samples over the eight draws
    # (seed 0), whose error adds the predicted variance (the velocity change depends on the
    # terrain, a map the monolithic model learns from data).
    for ratio, velocity_limit in ((error_ratio(None), 0.85),
                                  (np.mean([error_ratio(np.random.default_rng(s)) for s in range(8)], axis=0), 1.0)):
        assert (ratio[[0, 1, 4, 5]] < 0.1).all() and (ratio[[2, 3]] < velocity_limit).all(), ratio
    assert len(method.new_data_mse_) == 2 and len(method.train_losses_) == 3


def test_mixed_buffer_draws_real_ratio_from_real_data():
    obs_space = gym.spaces.Box(-1, 1, (3,), np.float32)
    act_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    rb = MixedReplayBuffer(50, obs_space, act_space, device="cpu", model_buffer_size=40, real_ratio=0.25)
    for _ in range(10):
        rb.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 2)), np.ones(1), np.zeros(1), [{}])
    assert (rb.sample(16).rewards == 1).all()  # no model data yet: all real
    rb.model.add(np.zeros((60, 3)), np.zeros((60, 2)), np.zeros((60, 3)), -np.ones(60), np.zeros(60))
    assert len(rb.model) == 40
    batch = rb.sample(16)
    assert batch.rewards.shape == (16, 1) and batch.dones.shape == (16, 1)
    assert int((batch.rewards == 1).sum()) == 4 and int((batch.rewards == -1).sum()) == 12
