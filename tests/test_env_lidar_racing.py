"""lidar-racing specifics: track, LiDAR, surface dynamics, labels, data coverage, identifiability."""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor

from bench.data import mode_shares
from bench.episode import Episode, transition_features
from bench.rollout import rollout, rollout_episode
from envs import ENVS
from envs.lidar_racing import (
    DT,
    HIT_DISTANCE,
    LIDAR_RANGE,
    MODE_NAMES,
    MU,
    TRACK_WIDTH,
    G,
    LidarRacingEnv,
    behaviour_policy,
)

ENV_ID = "lidar-racing"
SPEC = ENVS.spec(ENV_ID)
PEDAL = (-1.0, -0.5, 0.0, 0.5, 1.0)
# Net longitudinal acceleration (m/s^2, before aerodynamic drag) at PEDAL, as the env card states.
CARD_ACCEL = {
    "asphalt": (-7.4, -4.0, -0.6, 3.4, 7.4),
    "gravel": (-8.6, -5.2, -1.8, 2.2, 5.07),
    "ice": (-1.08, -1.08, 0.0, 1.08, 1.08),
    "mud": (-6.52, -5.8, -2.4, 1.6, 1.72),
}


@functools.cache
def _offline() -> list[Episode]:
    return [ep for i, v in enumerate(SPEC.offline_variants) for ep in rollout(ENV_ID, v, 6, 200, 1000 * i)]


@functools.cache
def _active() -> list[Episode]:
    episodes = rollout(ENV_ID, SPEC.active_variant[0], 8, 200, 7_000)
    assert np.count_nonzero(mode_shares(episodes, len(MODE_NAMES))) == 3  # every active surface
    return episodes


def _place(env: LidarRacingEnv, s: float, speed: float, turn: float = 0.0) -> None:
    """Put the car on the centreline at arc length s, heading along the track plus ``turn``."""
    (xy,), (h,) = env.track.pose_at(np.array([s]))
    env.x, env.y, env.heading, env.speed = float(xy[0]), float(xy[1]), float(h + turn), speed
    env.piece, env.s, env.lateral, env.track_heading = env.track.project(env.x, env.y, env.track.piece_at(s))


def _middle_of_patch(env: LidarRacingEnv, surface: str) -> float:
    track = env.track
    k = track.patch_surfaces.index(MODE_NAMES.index(surface))
    end = track.patch_starts[k + 1] if k + 1 < len(track.patch_starts) else track.length
    return 0.5 * (track.patch_starts[k] + end)


def _longest_straight(env: LidarRacingEnv):
    return max((p for p in env.track.pieces if p.kappa == 0.0), key=lambda p: p.length)


@pytest.mark.parametrize("layout_seed", [0, 1, 100])
def test_track_closes_with_both_turn_directions_and_varies_with_layout(layout_seed):
    env = LidarRacingEnv(layout_seed=layout_seed)
    track = env.track
    (start, end), (h0, h1) = track.pose_at(np.array([0.0, track.length - 1e-9]))
    np.testing.assert_allclose(start, end, atol=1e-6)
    assert math.isclose(h1 - h0, 2 * math.pi, abs_tol=1e-6)  # one counter-clockwise turn
    assert {p.segment for p in track.pieces} == {0, 1, 2}
    assert set(track.patch_surfaces) == set(range(len(MODE_NAMES)))
    other = LidarRacingEnv(layout_seed=layout_seed + 7).track
    assert other.length != track.length and other.patch_starts != track.patch_starts


def test_lidar_reads_the_walls_of_a_straight():
    env = LidarRacingEnv(layout_seed=0, noise=0.0)
    env.reset(seed=0)
    piece = _longest_straight(env)
    _place(env, piece.s0 + 0.5 * piece.length, speed=0.0)
    ranges = np.array(env._lidar())
    assert len(ranges) == 16 and ranges.max() <= LIDAR_RANGE
    # Rays at -90 and +90 degrees hit the right and left walls half a track width away.
    np.testing.assert_allclose(ranges[[0, -1]], TRACK_WIDTH / 2, atol=1e-6)
    # Rays symmetric about the heading read the same distance within a straight.
    np.testing.assert_allclose(ranges[:4], ranges[::-1][:4], atol=1e-6)


@pytest.mark.parametrize("surface", MODE_NAMES)
def test_speed_change_matches_the_card_for_every_pedal_position(surface):
    env = LidarRacingEnv(layout_seed=0, noise=0.0)
    env.reset(seed=0)
    s = _middle_of_patch(env, surface)
    for pedal, expected in zip(PEDAL, CARD_ACCEL[surface], strict=True):
        _place(env, s, speed=8.0)
        assert env._info()["mode"] == MODE_NAMES.index(surface)
        obs, *_ = env.step(np.array([pedal, 0.0], np.float32))
        accel = (float(obs[16]) - 8.0) / DT + 0.01 * 8.0
        assert accel == pytest.approx(expected, abs=0.03), (surface, pedal)


def test_yaw_rate_is_friction_limited():
    env = LidarRacingEnv(layout_seed=0, noise=0.0)
    env.reset(seed=0)
    lateral = {}
    for surface in ("asphalt", "ice"):
        _place(env, _middle_of_patch(env, surface), speed=10.0)
        obs, *_ = env.step(np.array([0.0, 1.0], np.float32))
        lateral[surface] = 10.0 * float(obs[17])  # v * omega with the speed the step started with
        assert abs(lateral[surface]) <= MU[MODE_NAMES.index(surface)] * G * (1 + 1e-6)
    assert lateral["asphalt"] > 5 * lateral["ice"]


def test_driving_into_a_wall_terminates_before_passing_it():
    env = LidarRacingEnv(layout_seed=0, noise=0.0)
    env.reset(seed=0)
    piece = _longest_straight(env)
    _place(env, piece.s0 + 0.5 * piece.length, speed=20.0, turn=math.pi / 2)  # facing the left wall
    obs = env._obs(0.0)
    for _ in range(20):
        nxt, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        assert env.termination_fn(obs[None], np.zeros((1, 2)), nxt[None])[0] == terminated
        assert env.reward_fn(obs[None], np.zeros((1, 2)), nxt[None])[0] == pytest.approx(reward)
        obs = nxt
        if terminated:
            break
    assert terminated and 0.0 < obs[:16].min() < HIT_DISTANCE
    assert abs(env.lateral) < TRACK_WIDTH / 2  # still on the track side of the wall


def test_reward_and_termination_fns_agree_with_step_including_crashes():
    env = LidarRacingEnv(layout_seed=100, surfaces=("asphalt", "gravel", "ice"))
    episodes = list(_active())
    # Full throttle with a steady turn: these end at a wall.
    reckless = gym.wrappers.TimeLimit(LidarRacingEnv(layout_seed=1), 200)
    full_turn = lambda obs: np.array([1.0, 0.6], np.float32)
    episodes += [rollout_episode(reckless, full_turn, seed) for seed in range(3)]
    assert sum(ep.terminations.any() for ep in episodes) >= 3
    for ep in episodes:
        obs, act, nxt = ep.transitions()
        np.testing.assert_allclose(env.reward_fn(obs, act, nxt), ep.rewards, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(env.termination_fn(obs, act, nxt), ep.terminations)


def test_progress_reward_follows_the_centreline():
    env = LidarRacingEnv(layout_seed=0, noise=0.0)
    env.reset(seed=0)
    piece = _longest_straight(env)
    _place(env, piece.s0 + 5.0, speed=10.0)
    _, forward, *_ = env.step(np.array([0.0, 0.0], np.float32))
    _place(env, piece.s0 + 5.0, speed=10.0, turn=math.pi)
    _, backward, *_ = env.step(np.array([0.0, 0.0], np.float32))
    assert forward == pytest.approx(10.0 * DT, rel=1e-3) and backward == pytest.approx(-10.0 * DT, rel=1e-3)


def test_seeded_episodes_are_deterministic_with_labels_every_step():
    def run(seed: int):
        env = gym.make(SPEC.gym_id, layout_seed=2, max_episode_steps=80)
        ep = rollout_episode(env, None, seed, policy_factory=behaviour_policy)
        return ep, env.unwrapped

    first, env = run(5)
    again, _ = run(5)
    other, _ = run(6)
    np.testing.assert_array_equal(first.observations, again.observations)
    np.testing.assert_array_equal(first.modes, again.modes)
    np.testing.assert_array_equal(first.extra["segment"], again.extra["segment"])
    assert not np.array_equal(first.observations[0], other.observations[0])
    assert len(first.modes) == len(first.observations) and set(np.unique(first.extra["segment"])) <= {0, 1, 2}
    assert env._info()["segment"] == env.track.pieces[env.piece].segment


def test_behaviour_policy_covers_every_surface_and_curve_type_without_early_crashes():
    episodes = _offline()
    shares = mode_shares(episodes, len(MODE_NAMES))
    assert shares.min() >= 0.05, dict(zip(MODE_NAMES, shares.round(3), strict=True))
    segments = np.concatenate([ep.extra["segment"][:-1] for ep in episodes])
    assert np.bincount(segments, minlength=3).min() > 0
    assert np.median([len(ep) for ep in episodes]) >= 150


@pytest.mark.slow  # mode statistics on larger data: the full tier
def test_surface_identifiable_on_the_held_out_layout():
    offline, active = _offline(), _active()
    x, y = transition_features(offline), np.concatenate([e.transition_modes for e in offline])
    xt, yt = transition_features(active), np.concatenate([e.transition_modes for e in active])
    clf = RandomForestClassifier(n_estimators=60, min_samples_leaf=2, n_jobs=1, random_state=0).fit(x, y)
    acc = float(np.mean(clf.predict(xt) == yt))
    majority = float(np.bincount(yt).max() / len(yt))
    assert acc >= 0.9 and acc >= majority + 0.5 * (1 - majority), (acc, majority)


@pytest.mark.slow  # mode statistics on larger data: the full tier
def test_surfaces_have_distinct_dynamics():
    """Per-surface forests predicting the change of the car's dynamic state (speed, yaw rate)
    from (o, a) fit their own surface's active-layout transitions far better than the others'.

    The targets are the env's ``dynamics_dims``: the LiDAR entries change with the geometry alike
    on every surface, and with 16 of them among the targets a joint forest spends its splits on
    geometry and hides the surface (tests/test_envs.py's all-entries version fails for this env).
    """
    offline, active = _offline(), _active()
    dims = list(LidarRacingEnv().dynamics_dims)
    obs_dim = offline[0].observations.shape[1]
    x, y = transition_features(offline), np.concatenate([e.transition_modes for e in offline])
    xt, yt = transition_features(active), np.concatenate([e.transition_modes for e in active])
    targets, targets_t = x[:, -obs_dim:][:, dims], xt[:, -obs_dim:][:, dims]
    scale = targets.std(0)
    models = {m: RandomForestRegressor(n_estimators=30, min_samples_leaf=3, n_jobs=1, random_state=0)
              .fit(x[y == m, :-obs_dim], targets[y == m] / scale) for m in np.unique(y)}
    for m in np.unique(yt):
        sel = yt == m
        errors = {k: float(np.mean((mod.predict(xt[sel, :-obs_dim]) - targets_t[sel] / scale) ** 2))
                  for k, mod in models.items()}
        assert errors[m] < 0.6 * min(e for k, e in errors.items() if k != m), (MODE_NAMES[m], errors)


def test_rgb_array_render():
    env = LidarRacingEnv(layout_seed=0, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    for _ in range(20):
        env.step(np.array([1.0, 0.0], np.float32))
    later = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    assert ((frame == (220, 30, 30)).all(axis=2)).any()  # the car
    assert not np.array_equal(frame, later)
    assert LidarRacingEnv(layout_seed=0).render() is None


def test_no_two_surfaces_share_a_net_acceleration_at_the_pedal_positions():
    accel = np.array(list(CARD_ACCEL.values()))
    gaps = [np.abs(accel[i][:, None] - accel[j][None, :]).min() for i in range(4) for j in range(i + 1, 4)]
    assert min(gaps) >= 0.45
