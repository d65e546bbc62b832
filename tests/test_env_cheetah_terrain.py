"""cheetah-terrain checks: the surfaces change the dynamics, the mode follows the torso, resets are
deterministic, the behaviour policy crosses patches, reward_fn is step's reward, EGL rendering."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from bench.rollout import make_env, rollout
from envs import ENVS
from envs.cheetah_terrain import (
    FRICTION,
    GROUND,
    ICE,
    MODE_NAMES,
    MUD,
    MUD_VISCOSITY,
    N_JOINTS,
    OBS_DIM,
    SPEED,
    TOTAL_MASS,
    CheetahTerrainEnv,
    gait_action,
    layout,
)

ENV_ID = "cheetah-terrain"
EPISODES, STEPS = 3, 150


@functools.cache
def _env(layout_seed: int = 0) -> CheetahTerrainEnv:
    return CheetahTerrainEnv(layout_seed=layout_seed)


@functools.cache
def _offline():
    spec = ENVS.spec(ENV_ID)
    return [ep for i, v in enumerate(spec.offline_variants) for ep in rollout(ENV_ID, v, EPISODES, STEPS, 1000 * i)]


def _middle(env: CheetahTerrainEnv, surface: int) -> float:
    """The middle of the first patch of a surface past x = 0."""
    return next((a + b) / 2 for a, b, s in env.patches if s == surface and a >= 0)


def _speeds(surface: int, extra_speed: float, gait: bool, steps: int = 20) -> np.ndarray:
    """The same start state (settled on ground, then moved to the surface) and the same actions."""
    env = _env()
    env.reset(seed=0, options={"x": _middle(env, GROUND)})
    env.physics.data.qpos[0] = _middle(env, surface)
    env.physics.data.qvel[0] += extra_speed
    env.physics.forward()
    speeds = []
    for t in range(steps):
        act = gait_action(t * env.dt) if gait else np.zeros(N_JOINTS)
        _, reward, _, _, info = env.step(act.astype(np.float32))
        assert info["mode"] == surface
        speeds.append(reward)
    return np.array(speeds)


def test_layouts_differ_hold_every_surface_and_active_is_held_out():
    spec = ENVS.spec(ENV_ID)
    layouts = [tuple(_env(kw["layout_seed"]).patches) for kw in spec.offline_variants.values()]
    active = tuple(_env(spec.active_variant[1]["layout_seed"]).patches)
    assert len(set(layouts)) == len(layouts) and active not in layouts
    for patches in (*layouts, active):
        assert {s for a, _, s in patches if 0 <= a <= 120} == {GROUND, ICE, MUD}
        assert all(p[2] != q[2] for p, q in zip(patches, patches[1:]))  # neighbours differ
        assert all(p[1] == q[0] for p, q in zip(patches, patches[1:]))  # no gaps
    assert {s for *_, s in layout(5, (GROUND, ICE))} == {GROUND, ICE}
    with pytest.raises(ValueError):
        layout(0, (ICE, MUD))


def test_the_cheetah_is_dm_controls_and_the_observation_has_no_x():
    env = _env()
    assert env.physics.model.body_mass.sum() == pytest.approx(TOTAL_MASS)
    assert env.physics.model.nu == N_JOINTS and env.dt == pytest.approx(0.1)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[:8], env.physics.data.qpos[1:], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(obs[8:17], env.physics.data.qvel, rtol=1e-6, atol=1e-6)
    assert obs[SPEED] == pytest.approx(env.physics.speed(), abs=1e-6)


def test_surfaces_change_the_dynamics():
    """Same state, same actions: the gait runs on ground, barely moves on ice and is slowed in mud;
    coasting at +2 m/s without torque, ice keeps the speed, ground and mud stop the cheetah."""
    run = {s: _speeds(s, 0.0, gait=True) for s in (GROUND, ICE, MUD)}
    assert run[GROUND].mean() > 0.8 and abs(run[ICE].mean()) < 0.1
    assert 0.1 < run[MUD].mean() < 0.5 * run[GROUND].mean(), {MODE_NAMES[s]: v.mean() for s, v in run.items()}
    coast = {s: _speeds(s, 2.0, gait=False, steps=10) for s in (GROUND, ICE, MUD)}
    assert coast[ICE][-1] > 1.6 and coast[GROUND][-1] < 0.4 and abs(coast[MUD][-1]) < 0.2
    assert coast[MUD][0] < coast[GROUND][0] - 0.5  # the drag brakes from the first step


def test_mode_is_the_patch_under_the_torso_and_sets_its_surface():
    env = _env()
    for surface in (GROUND, ICE, MUD):
        _, info = env.reset(seed=2, options={"x": _middle(env, surface)})
        assert info["mode"] == surface
        cheetah = env.physics.model.geom_bodyid > 0
        assert np.all(env.physics.model.geom_friction[cheetah, 0] == FRICTION[surface])
        assert env.physics.model.opt.viscosity == (MUD_VISCOSITY if surface == MUD else 0.0)
    # Running from ground onto the next patch: the label changes where the torso crosses.
    start, boundary, _ = next(p for p in env.patches if p[2] == GROUND and p[0] >= 0)
    _, info = env.reset(seed=2, options={"x": boundary - 1.5})
    seen = []
    for t in range(60):
        x = env.torso_x
        seen.append((x, info["mode"]))
        _, _, _, _, info = env.step(gait_action(t * env.dt).astype(np.float32))
    after = next(s for a, _, s in env.patches if a == boundary)
    assert all(mode == (GROUND if x < boundary else after) for x, mode in seen), seen
    assert seen[-1][1] == after


def test_reset_with_a_seed_is_deterministic_on_a_used_instance():
    env, fresh = CheetahTerrainEnv(layout_seed=100), CheetahTerrainEnv(layout_seed=100)

    def episode(e, seed):
        obs, info = e.reset(seed=seed)
        rng = np.random.default_rng(seed)
        out, modes = [obs], [info["mode"]]
        for _ in range(40):
            obs, _, _, _, info = e.step(rng.uniform(-1, 1, N_JOINTS).astype(np.float32))
            out.append(obs)
            modes.append(info["mode"])
        return np.array(out), modes

    episode(env, 7)
    first = episode(env, 3)
    episode(env, 8)
    again, other = episode(env, 3), episode(fresh, 3)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[0], other[0])
    assert first[1] == again[1] == other[1]
    assert not np.array_equal(first[0], episode(env, 4)[0])


def test_reward_fn_matches_step_and_episodes_end_only_at_the_time_limit():
    env = _env()
    for ep in _offline():
        obs, act, nxt = ep.transitions()
        np.testing.assert_allclose(env.reward_fn(obs, act, nxt), ep.rewards, rtol=1e-6, atol=1e-6)
        assert not env.termination_fn(obs, act, nxt).any()
        assert len(ep) == STEPS and ep.truncations[-1] and not ep.terminations.any()
    rewards = np.concatenate([ep.rewards for ep in _offline()])
    assert rewards.mean() > 0.2  # the behaviour policy runs forward


def test_behaviour_policy_visits_every_surface():
    modes = np.concatenate([ep.transition_modes for ep in _offline()])
    shares = np.bincount(modes, minlength=3) / len(modes)
    assert shares.min() >= 0.05, shares


def test_rgb_array_render_under_egl():
    env = make_env(ENV_ID, "layout-0", render_mode="rgb_array")
    frames = {}
    for surface in (GROUND, ICE, MUD):
        env.reset(seed=0, options={"x": _middle(env.unwrapped, surface)})
        first = env.render()
        for _ in range(5):
            env.step(env.action_space.sample())
        frame = frames[surface] = env.render()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 0
        assert not np.array_equal(first, frame)
    env.close()
    below = {s: f[170:].reshape(-1, 3).astype(float).mean(0) for s, f in frames.items()}  # the patch's face
    assert below[ICE].mean() > below[GROUND].mean() + 60  # pale ice, dark ground grid
    assert below[MUD][0] > below[MUD][2] + 10 and below[GROUND][2] > below[GROUND][0]  # brown mud, blue grid
