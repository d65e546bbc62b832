"""SWMPO's FSM in imagination, the control task's world model, on PointMass (the quick profile's
data, a small fit): its predicates read only what a rollout has, (o, a, predicted o'), so imagined
rollouts take every transition that tracking the real episodes takes, switch from land to water
where tracking the same drive does, and start in the state tracking would be in. An FSM on
``"transition+errors"`` (the modes task's default) fails the first two checks."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from bench import protocol, suite
from bench.episode import Episode, stack_transitions
from bench.harness import make_specs
from envs.pointmass import GRID, SIZE, PointMassEnv
from methods.swmpo import SWMPO
from methods.swmpo.control import FSMWorldModel
from methods.swmpo.fsm import FSM

torch.set_num_threads(1)

# The quick profile's data (60 offline and 3 active episodes of 200 steps) with a small fit (~15 s):
# on the smoke profile's 900 offline transitions SWMPO finds no water primitive on some seeds.
BUDGET = {"n_restarts": 1, "refine_rounds": 2, "max_steps": 600}
N_ROLLOUTS, HORIZON = 1000, 30
LAND, WATER = 0, 1  # envs.pointmass.MODE_NAMES


@dataclass
class Fitted:
    method: SWMPO
    wm: FSMWorldModel
    active: list[Episode]  # the active budget the FSM was synthesised from, labels kept for the checks
    test: list[Episode]
    env: PointMassEnv  # the active layout


@functools.cache
def fit_control(seed: int) -> Fitted:
    """SWMPO's world model through the control task's own hook (``_init_world_model``)."""
    spec = make_specs(["swmpo"], ["pointmass"], [seed], "quick", tasks=["control"])[0]
    groups = protocol.load("pointmass", spec.protocol)
    dataset, test = protocol.build("pointmass", spec.protocol, groups=groups)
    method = SWMPO(**{**spec.params, **BUDGET}, seed=seed)
    wm = method._init_world_model(dataset, None)
    layout = suite.envs().spec("pointmass").variant_kwargs(spec.protocol["active_variant"])["layout_seed"]
    return Fitted(method, wm, protocol.pooled(groups["active"]), test, PointMassEnv(layout_seed=layout))


@pytest.fixture(scope="module")
def fitted() -> Fitted:
    return fit_control(0)


def error_feature_model(fitted: Fitted) -> FSMWorldModel:
    """The same synthesis on ``"transition+errors"`` (what the control task rolled out before)."""
    method = fitted.method
    fsm = method.synthesise(method.synthesis_base_, "transition+errors").fsm
    with pytest.warns(UserWarning, match="never fire"):
        return FSMWorldModel(fsm)


# -- the checks ------------------------------------------------------------------------------------

def tracked_pairs(fsm: FSM, episodes: list[Episode]) -> set[tuple[int, int]]:
    """(state, next state) pairs of ``FSM.track`` along real episodes."""
    pairs = set()
    for ep in episodes:
        s = fsm.track(*ep.transitions())
        pairs |= set(zip(s[:-1].tolist(), s[1:].tolist(), strict=True))
    return pairs


def waypoint_policy(env: PointMassEnv, n: int, rng: np.random.Generator):
    """The behaviour policy batched: each rollout steers to a point of a uniformly drawn mode's
    region (``envs.pointmass.WaypointPolicy``'s controller and noise; one waypoint per rollout)."""
    cells = [np.argwhere(env.grid == m) for m in range(3)]
    rows_cols = np.stack([cells[m][rng.integers(len(cells[m]))] for m in rng.integers(0, 3, n)])
    target = (rows_cols[:, ::-1] + rng.uniform(0, 1, (n, 2))) * SIZE / GRID  # (x, y)

    def policy(obs: np.ndarray) -> np.ndarray:
        act = 1.5 * (target - obs[:, :2]) - 0.8 * obs[:, 2:4] + rng.normal(0, 0.3, (len(obs), 2))
        return np.clip(act, -1.0, 1.0).astype(np.float32)

    return policy


def imagined_pairs(wm: FSMWorldModel, fitted: Fitted, seed: int = 0) -> set[tuple[int, int]]:
    """(state, next state) pairs of N_ROLLOUTS imagined rollouts of HORIZON steps from real
    transitions of the active budget, with the behaviour policy's actions."""
    rng = np.random.default_rng(seed)
    obs, act, nxt = (x.astype(np.float32) for x in stack_transitions(fitted.active))
    i = rng.integers(0, len(obs), N_ROLLOUTS)
    state, cur = wm.initial_state(obs[i], act[i], nxt[i]), nxt[i]
    policy = waypoint_policy(fitted.env, N_ROLLOUTS, rng)
    pairs = set()
    for _ in range(HORIZON):
        cur, new = wm.step(state, cur, policy(cur))
        pairs |= set(zip(state.tolist(), new.tolist(), strict=True))
        state = new
    return pairs


def true_mode_of_states(fsm: FSM, episodes: list[Episode]) -> dict[int, int]:
    """Each FSM state's majority true mode along the tracked labelled episodes."""
    votes = {s: np.zeros(3, np.int64) for s in fsm.states}
    for ep in episodes:
        for s, m in zip(fsm.track(*ep.transitions()), ep.transition_modes, strict=True):
            votes[int(s)][m] += 1
    return {s: int(np.argmax(v)) for s, v in votes.items() if v.sum()}


def land_starts_facing_water(env: PointMassEnv, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points on land 0.4-0.8 from water straight ahead along an axis, with at least 1.0 of water
    beyond the boundary: positions (n, 2) and unit directions (n, 2)."""
    axes = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    ahead = np.arange(0.0, 1.8, 0.02)  # distances along the ray
    pos = rng.uniform(0.5, SIZE - 0.5, (100 * n, 2))
    dirs = axes[rng.integers(4, size=len(pos))]
    rays = pos[:, None] + ahead[None, :, None] * dirs[:, None]
    terrain = env.mode_of(rays.reshape(-1, 2)).reshape(len(pos), len(ahead))
    hit = np.argmax(terrain == WATER, axis=1)
    before, step = np.arange(len(ahead))[None] < hit[:, None], ahead[None] <= ahead[hit][:, None] + 1.0
    ok = ((rays > 0) & (rays < SIZE)).all(axis=(1, 2)) & (ahead[hit] >= 0.4) & (ahead[hit] <= 0.8)
    ok &= np.where(before, terrain == LAND, ~step | (terrain == WATER)).all(axis=1)
    keep = np.flatnonzero(ok)[:n]
    assert len(keep) == n
    return pos[keep], dirs[keep]


def drive_into_water(wm: FSMWorldModel, fitted: Fitted, n: int = 200, k: int = 12, lag: int = 2,
                     seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """n drives from land into water at a constant action, in the real env and in the model from
    the same real first transition. Returns (n,) bool each: tracking the real drive goes from the
    land state to the water state within ``lag`` steps of the mass entering water; the imagined
    rollout does within ``lag`` steps of its predicted position entering water."""
    fsm, env = wm.fsm, fitted.env
    to_mode = true_mode_of_states(fsm, fitted.active + fitted.test)
    rng = np.random.default_rng(seed)
    pos, act = land_starts_facing_water(env, rng, n)
    act = act.astype(np.float32)
    vel = 5.0 / 4.0 * act  # land's steady velocity at this action, k a / c
    env.reset(seed=seed)
    real = np.zeros((n, k + 2, 6), np.float32)  # o_0 .. o_{k+1}
    for i in range(n):
        start = pos[i] - 0.1 * vel[i]
        env._state, env._goal = [*start, *vel[i]], tuple(rng.uniform(0.5, SIZE - 0.5, 2))
        real[i, 0] = env._obs()
        for t in range(k + 1):
            real[i, t + 1] = env.step(act[i])[0]
    steps = np.repeat(act[:, None], k + 1, axis=1)
    tracked = np.stack([fsm.track(real[i, :-1], steps[i], real[i, 1:]) for i in range(n)])[:, 1:]
    state, cur = wm.initial_state(real[:, 0], act, real[:, 1]), real[:, 1]
    imagined, at = [state.numpy()], [cur]  # the state each o_t's transition runs in, t >= 1
    for _ in range(k - 1):
        cur, state = wm.step(state, cur, act)
        imagined.append(state.numpy())
        at.append(cur)
    mode = np.vectorize(lambda s: to_mode.get(int(s), -1))

    def switches_at_boundary(states: np.ndarray, obs: np.ndarray) -> np.ndarray:
        modes, terrain = mode(states), env.mode_of(obs.reshape(-1, 6)).reshape(n, -1)
        gap = np.argmax(modes == WATER, axis=1) - np.argmax(terrain == WATER, axis=1)
        return ((modes[:, 0] == LAND) & (terrain == WATER).any(axis=1) & (modes == WATER).any(axis=1)
                & (np.abs(gap) <= lag))

    return switches_at_boundary(tracked, real[:, 1:-1]), switches_at_boundary(np.stack(imagined, 1), np.stack(at, 1))


def initial_state_agreement(wm: FSMWorldModel, episodes: list[Episode]) -> float:
    """Share of real transitions t whose ``initial_state`` is the state tracking runs t + 1 in."""
    same = []
    for ep in episodes:
        obs, act, nxt = (x.astype(np.float32) for x in ep.transitions())
        same.append(wm.initial_state(obs, act, nxt).numpy()[:-1] == wm.fsm.track(obs, act, nxt)[1:])
    return float(np.concatenate(same).mean())


# -- tests -----------------------------------------------------------------------------------------

def test_the_world_model_reads_rollout_features_and_the_modes_fsm_is_unchanged(fitted):
    method = fitted.method
    assert method.predicate_features == "transition+errors"  # the modes task's default
    assert fitted.wm.fsm is method.fsm_ and method.fsm_.features == "transition"
    modes_fsm = method.synthesise(method.synthesis_base_).fsm  # what fit (the modes task) synthesises
    assert modes_fsm.features == "transition+errors" and modes_fsm.states == method.fsm_.states
    original, method.wm_ = method.fsm_, fitted.wm
    try:  # a re-synthesis on schedule keeps the rollout features
        method._update_world_model([ep.without_labels() for ep in fitted.test], method.resynthesis_every)
        assert fitted.wm.fsm is method.fsm_ is not original and method.fsm_.features == "transition"
        assert method.resyntheses_[-1]["n_transitions"] == sum(len(ep) for ep in fitted.active + fitted.test)
    finally:  # the other tests read the first synthesis's FSM
        method.fsm_ = fitted.wm.fsm = original
        method.resyntheses_.clear()


def test_imagined_rollouts_take_every_transition_tracking_takes(fitted):
    tracked = tracked_pairs(fitted.wm.fsm, fitted.active)
    assert sum(s != t for s, t in tracked) >= 3  # the real episodes switch (quick seed 0: 4 pairs)
    imagined = imagined_pairs(fitted.wm, fitted)
    assert tracked <= imagined, sorted(tracked - imagined)


def test_a_rollout_from_land_into_water_switches_where_the_terrain_changes(fitted):
    """Where tracking the real drive switches to the water state at the boundary (the predicates
    know that stretch of it: quick seed 0, 51 of the 200 drives), the imagined rollout switches
    within two steps of its predicted crossing too (50 of the 51)."""
    real, imagined = drive_into_water(fitted.wm, fitted)
    assert real.sum() >= 20
    assert (real & imagined).sum() >= 0.8 * real.sum(), (real.sum(), (real & imagined).sum())


def test_initial_state_is_the_state_tracking_enters(fitted):
    # Measured: 0.996 on quick seed 0's active episodes; the two differ only where tracking runs a
    # transition in another state than its best primitive's.
    assert initial_state_agreement(fitted.wm, fitted.active) >= 0.95


def test_an_error_feature_fsm_fails_the_imagination_checks(fitted):
    """The bug on purpose: on ``"transition+errors"`` a rollout reads the current primitive's
    error feature as 0 and every other's as +inf, so predicates on them never fire. Quick seed 0:
    none of the 4 state changes tracking takes happens in imagination; tracking the real drives
    switches at the boundary in 194 of 200, the imagined rollouts in none."""
    wm = error_feature_model(fitted)
    tracked = tracked_pairs(wm.fsm, fitted.active)
    assert tracked - imagined_pairs(wm, fitted), "the coverage check no longer sees the missing transitions"
    real, imagined = drive_into_water(wm, fitted)
    assert real.sum() >= 20 and (real & imagined).sum() < 0.8 * real.sum()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_imagination_covers_tracking_on_more_seeds(seed):
    """Coverage and start states on quick seeds 1-4 (the land-to-water drive is not checked here:
    seed 3's predicates switch at no boundary on the real drives either, and seed 2's land -> water
    rule reads the water dynamics in o' (a speed land cannot reach), which a rollout in the land
    state never predicts: 76 of its 112 real switches are imagined)."""
    fitted = fit_control(seed)
    tracked = tracked_pairs(fitted.wm.fsm, fitted.active)
    assert tracked <= imagined_pairs(fitted.wm, fitted), sorted(tracked - imagined_pairs(fitted.wm, fitted))
    assert initial_state_agreement(fitted.wm, fitted.active) >= 0.9  # measured 0.93-0.99
