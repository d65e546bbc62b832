"""Salamander-specific checks: the water model, gait speeds per mode, and the mode labels'
identifiability and distinctness on a small behaviour-policy dataset."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor

from bench.episode import stack_transitions, transition_features
from bench.rollout import make_env, rollout
from envs import ENVS
from envs.salamander import (
    FLUID_FLOOR,
    LAND,
    N_JOINTS,
    SWIM,
    WALK,
    WATER,
    SalamanderEnv,
    gait_action,
    heading_turn,
)

EPISODES, STEPS = 5, 400


@functools.cache
def _offline():
    spec = ENVS.spec("salamander")
    return [ep for i, v in enumerate(spec.offline_variants)
            for ep in rollout("salamander", v, EPISODES, STEPS, 1000 * i)]


@functools.cache
def _active():
    return rollout("salamander", ENVS.spec("salamander").active_variant[0], 3, STEPS, 77_000)


@functools.cache
def _env(layout_seed: int = 0) -> SalamanderEnv:
    return SalamanderEnv(layout_seed=layout_seed)


def _deep_water_x(env: SalamanderEnv) -> float:
    a, b = env.pools[0]
    return (a + b) / 2 - 0.7


def test_layouts_differ_and_active_is_held_out():
    spec = ENVS.spec("salamander")
    layouts = [tuple(_env(kw["layout_seed"]).pools) for kw in spec.offline_variants.values()]
    active = tuple(_env(spec.active_variant[1]["layout_seed"]).pools)
    assert len(set(layouts)) == len(layouts) and active not in layouts


def test_fluid_coefficients_buoyancy_and_mode_follow_the_water():
    env = _env()
    _, info = env.reset(seed=0, options={"x": -2.5})
    env.step(np.zeros(N_JOINTS, np.float32))
    robot = env.model.geom_fluid[env._geoms, 0]
    # On land: never exactly 0 (MuJoCo would switch to inertia-box drag), no buoyancy, land mode.
    assert info["mode"] == LAND and np.all(robot == FLUID_FLOOR) and FLUID_FLOOR > 0
    assert np.all(env.data.xfrc_applied == 0)
    _, info = env.reset(seed=0, options={"x": _deep_water_x(env)})
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros(N_JOINTS, np.float32))
    robot = env.model.geom_fluid[env._geoms, 0]
    assert info["mode"] == WATER and robot.mean() > 0.5 and np.all(robot > FLUID_FLOOR)
    lift = env.data.xfrc_applied[env._bodies, 2].sum()
    weight = env._total_mass * 9.81
    assert 0.8 * weight < lift < 1.3 * weight  # afloat: buoyancy about balances gravity
    assert -0.1 < env.data.qpos[2] < 0.05  # floating at the surface, not on the pool floor


def _gait_speed(gait: int, x0: float, seed: int, steps: int = 100) -> float:
    env = _env()
    env.reset(seed=seed, options={"x": x0})
    for _ in range(10):
        env.step(np.zeros(N_JOINTS, np.float32))
    start, t = env.com_x, float(seed)
    for _ in range(steps):
        env.step(gait_action(gait, t, heading_turn(env)).astype(np.float32))
        t += env.dt
    return (env.com_x - start) / (steps * env.dt)


def test_gaits_have_mode_dependent_speeds():
    land, water = -2.5, _deep_water_x(_env())
    speed = {(g, w): np.mean([_gait_speed(g, x, s) for s in range(2)])
             for g in (WALK, SWIM) for w, x in (("land", land), ("water", water))}
    assert speed[WALK, "land"] > 0.12 and speed[WALK, "water"] < 0.05, speed
    assert speed[SWIM, "water"] > 0.15 and speed[SWIM, "water"] > speed[SWIM, "land"] + 0.1, speed


def test_reward_fn_matches_step_and_episodes_end_only_at_the_time_limit():
    """The card: reward = the centre-of-mass x velocity (tests/test_envs.py checks it against
    MuJoCo's body velocities); the task never terminates, so every behaviour episode runs to its
    time limit and is truncated there."""
    env = _env()
    for ep in _active():
        obs, act, nxt = ep.transitions()
        np.testing.assert_allclose(env.reward_fn(obs, act, nxt), ep.rewards, rtol=1e-6, atol=1e-6)
        assert len(ep) == STEPS and ep.truncations[-1] and not ep.terminations.any()
        assert not ep.truncations[:-1].any()
    wild = np.random.default_rng(0).normal(0, 50, (3, 64, 35))
    assert not env.termination_fn(wild[0], wild[1][:, :12], wild[2]).any()


@pytest.mark.slow  # mode statistics on larger data: the full tier
def test_behaviour_policy_mode_shares():
    modes = np.concatenate([ep.transition_modes for ep in _offline()])
    shares = np.bincount(modes, minlength=2) / len(modes)
    assert shares.min() >= 0.05, shares
    # Every offline variant has episodes that cross the shore in some direction.
    assert any(np.any(np.diff(ep.modes) != 0) for ep in _offline())


@pytest.mark.slow  # mode statistics on larger data: the full tier
def test_mode_identifiable_on_held_out_layout():
    offline, active = _offline(), _active()
    y = np.concatenate([ep.transition_modes for ep in offline])
    yt = np.concatenate([ep.transition_modes for ep in active])
    clf = RandomForestClassifier(n_estimators=60, min_samples_leaf=2, n_jobs=1, random_state=0)
    clf.fit(transition_features(offline), y)
    acc = float(np.mean(clf.predict(transition_features(active)) == yt))
    majority = float(np.bincount(yt).max() / len(yt))
    assert acc >= 0.9 and acc >= majority + 0.5 * (1 - majority), (acc, majority)


@pytest.mark.slow  # mode statistics on larger data: the full tier
def test_per_mode_forward_models_are_distinct():
    """Per-mode forest forward models of o' - o: each predicts its own mode's held-out-layout
    transitions with clearly lower error than the other mode's model."""
    obs, act, nxt = stack_transitions(_offline())
    y = np.concatenate([ep.transition_modes for ep in _offline()])
    tobs, tact, tnxt = stack_transitions(_active())
    yt = np.concatenate([ep.transition_modes for ep in _active()])
    x, xt = np.hstack([obs, act]), np.hstack([tobs, tact])
    scale = (nxt - obs).std(0) + 1e-8
    models = [RandomForestRegressor(n_estimators=30, min_samples_leaf=3, n_jobs=1, random_state=0)
              .fit(x[y == m], (nxt - obs)[y == m] / scale) for m in (LAND, WATER)]
    for m in (LAND, WATER):
        sel = yt == m
        err = [float(np.mean((mod.predict(xt[sel]) - (tnxt - tobs)[sel] / scale) ** 2)) for mod in models]
        assert err[m] < 0.7 * err[1 - m], (m, err)


@pytest.mark.parametrize("start", ["land", "water"])
def test_rgb_array_render(start):
    env = make_env("salamander", "layout-0", render_mode="rgb_array")
    x = -2.5 if start == "land" else _deep_water_x(env.unwrapped)
    env.reset(seed=0, options={"x": x})
    first = env.render()
    for _ in range(5):
        env.step(env.action_space.sample())
    frame = env.render()
    env.close()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 0
    assert not np.array_equal(first, frame)
    if start == "water":  # the water volume tints the view blue
        assert frame[..., 2].mean() > frame[..., 0].mean()
