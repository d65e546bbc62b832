"""multi-pointmass specifics: PettingZoo conformance, the mode labels, the couplings (collisions,
wake), PointMass with one agent, seeding, the card's task, and the per-agent episodes of the data."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from pettingzoo.utils import parallel_to_aec

from bench import data, diagnostics, protocol
from bench.data import DataRequest
from bench.rollout import make_env, rollout, rollout_parallel_episode
from envs import ENVS
from envs.multi_pointmass import (
    DRAG,
    DT,
    RADIUS,
    WAKE_GAIN,
    WAKE_SCALE,
    WATER,
    MultiPointMassEnv,
    behaviour_policy,
    collide,
)
from envs.pointmass import PointMassEnv

ENV_ID = "multi-pointmass"
SPEC = ENVS.spec(ENV_ID)
ACTIVE = SPEC.active_variant[0]


def _pd(env: MultiPointMassEnv, agent: str) -> np.ndarray:
    """A PD controller on the privileged state to the agent's goal."""
    i = env.agent_index[agent]
    return np.clip(2.0 * (env._goal[i] - env._pos[i]) - env._vel[i], -1, 1).astype(np.float32)


# -- PettingZoo conformance ------------------------------------------------------------------------

@pytest.mark.parametrize("n_agents", [2, 3])
def test_pettingzoo_parallel_api_seed_and_aec_api(n_agents):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # pettingzoo.test warns on soft violations: none here
        parallel_api_test(MultiPointMassEnv(layout_seed=1000, n_agents=n_agents), num_cycles=300)
        parallel_seed_test(lambda: MultiPointMassEnv(layout_seed=1000, n_agents=n_agents), num_cycles=300)
        api_test(parallel_to_aec(MultiPointMassEnv(layout_seed=1000, n_agents=n_agents)), num_cycles=300)


def test_spaces_are_the_same_objects_on_every_call():
    env = make_env(ENV_ID, ACTIVE)
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.observation_space(agent).shape == (11,) and env.action_space(agent).shape == (2,)
    a, b = env.possible_agents
    assert env.observation_space(a) is not env.observation_space(b)  # each agent seeds its own


def test_parallel_api_when_agents_finish_one_by_one():
    """Driven to their goals, agents terminate one at a time; a finished agent gets no more
    entries, leaves the arena and shows as absent (zeros) in the others' observations."""
    env = MultiPointMassEnv(layout_seed=1000, n_agents=2, max_cycles=400)
    finished = []
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            live = list(env.agents)
            obs, _, terms, truncs, infos = env.step({a: _pd(env, a) for a in live})
            assert set(obs) == set(terms) == set(truncs) == set(infos) == set(live)
            done = [a for a in live if terms[a]]
            assert env.agents == [a for a in live if not (terms[a] or truncs[a])]
            if len(done) == 1 and env.agents:
                other = env.agents[0]
                assert np.all(obs[other][6:] == 0.0) and not env._active[env.agent_index[done[0]]]
                finished.append(seed)
        if len(finished) >= 3:
            break
    assert len(finished) >= 3, finished
    with pytest.raises(RuntimeError, match="no agent"):
        env.step({})


# -- modes -------------------------------------------------------------------------------------------

def test_mode_in_infos_at_reset_and_every_step_is_the_terrain_under_each_agent():
    env = make_env(ENV_ID, ACTIVE, episode_steps=150)
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=3)
    seen = set()
    steps = 0
    while True:
        for agent in obs:
            i = env.agent_index[agent]
            mode = infos[agent]["mode"]
            assert type(mode) is int and 0 <= mode < SPEC.n_modes
            assert mode == env.mode_at(*env._pos[i])
            seen.add(mode)
        if not env.agents:
            break
        obs, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
        steps += 1
    assert steps == 150 and tuple(env.mode_names) == SPEC.mode_names and env.dynamics_dims == (2, 3)


def test_one_agent_is_pointmass():
    """With ``n_agents=1`` (no couplings) the same seed and actions give PointMass's episode."""
    for seed in range(4):
        multi, single = MultiPointMassEnv(layout_seed=1000, n_agents=1, max_cycles=300), PointMassEnv(layout_seed=1000)
        obs, infos = multi.reset(seed=seed)
        ref, ref_info = single.reset(seed=seed)
        np.testing.assert_array_equal(obs["agent_0"], ref)
        assert infos["agent_0"] == ref_info
        rng = np.random.default_rng(seed)
        for _ in range(300):
            act = rng.uniform(-1, 1, 2).astype(np.float32)
            obs, rew, term, _, infos = multi.step({"agent_0": act})
            ref, ref_rew, ref_term, _, ref_info = single.step(act)
            np.testing.assert_array_equal(obs["agent_0"], ref)
            assert (rew["agent_0"], term["agent_0"], infos["agent_0"]) == (ref_rew, ref_term, ref_info)
            if ref_term:
                break


# -- couplings ---------------------------------------------------------------------------------------

def test_collisions_conserve_momentum_and_energy_and_separate_the_discs():
    rng = np.random.default_rng(0)
    for _ in range(200):
        pos = rng.uniform(4, 6, (3, 2))
        vel = rng.normal(0, 1, (3, 2))
        p0, v0 = pos.copy(), vel.copy()
        hit = collide(pos, vel, np.ones(3, dtype=bool))
        np.testing.assert_allclose(vel.sum(0), v0.sum(0), atol=1e-12)  # momentum (equal masses)
        np.testing.assert_allclose((vel**2).sum(), (v0**2).sum(), rtol=1e-12)  # kinetic energy
        np.testing.assert_allclose(pos.mean(0), p0.mean(0), atol=1e-12)  # pushed apart symmetrically
        untouched = ~hit
        np.testing.assert_array_equal(vel[untouched], v0[untouched])
    # A head-on pair exchanges velocities and ends at touching distance; an inactive agent is a ghost.
    pos = np.array([[5.0, 5.0], [5.4, 5.0], [5.2, 5.0]])
    vel = np.array([[1.0, 0.0], [-0.5, 0.0], [0.0, 3.0]])
    hit = collide(pos, vel, np.array([True, True, False]))
    np.testing.assert_allclose(vel[:2], [[-0.5, 0.0], [1.0, 0.0]])
    assert np.isclose(np.hypot(*(pos[1] - pos[0])), 2 * RADIUS) and hit.tolist() == [True, True, False]
    np.testing.assert_array_equal(vel[2], [0.0, 3.0])
    # Separating discs still overlapping are pushed apart but keep their velocities.
    pos, vel = np.array([[5.0, 5.0], [5.3, 5.0]]), np.array([[-1.0, 0.0], [1.0, 0.0]])
    collide(pos, vel, np.ones(2, dtype=bool))
    np.testing.assert_array_equal(vel, [[-1.0, 0.0], [1.0, 0.0]])


def _placed(env: MultiPointMassEnv, pos, vel, seed: int = 0) -> MultiPointMassEnv:
    env.reset(seed=seed)
    env._pos, env._vel = np.array(pos, dtype=float), np.array(vel, dtype=float)
    return env


def test_in_env_collision_redistributes_momentum_between_agents():
    """Two masses about to overlap: with collisions the step's total momentum is the one without
    (the contact only moves momentum between them), the discs end apart and their velocities differ."""
    pos, vel = [[5.0, 5.0], [5.65, 5.0]], [[1.5, 0.2], [-1.5, 0.0]]
    act = {"agent_0": np.array([1.0, 0.0], np.float32), "agent_1": np.array([-1.0, 0.0], np.float32)}
    on = _placed(MultiPointMassEnv(layout_seed=1000), pos, vel)
    off = _placed(MultiPointMassEnv(layout_seed=1000, collisions=False), pos, vel)
    on.step(act)
    off.step(act)
    np.testing.assert_allclose(on._vel.sum(0), off._vel.sum(0), atol=1e-12)
    assert np.hypot(*(off._pos[1] - off._pos[0])) < 2 * RADIUS <= np.hypot(*(on._pos[1] - on._pos[0])) + 1e-12
    assert on._vel[0, 0] < 0 < on._vel[1, 0]  # they bounced
    assert off._vel[0, 0] > 0 > off._vel[1, 0]


def _water_disc(env: MultiPointMassEnv, radius: float) -> np.ndarray:
    """A point whose disc of ``radius`` is all water."""
    cells = np.argwhere(env.grid == WATER)
    rng = np.random.default_rng(0)
    for row, col in cells[rng.permutation(len(cells))]:
        centre = (np.array([col, row]) + 0.5) * 10.0 / env.grid.shape[0]
        angle = np.linspace(0, 2 * np.pi, 32)
        ring = centre + radius * np.stack([np.cos(angle), np.sin(angle)], 1)
        if np.all(env._modes(np.clip(ring, 0, 10)) == WATER):
            return centre
    raise AssertionError("no water disc")


def test_wake_carries_a_swimmer_near_another_and_nowhere_else():
    """Agent 0 in water with agent 1 swimming 1.0 away: its velocity change gains
    ``dt * c_water * 0.5 w v_1`` (the card's wake) over the wake switched off; with agent 0 on
    land (no current there) agent 1's wake changes nothing."""
    probe = MultiPointMassEnv(layout_seed=1000)
    centre = _water_disc(probe, 1.2)
    near = [centre, centre + [0.0, 1.0]]
    v1 = np.array([1.2, -0.4])
    vel = [[0.0, 0.0], v1]
    act = {"agent_0": np.zeros(2, np.float32), "agent_1": np.zeros(2, np.float32)}

    def step(env, pos):
        _placed(env, pos, vel).step(act)
        return env._vel[0].copy()

    with_wake = step(MultiPointMassEnv(layout_seed=1000), near)
    without = step(MultiPointMassEnv(layout_seed=1000, wake=0.0), near)
    w = np.exp(-1.0 / (2 * WAKE_SCALE**2))
    np.testing.assert_allclose(with_wake - without, DT * DRAG[WATER] * WAKE_GAIN * w * v1, rtol=1e-9)
    assert np.linalg.norm(with_wake - without) > 4 * 0.005  # a step's velocity noise has std 0.005
    land = (np.argwhere(probe.grid == 0)[0][::-1] + 0.5) * 0.1
    far = [land, centre]
    np.testing.assert_array_equal(step(MultiPointMassEnv(layout_seed=1000), far),
                                  step(MultiPointMassEnv(layout_seed=1000, wake=0.0), far))


def test_observations_show_the_other_agents():
    env = MultiPointMassEnv(layout_seed=1000, n_agents=3)
    obs, _ = env.reset(seed=5)
    obs, *_ = env.step({a: np.array([0.3, -0.2], np.float32) for a in env.agents})
    for agent, o in obs.items():
        i = env.agent_index[agent]
        others = [j for j in range(3) if j != i]
        for slot, j in enumerate(others):
            present, dx, dy, vx, vy = o[6 + 5 * slot: 11 + 5 * slot]
            assert present == 1.0
            np.testing.assert_allclose([dx, dy], env._pos[j] - env._pos[i], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose([vx, vy], env._vel[j], rtol=1e-6, atol=1e-6)
        assert env.observation_space(agent).contains(o)


# -- seeding -----------------------------------------------------------------------------------------

def _episode(env, seed: int) -> tuple[list, list, list]:
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    observations, rewards, modes = [obs], [], [infos]
    while env.agents:
        obs, rew, _, _, infos = env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
        observations.append(obs)
        rewards.append(rew)
        modes.append(infos)
    return observations, rewards, modes


def test_reset_with_a_seed_on_a_used_instance_reproduces_a_fresh_one():
    used = make_env(ENV_ID, ACTIVE, 200)
    for seed in range(4):
        _episode(used, 1000 + seed)
        fresh = make_env(ENV_ID, ACTIVE, 200)
        first, second = _episode(used, seed), _episode(fresh, seed)
        for a, b in zip(first, second, strict=True):
            assert len(a) == len(b)
            for x, y in zip(a, b, strict=True):
                assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x), seed
    assert _episode(used, 1)[0][5]["agent_0"].tolist() != _episode(used, 2)[0][5]["agent_0"].tolist()


# -- the card's task -----------------------------------------------------------------------------------

def test_reward_and_termination_are_the_cards_task_per_agent():
    """Each agent's step reward ``-0.1 |goal - p'|`` and +10 on arrival within 0.3, which terminates
    it; the batched ``reward_fn`` / ``termination_fn`` on one agent's transitions agree."""
    env = MultiPointMassEnv(layout_seed=1000, max_cycles=400)
    rows = []  # obs, act, next obs, reward, terminated, card reward, card terminated
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            act = {a: _pd(env, a) for a in env.agents}
            nxt, rew, term, _, _ = env.step(act)
            for a in act:
                i = env.agent_index[a]
                dist = float(np.hypot(*(env._goal[i] - env._pos[i])))
                rows.append((obs[a], act[a], nxt[a], rew[a], term[a], -0.1 * dist + 10.0 * (dist < 0.3), dist < 0.3))
            obs = nxt
    o, a, n = (np.array([r[k] for r in rows]) for k in range(3))
    reward, term, card_reward, card_term = (np.array([r[k] for r in rows]) for k in range(3, 7))
    np.testing.assert_allclose(reward, card_reward, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(term, card_term)
    np.testing.assert_allclose(env.reward_fn(o, a, n), card_reward, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(env.termination_fn(o, a, n), card_term)
    assert card_term.sum() >= 6  # most agents reached their goals


def test_rgb_array_render():
    env = MultiPointMassEnv(layout_seed=1000, render_mode="rgb_array")
    env.reset(seed=0)
    env.step({a: env.action_space(a).sample() for a in env.agents})
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8 and frame.std() > 0
    assert MultiPointMassEnv().render() is None


# -- data: one episode per agent ----------------------------------------------------------------------

def test_rollout_gives_one_episode_per_agent_and_the_agents_meet():
    episodes = rollout(ENV_ID, "layout-1", 6, 200, 0)
    assert len(episodes) == 12
    assert [int(ep.extra["agent"][0]) for ep in episodes] == [0, 1] * 6
    for ep in episodes:
        assert len(ep.extra["agent"]) == len(ep.modes) == len(ep) + 1 and len(set(ep.extra["agent"])) == 1
        assert ep.variant == "layout-1" and (ep.terminations[-1] or ep.truncations[-1])
    # Two agents of one env episode share its steps until one finishes: they are coupled streams.
    a, b = episodes[0], episodes[1]
    steps = min(len(a), len(b))
    np.testing.assert_allclose(a.observations[: steps + 1, 7:9], -b.observations[: steps + 1, 7:9], atol=1e-5)
    # The behaviour policy brings them close (into each other's wake) and into contact.
    obs = np.concatenate([ep.observations[:-1] for ep in episodes])
    dist = np.where(obs[:, 6] > 0, np.hypot(obs[:, 7], obs[:, 8]), np.inf)
    assert (dist < 1.5).mean() > 0.1 and (dist < 2 * RADIUS + 0.05).mean() > 0.005, np.percentile(dist, [1, 5, 10])


def test_minari_dataset_keeps_the_agent_and_the_scored_test_episodes_keep_it():
    request = DataRequest(ENV_ID, ACTIVE, 2, 60, 11)
    first = data.collect(request)
    again = data.collect(request)  # from the Minari cache
    assert len(first) == len(again) == 4
    for x, y in zip(first, again, strict=True):
        np.testing.assert_array_equal(x.observations, y.observations)
        np.testing.assert_array_equal(x.modes, y.modes)
        np.testing.assert_array_equal(x.extra["agent"], y.extra["agent"])
    params = protocol.protocol_params(ENV_ID, "smoke", 0)
    dataset, test = protocol.build(ENV_ID, params)
    budget = SPEC.budget("smoke")
    assert len(test) == 2 * budget.test_episodes and [int(ep.extra["agent"][0]) for ep in test] == [0, 1]
    assert len(dataset.offline) == 2 * budget.offline_episodes * len(SPEC.offline_variants)
    assert all(ep.modes is None and ep.extra == {} for ep in dataset.episodes)  # the method's copy


def _data(n_offline: int, n_active: int, **kwargs) -> tuple[list, list]:
    def episodes(variant: str, n: int, seed: int) -> list:
        env = make_env(ENV_ID, variant, 200, **kwargs)
        return [ep for i in range(n) for ep in rollout_parallel_episode(env, behaviour_policy, seed + i, variant)]

    offline = [ep for i, v in enumerate(SPEC.offline_variants) for ep in episodes(v, n_offline, 1000 * i)]
    return offline, episodes(ACTIVE, n_active, 99_000)


@pytest.mark.slow  # mode statistics on larger data: the full tier
def test_without_collisions_the_modes_are_identifiable_and_distinct_from_single_transitions():
    """The suite's single-transition checks (tests/test_envs.py) are expected to fail here only
    because of the collisions: with them off (the wake on) the modes pass both."""
    offline, active = _data(10, 10, collisions=False)  # test_envs.py's data, collisions off
    scores = diagnostics.identifiability(offline, active)
    assert scores["accuracy"] >= 0.9, scores
    for m, row in diagnostics.distinctness(offline, active, (2, 3)).items():
        assert row[m] < 0.7 * min(e for k, e in row.items() if k != m), (m, row)
