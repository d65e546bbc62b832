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
# A parallel (PettingZoo) env's API checks, mode labels, card task and rendering are tested in its
# own file with pettingzoo.test (tests/test_env_multi_pointmass.py); the data tests below run on it.
GYMNASIUM_SPECS = [pytest.param(s, marks=pytest.mark.skip(reason="parallel env: pettingzoo.test in its own file"))
                   if s.multi_agent else s for s in SPECS]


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


@pytest.mark.parametrize("spec", GYMNASIUM_SPECS, ids=ids)
def test_gymnasium_and_sb3_checkers(spec):
    env = make_env(spec.id, spec.active_variant[0]).unwrapped
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    env.close()


@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_spec_states_the_envs_dynamics_dims(spec):
    """The registration's static ``dynamics_dims`` (what the harness reads without building an env)
    is the built env's own."""
    from bench.rollout import dynamics_dims

    env = make_env(spec.id, spec.active_variant[0])
    assert spec.dynamics_dims == dynamics_dims(env)
    env.close()


@pytest.mark.parametrize("spec", GYMNASIUM_SPECS, ids=ids)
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


# -- each env's task as its card (module docstring) defines it -----------------------------------
# A check drives the unwrapped env (towards termination where the task can terminate) and returns
# per step (obs, action, next_obs, step reward, step terminated, reward by the card, termination by
# the card), the card's values computed from the env's privileged state, not from reward_fn.
Step = tuple[np.ndarray, np.ndarray, np.ndarray, float, bool, float, bool]


def _toy_switching(env) -> tuple[list[Step], bool]:
    """Reward ``-|x'|_2``; never terminates, even pushed against the state limit."""
    steps = []
    for seed, push in ((0, 1.0), (1, -1.0)):
        obs, _ = env.reset(seed=seed)
        for _ in range(150):
            act = np.array([push], np.float32)
            nxt, r, term, _, _ = env.step(act)
            steps.append((obs, act, nxt, r, term, -float(np.hypot(*env._x)), False))
            obs = nxt
    return steps, False


def _pointmass(env) -> tuple[list[Step], bool]:
    """Reward ``-0.1 |goal - p'|`` and +10 on arrival within 0.3, which terminates: a PD
    controller drives the mass to the goal."""
    steps, radius = [], 0.3  # the card's numbers, not the module's constants
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        for _ in range(400):
            p, v = np.array(env._state[:2]), np.array(env._state[2:])
            act = np.clip(2.0 * (np.array(env._goal) - p) - v, -1, 1).astype(np.float32)
            nxt, r, term, _, _ = env.step(act)
            dist = float(np.hypot(env._goal[0] - env._state[0], env._goal[1] - env._state[1]))
            steps.append((obs, act, nxt, r, term, -0.1 * dist + 10.0 * (dist < radius), dist < radius))
            obs = nxt
            if term:
                break
        assert term, f"seed {seed}: the controller should reach the goal"
    return steps, True


def _lidar_racing(env) -> tuple[list[Step], bool]:
    """Reward = centreline progress during the step; a LiDAR range below 1.05 m terminates:
    full throttle at full lock drives into a wall."""
    steps, hit, width = [], 1.05, 8.0  # the card's numbers, not the module's constants
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        for _ in range(400):
            s0 = env.s
            act = np.array([1.0, 1.0 if seed % 2 else -1.0], np.float32)
            nxt, r, term, _, _ = env.step(act)
            length = env.track.length
            progress = (env.s - s0 + length / 2) % length - length / 2
            wall = width / 2 - abs(env.lateral)  # distance to the near wall, from the true pose
            rays = nxt[: env.n_rays]
            assert rays.min() >= wall - 0.02  # the LiDAR never sees a wall nearer than it is
            steps.append((obs, act, nxt, r, term, progress, bool(rays.min() < hit)))
            obs = nxt
            if term:
                break
        assert term and wall < hit, f"seed {seed}: the car should hit the wall"
    return steps, True


def _salamander(env) -> tuple[list[Step], bool]:
    """Reward = the centre of mass's x velocity after the step (here the mass-weighted mean of the
    bodies' velocities, from MuJoCo directly); never terminates. Walking on land, swimming in water."""
    import mujoco

    from envs.salamander import SWIM, WALK, gait_action, heading_turn

    m, d = env.model, env.data
    bodies = [b for b in range(m.nbody) if m.body_rootid[b] == env._trunk[0]]
    mass = sum(m.body_mass[b] for b in bodies)
    velocity = np.zeros(6)
    steps = []
    a, b = env.pools[0]
    for gait, x in ((WALK, -2.5), (SWIM, (a + b) / 2 - 0.7)):
        obs, _ = env.reset(seed=0, options={"x": x})
        for t in range(60):
            act = gait_action(gait, t * env.dt, heading_turn(env)).astype(np.float32)
            nxt, r, term, _, _ = env.step(act)
            vx = 0.0
            for body in bodies:
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
                vx += m.body_mass[body] * velocity[3]
            steps.append((obs, act, nxt, r, term, vx / mass, False))
            obs = nxt
    assert max(s[5] for s in steps) > 0.1  # the robot does move forward
    return steps, False


def _bipedal_hardcore(env) -> tuple[list[Step], bool]:
    """gymnasium's reward ``130/30 dx - 5 (|angle'| - |angle|) - 0.028 sum|a|`` or -100 on a fall;
    a fall or the finish terminates: random actions, some beyond the action bounds (gymnasium clips
    |a| at 1 in the torque cost), make the walker fall."""
    from gymnasium.envs.box2d import bipedal_walker as bw

    finish = (bw.TERRAIN_LENGTH - bw.TERRAIN_GRASS) * bw.TERRAIN_STEP
    steps, falls = [], 0
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(300):
            x0, angle0 = env.hull.position[0], env.hull.angle
            act = rng.uniform(-1.3, 1.3, 4).astype(np.float32)
            nxt, r, term, _, _ = env.step(act)
            x1, angle1 = env.hull.position[0], env.hull.angle
            fell = bool(env.game_over or x1 < 0)
            expected = -100.0 if fell else \
                130 / 30 * (x1 - x0) - 5 * (abs(angle1) - abs(angle0)) - 0.028 * np.clip(np.abs(act), 0, 1).sum()
            steps.append((obs, act, nxt, r, term, expected, fell or x1 > finish))
            obs = nxt
            falls += fell
            if term:
                break
    assert falls >= 2
    return steps, True


def _no_task(env) -> tuple[list[Step], bool]:
    """No actions and no task (bouncing-ball, three-mode): reward 0, never terminates."""
    steps = []
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        for _ in range(150):
            act = np.zeros(0, np.float32)
            nxt, r, term, _, _ = env.step(act)
            steps.append((obs, act, nxt, r, term, 0.0, False))
            obs = nxt
    return steps, False


def _cheetah_terrain(env) -> tuple[list[Step], bool]:
    """Reward = the centre of mass's x velocity after the step (here the mass-weighted mean of the
    bodies' velocities, from MuJoCo directly); never terminates. The gait on each surface."""
    import mujoco

    from envs.cheetah_terrain import gait_action

    m, d = env.physics.model.ptr, env.physics.data.ptr
    mass = m.body_mass.sum()
    velocity = np.zeros(6)
    steps = []
    for surface in range(3):
        a, b = next((a, b) for a, b, s in env.patches if s == surface and a >= 0)
        obs, _ = env.reset(seed=0, options={"x": (a + b) / 2})
        for t in range(40):
            act = gait_action(t * env.dt).astype(np.float32)
            nxt, r, term, _, _ = env.step(act)
            vx = 0.0
            for body in range(1, m.nbody):
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
                vx += m.body_mass[body] * velocity[3]
            steps.append((obs, act, nxt, r, term, vx / mass, False))
            obs = nxt
    assert max(s[5] for s in steps) > 0.5  # the cheetah does run forward
    return steps, False


def _steps_as_recorded(env) -> tuple[list[Step], bool | None]:
    """An env without a card check here: random actions, step's own reward and termination taken as
    the card's, so only the batched ``reward_fn`` / ``termination_fn`` are checked against them."""
    steps = []
    env.action_space.seed(0)
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        for _ in range(100):
            act = env.action_space.sample()
            nxt, r, term, trunc, _ = env.step(act)
            steps.append((obs, act, nxt, r, term, r, term))
            obs = nxt
            if term or trunc:
                break
    return steps, None


# The card's task written out independently of the env's code, for the suite's own envs; an env
# added without one gets the consistency check alone.
CARD_TASKS = {"toy-switching": _toy_switching, "pointmass": _pointmass, "lidar-racing": _lidar_racing,
              "salamander": _salamander, "bipedal-hardcore": _bipedal_hardcore,
              "bouncing-ball": _no_task, "three-mode": _no_task, "cheetah-terrain": _cheetah_terrain}


@pytest.mark.parametrize("spec", GYMNASIUM_SPECS, ids=ids)
def test_reward_and_termination_are_the_cards_task(spec):
    """Step's reward and termination, and the batched reward_fn/termination_fn the model-based
    methods plan with, equal the task the env's card defines, on states where the task
    terminates where it can."""
    env = make_env(spec.id, spec.active_variant[0]).unwrapped
    steps, terminates = CARD_TASKS.get(spec.id, _steps_as_recorded)(env)
    obs, act, nxt = (np.array([s[i] for s in steps]) for i in range(3))
    reward, term, card_reward, card_term = (np.array([s[i] for s in steps]) for i in range(3, 7))
    np.testing.assert_allclose(reward, card_reward, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(term, card_term)
    np.testing.assert_allclose(env.reward_fn(obs, act, nxt), card_reward, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(env.termination_fn(obs, act, nxt), card_term)
    if terminates:
        assert card_term.sum() >= 2 and not card_term[:-1].all()
    elif terminates is False:
        assert not card_term.any()
        rng = np.random.default_rng(0)  # and on arbitrary states far outside the data
        wild = [50.0 * rng.standard_normal((64, *space.shape)) for space in (env.observation_space,
                                                                             env.action_space, env.observation_space)]
        assert not env.termination_fn(*wild).any()
    env.close()


@pytest.mark.parametrize("spec", GYMNASIUM_SPECS, ids=ids)
def test_rgb_array_render_without_display(spec):
    env = make_env(spec.id, spec.active_variant[0], render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    env.close()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8 and frame.std() > 0


@pytest.mark.slow  # env statistics on quick-size data: the full tier
@pytest.mark.parametrize("spec", SPECS, ids=ids)
def test_behaviour_policy_visits_every_mode(spec):
    shares = mode_shares(_offline(spec.id), spec.n_modes)
    assert shares.min() >= spec.min_mode_share, dict(zip(spec.mode_names, shares.round(3)))


def _unless_known_limit(contract: str, specs) -> list:
    """The specs, those whose registration names ``contract`` in ``known_limits`` (a measured
    reason the env does not meet it) marked as expected failures."""
    return [pytest.param(s, marks=pytest.mark.xfail(reason=s.known_limits[contract], strict=False))
            if contract in s.known_limits else s for s in specs]


@pytest.mark.slow  # env statistics on quick-size data: the full tier
@pytest.mark.parametrize("spec", _unless_known_limit("single_step_identifiable", SPECS), ids=ids)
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


DYNAMIC_SPECS = [s for s in SPECS if not s.observational_modes]
OBSERVATIONAL_SPECS = [s for s in SPECS if s.observational_modes]


@pytest.mark.slow  # env statistics on quick-size data: the full tier
@pytest.mark.parametrize("spec", _unless_known_limit("distinct_dynamics", DYNAMIC_SPECS),
                         ids=lambda s: s.id)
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


@pytest.mark.slow  # env statistics on quick-size data: the full tier
@pytest.mark.parametrize("spec", OBSERVATIONAL_SPECS, ids=lambda s: s.id)
def test_observational_modes_are_identifiable_from_the_observation_alone(spec):
    """An env whose modes differ in what the observation shows rather than in the dynamics (the
    bipedal-hardcore terrains; the measured forward-model errors are in its card): a forest on o_t
    alone labels the held-out active variant's transitions (>= 0.9, well above the majority)."""
    acc = diagnostics.observation_identifiability(_offline(spec.id), _active(spec.id))
    yt = np.concatenate([e.transition_modes for e in _active(spec.id)])
    majority = np.bincount(yt).max() / len(yt)
    assert acc >= 0.9 and acc >= majority + 0.5 * (1 - majority), (acc, majority)
