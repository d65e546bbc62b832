"""Seeds trained together (methods.stacked_sac, methods.sac_block, harness.blocks)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from bench.harness import blocks, make_specs, run_block
from bench.threads import single_threaded
from methods.sac import SACAgent
from methods.sac_block import train_block
from methods.stacked_sac import StackedSAC

SMALL = {"sac_net_width": 32}  # the code path of the default width, at a test's cost


def _batch(k: int, b: int = 64, seed: int = 0) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(k, b, 6, generator=g), torch.rand(k, b, 2, generator=g) * 2 - 1,
            torch.randn(k, b, generator=g), torch.randn(k, b, 6, generator=g), torch.zeros(k, b)]


@pytest.mark.parametrize("width", [32, 64])
def test_a_seeds_weights_do_not_depend_on_its_block(width):
    # On one thread, as the trainer runs (a multi-threaded matmul splits its sums by shape).
    alone, block = StackedSAC([7], 6, 2, width), StackedSAC([3, 7, 11, 5], 6, 2, width)
    data = _batch(4)
    with single_threaded():
        for _ in range(5):
            alone.update(*[x[1:2] for x in data])
            block.update(*data)
    for a, b in zip(alone.actor.parameters(), block.actor.parameters(), strict=True):
        assert torch.equal(a[0], b[1])
    for a, b in zip(alone.critic.parameters(), block.critic.parameters(), strict=True):
        assert torch.equal(a[0:2], b[2:4])
    assert torch.equal(alone.log_alpha[0], block.log_alpha[1])


def test_the_update_learns_a_one_step_bandit():
    # Reward -|a - 0.5|, episodes of one step: every seed's deterministic action moves to 0.5.
    sac = StackedSAC([0, 1], 1, 1, 32, lr=3e-3, ent_coef="0.01")
    g = torch.Generator().manual_seed(0)
    for _ in range(300):
        obs = torch.zeros(2, 128, 1)
        act = torch.rand(2, 128, 1, generator=g) * 2 - 1
        sac.update(obs, act, -(act[..., 0] - 0.5).abs(), obs, torch.ones(2, 128))
    assert np.allclose([sac.act(k, np.zeros(1, np.float32))[0] for k in range(2)], 0.5, atol=0.15)


def test_a_block_gives_each_seed_the_record_it_gets_alone():
    specs = make_specs(["sac"], ["pointmass"], [1, 3], "smoke", SMALL, tasks=["control"])
    together = run_block(specs)
    alone = run_block([specs[1]])[0]
    assert [r.seed for r in together] == [1, 3] and all(r.status == "ok" for r in together)
    for r in together:
        assert r.info["real_steps"] == r.protocol["rl_steps"] and r.curves["steps"][-1] == r.protocol["rl_steps"]
        assert r.info["block_seeds"] == [1, 3]
    assert alone.curves["eval_return_mean"] == together[1].curves["eval_return_mean"]
    assert together[0].curves["eval_return_mean"] != together[1].curves["eval_return_mean"]
    budget, starts = specs[0].protocol["rl_steps"], together[0].info["learning_starts"]
    assert together[0].info["sac_updates"] == budget - starts  # gradient_steps 1


class _NaNReward(gym.Wrapper):
    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, float("nan"), terminated, truncated, info


def test_a_diverging_seed_fails_alone():
    from bench.rollout import make_env

    budget = 120
    agents = [SACAgent(sac_net_width=16, sac_learning_starts=20, sac_batch_size=32, seed=s) for s in (0, 1, 2)]
    steps = {s: 0 for s in (0, 1, 2)}

    def factory(bad: bool):
        def make(seed: int) -> gym.Env:
            env = make_env("pointmass", "active-1000", 50)
            return _NaNReward(env) if bad else env
        return make

    def counter(seed: int):
        def callback(n: int) -> None:
            steps[seed] = n
        return callback

    errors = train_block(agents, [factory(False), factory(True), factory(False)], budget, [None] * 3,
                         [counter(s) for s in (0, 1, 2)])
    assert errors[0] is None and errors[2] is None
    assert isinstance(errors[1], FloatingPointError) and "seed 1" in str(errors[1])
    assert steps[0] == steps[2] == budget and steps[1] < budget
    assert np.isfinite(agents[0].act(np.zeros(6, np.float32))).all()


def test_blocks_group_seeds_of_one_stacked_configuration():
    sac = make_specs(["sac"], ["pointmass"], list(range(5)), "smoke", tasks=["control"])
    sb3 = make_specs(["sac"], ["pointmass"], [0, 1], "smoke", {"sac_trainer": "sb3"}, tasks=["control"])
    modes = make_specs(["swmpo"], ["pointmass"], [0, 1], "smoke", tasks=["modes"])
    jobs = blocks(sac + sb3 + modes, workers=2)
    assert sorted(len(j) for j in jobs) == [1, 1, 1, 1, 2, 3]
    assert [s.seed for j in jobs if len(j) == 3 for s in j] == [0, 1, 2]
    assert [len(j) for j in blocks(sac, workers=1, size=2)] == [2, 2, 1]
    assert all(len(j) == 1 for j in blocks(sb3 + modes, workers=1))
