"""bouncing-ball and three-mode (REDSDS's synthetic systems): the dynamics their cards document."""

from __future__ import annotations

import numpy as np
import pytest

from bench.data import mode_shares
from bench.rollout import make_env, rollout
from envs import ENVS
from envs.three_mode import D_MAX, ThreeModeEnv

EMPTY = np.zeros(0, np.float32)


def _run(env, seed: int, steps: int, state) -> tuple[np.ndarray, list[int], list]:
    """Observations (steps + 1, 1), modes and ``state(env)`` after reset and after each step."""
    obs, info = env.reset(seed=seed)
    observations, modes, states = [obs], [info["mode"]], [state(env)]
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(EMPTY)
        assert reward == 0.0 and not term and not trunc
        observations.append(obs)
        modes.append(info["mode"])
        states.append(state(env))
    return np.array(observations), modes, states


@pytest.mark.parametrize("env_id", ["bouncing-ball", "three-mode"])
def test_no_actions_and_no_control_task(env_id):
    spec = ENVS.spec(env_id)
    env = make_env(env_id, spec.active_variant[0]).unwrapped
    assert env.action_space.shape == (0,) and env.observation_space.shape == (1,)
    assert all(b.rl_steps == 0 for b in spec.profiles.values())
    episode = rollout(env_id, spec.active_variant[0], 1, 30, 0)[0]
    assert episode.actions.shape == (30, 0) and episode.observations.shape == (31, 1)


@pytest.mark.parametrize("env_id", ["bouncing-ball", "three-mode"])
def test_reset_with_a_seed_is_deterministic_on_a_used_instance(env_id):
    spec = ENVS.spec(env_id)
    env = make_env(env_id, spec.active_variant[0]).unwrapped
    first, modes, _ = _run(env, 7, 80, lambda e: None)
    _run(env, 8, 50, lambda e: None)  # use the instance in between
    again, modes_again, _ = _run(env, 7, 80, lambda e: None)
    fresh, modes_fresh, _ = _run(make_env(env_id, spec.active_variant[0]).unwrapped, 7, 80, lambda e: None)
    assert np.array_equal(first, again) and np.array_equal(first, fresh)
    assert modes == modes_again == modes_fresh
    other, _, _ = _run(env, 9, 80, lambda e: None)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize("env_id", ["bouncing-ball", "three-mode"])
def test_every_mode_occurs_in_every_variant(env_id):
    spec = ENVS.spec(env_id)
    for variant in [*spec.offline_variants, spec.active_variant[0]]:
        episodes = rollout(env_id, variant, 10, spec.budget("quick").episode_steps, 0)
        assert mode_shares(episodes, spec.n_modes).min() > 0.15, variant


# -- bouncing-ball ------------------------------------------------------------------------------


def test_bouncing_ball_mode_flips_exactly_at_bounces():
    env = make_env("bouncing-ball", "active-redsds").unwrapped
    flips = 0
    for seed in range(20):
        _, modes, states = _run(env, seed, 100, lambda e: (e._y, e._v))
        y, v = np.array(states).T
        assert y[0] == int(y[0]) and 0 <= y[0] <= 9  # REDSDS: randint(10)
        assert np.allclose(np.abs(v), abs(v[0])) and 0 < abs(v[0]) < 0.5  # constant speed
        assert modes == [0 if vt < 0 else 1 for vt in v]  # mode = direction: 0 down, 1 up
        np.testing.assert_allclose(np.diff(y), v[:-1])  # the mode of o_t moves the ball to o_{t+1}
        beyond = (y[1:] > 10) | (y[1:] < 0)
        assert np.array_equal(np.diff(modes) != 0, beyond)  # a flip exactly where a wall is passed
        assert (y > -0.5).all() and (y < 10.5).all()
        flips += beyond.sum()
    assert flips > 20


def test_bouncing_ball_observation_noise_is_0_1():
    env = make_env("bouncing-ball", "active-redsds").unwrapped
    residuals = []
    for seed in range(40):
        obs, _, states = _run(env, seed, 100, lambda e: e._y)
        residuals.append(obs[:, 0] - np.array(states))
    residuals = np.concatenate(residuals)  # 4040 draws: the std's standard error is ~0.0011
    assert abs(residuals.mean()) < 0.01 and 0.095 < residuals.std() < 0.105


def test_bouncing_ball_variants_differ_in_speed_and_bounce_rate():
    def flips_per_episode(variant):
        episodes = rollout("bouncing-ball", variant, 40, 100, 0)
        return np.mean([np.sum(np.diff(ep.modes) != 0) for ep in episodes])

    env = make_env("bouncing-ball", "slow").unwrapped
    draws = []
    for seed in range(300):
        env.reset(seed=seed)
        draws.append(env._v)
    draws = np.array(draws)
    assert draws.min() < -0.2 and draws.max() > 0.2 and (np.abs(draws) < 0.25).all()
    slow, fast, redsds = (flips_per_episode(v) for v in ("slow", "fast", "active-redsds"))
    assert slow < redsds < fast and fast > 2 * slow


# -- three-mode ---------------------------------------------------------------------------------


def _three_mode_state(env):
    return env._x.copy(), env._z, env._c, env._y.copy()


def test_three_mode_parameters_are_redsds():
    system = ThreeModeEnv().system
    # REDSDS draws them after np.random.seed(42): these are its offsets and emission offsets.
    np.testing.assert_allclose(system["b"], [[0, 0], [0.06049057, -0.47832006], [-0.43122946, -0.14057188]],
                               atol=1e-7)
    np.testing.assert_allclose(system["d"][:, 0], [2, 2, 0])
    np.testing.assert_allclose(system["C"][0], [[-1.01283112, 0.31424733]], atol=1e-7)
    for k, theta in enumerate(np.linspace(0, np.pi / 4, 3)):  # 0.99 x a rotation by theta_k
        eig = np.linalg.eigvals(system["A"][k])
        np.testing.assert_allclose(np.abs(eig), 0.99)
        np.testing.assert_allclose(np.sort(np.abs(np.angle(eig))), [theta, theta], atol=1e-7)
        np.testing.assert_allclose(system["A"][k] @ system["A"][k].T, 0.99**2 * np.eye(2), atol=1e-12)


def test_three_mode_rotation_dynamics_and_emission_per_mode():
    env = make_env("three-mode", "active-redsds").unwrapped
    s = env.system
    latent = {k: [] for k in range(3)}
    emission = {k: [] for k in range(3)}
    for seed in range(15):
        obs, modes, states = _run(env, seed, 200, _three_mode_state)
        for t, (x, z, _, y) in enumerate(states):
            assert obs[t, 0] == np.float32(y[0]) and modes[t] == z  # obs is the 1-D emission
            emission[z].append(y[0] - (s["C"][z] @ x + s["d"][z])[0])
            if t:  # x_t = A_z x_{t-1} + b_z + noise under the mode z_t of the new step
                latent[z].append(x - (s["A"][z] @ states[t - 1][0] + s["b"][z]))
    for k in range(3):
        lat, em = np.array(latent[k]), np.array(emission[k])
        assert len(em) > 300
        assert np.all(np.abs(lat.mean(0)) < 0.02) and np.all(np.abs(lat.std(0) - 0.1) < 0.01), k
        assert abs(em.mean()) < 0.04 and abs(em.std() - 0.2) < 0.02, k
    # Under another mode's dynamics the residuals are far larger: the modes' dynamics differ.
    x0 = np.array([1.0, 1.0])
    steps = [s["A"][k] @ x0 + s["b"][k] for k in range(3)]
    assert min(np.linalg.norm(steps[i] - steps[j]) for i in range(3) for j in range(i)) > 0.3


def test_three_mode_segments_last_at_most_20_steps_with_redsds_durations():
    allowed = {0: {6, 11, 16, 20}, 1: {8, 17, 19, 20}, 2: {13, 16, 18, 20}}
    env = make_env("three-mode", "active-redsds").unwrapped
    seen = {k: set() for k in range(3)}
    for seed in range(15):
        _, modes, states = _run(env, seed, 200, _three_mode_state)
        counts = np.array([c for _, _, c, _ in states])
        assert counts.max() < D_MAX and counts[0] == 0
        starts = np.flatnonzero(counts == 0)
        # The count goes up by one within a segment, and the mode changes only where it restarts.
        assert np.all((np.diff(counts) == 1) | (counts[1:] == 0))
        assert all(modes[t] == modes[t - 1] for t in range(1, len(modes)) if counts[t] > 0)
        for a, b in zip(starts[:-1], starts[1:]):  # whole segments (the last one may be cut off)
            assert b - a <= D_MAX
            seen[modes[a]].add(int(b - a))
    for k in range(3):
        assert seen[k] and seen[k] <= allowed[k], (k, seen[k])
    assert set().union(*seen.values()) >= {6, 8, 13, 20}


def test_three_mode_variants_differ_in_their_transition_structure():
    def next_mode_counts(variant):
        env = make_env("three-mode", variant).unwrapped
        counts = np.zeros((3, 3))
        for seed in range(10):
            _, modes, states = _run(env, seed, 200, _three_mode_state)
            starts = [t for t, (_, _, c, _) in enumerate(states) if c == 0]
            for a, b in zip(starts[:-1], starts[1:]):
                counts[modes[a], modes[b]] += 1
        return counts / counts.sum(1, keepdims=True)

    cyclic, reverse = next_mode_counts("cyclic"), next_mode_counts("reverse")
    for k in range(3):
        assert cyclic[k, (k + 1) % 3] > 0.6 and reverse[k, (k - 1) % 3] > 0.6


def test_control_on_an_env_without_a_control_task_is_a_one_line_usage_error(capsys):
    from bench.cli import main
    from bench.harness import make_specs

    with pytest.raises(ValueError, match="^env 'bouncing-ball' has no control task"):
        make_specs(["sac"], ["bouncing-ball"], [0], "smoke", tasks=["control"])
    # A method with both tasks runs only the modes task here, and control where there is one.
    specs = make_specs(["swmpo"], ["three-mode", "toy-switching"], [0], "smoke")
    assert [(s.env, s.task) for s in specs] == [("three-mode", "modes"), ("toy-switching", "modes"),
                                                ("toy-switching", "control")]
    assert main(["run", "--task", "control", "--env", "three-mode", "--method", "sac", "--profile", "smoke",
                 "--seeds", "1", "--results", "/nonexistent/never-written"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has no control task" in err
