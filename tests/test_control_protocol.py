"""The control evaluator's bookkeeping: evaluation seeds, unequal evaluation spacing, and
rollout rows that stop at termination."""

from __future__ import annotations

import dataclasses

import numpy as np

import bench.control as control
from bench.harness import make_specs, run_one
from methods.model_based import model_rollout


def test_every_evaluation_uses_the_same_seeds_and_auc_weights_unequal_spacing(monkeypatch):
    spec = make_specs(["sac"], ["toy-switching"], [0], "smoke", {"sac_net_width": 16}, tasks=["control"])[0]
    spec = dataclasses.replace(spec, protocol={**spec.protocol, "eval_every": 120})  # 120, 240, then 300
    seen = []

    def fake_evaluate(act, env, seeds):
        seen.append(list(seeds))
        return np.full(len(seeds), float(len(seen)))  # evaluation i returns i

    monkeypatch.setattr(control, "evaluate_policy", fake_evaluate)
    record = run_one(spec)
    assert record.status == "ok", record.error
    assert record.curves["steps"] == [120, 240, 300]
    assert all(s == record.info["eval_seeds"] for s in seen) and len(seen) == 3
    # Each evaluation stands for the steps since the previous one: (120 * 1 + 120 * 2 + 60 * 3) / 300.
    assert np.isclose(record.metrics["auc_eval_return"], (120 * 1 + 120 * 2 + 60 * 3) / 300)
    assert record.metrics["final_eval_return"] == 3.0


class _Counter:
    """A world model that adds 1 to obs[0] each step."""

    def initial_state(self, obs, action, next_obs):
        return None

    def step(self, state, obs, action, rng=None):
        nxt = obs.copy()
        nxt[:, 0] += 1.0
        return nxt, None


def test_a_rollout_row_stops_after_it_terminates():
    # Row i starts at obs[0] = i and terminates on reaching 3: rows 0..3 take 3, 2, 1, 1 steps.
    start = np.zeros((4, 2), np.float32)
    start[:, 0] = [0, 1, 2, 3]
    out = model_rollout(_Counter(), lambda o: np.zeros((len(o), 1), np.float32),
                        lambda o, a, n: np.zeros(len(o), np.float32), lambda o, a, n: n[:, 0] >= 3,
                        start - 1, np.zeros((4, 1), np.float32), start, horizon=10, rng=np.random.default_rng(0))
    assert len(out["obs"]) == 3 + 2 + 1 + 1
    assert out["terminations"].sum() == 4  # each row's last transition, and nothing after it
    assert (out["obs"][:, 0] < 3).sum() == 6 and (out["next_obs"][:, 0] <= 4).all()
