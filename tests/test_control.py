"""The control task through the harness: every control method on every env (smoke), curves and
budgets, reproducibility, and the FSM world model's rollouts."""

from __future__ import annotations

import numpy as np
import pytest
import tiers
import torch

from bench import suite
from bench.control import StepCounter, open_loop_errors
from bench.harness import make_specs, run_one
from bench.hparams import run_params
from bench.rollout import make_env
from bench.specs import RunSpec
from methods.model_based import model_rollout
from methods.sac import SAC_DEFAULTS
from methods.swmpo.control import FSMWorldModel
from methods.swmpo.features import Standardiser
from methods.swmpo.fsm import FSM
from methods.swmpo.primitives import StackedMLP
from methods.swmpo.trees import constant_tree

CONTROL_METHODS = [m.id for m in suite.methods() if "control" in m.capabilities]
CONTROL_ENVS = [s.id for s in suite.envs() if s.budget("smoke").rl_steps > 0]  # rl_steps 0: no control task


FAST_PAIRS = tiers.covering(CONTROL_ENVS, CONTROL_METHODS)  # every control method once in the fast tier


@pytest.mark.parametrize("env, method", tiers.product(CONTROL_ENVS, CONTROL_METHODS, FAST_PAIRS))
def test_control_smoke_matrix(env, method, monkeypatch):
    steps = {"n": 0}
    real_step = StepCounter.step

    def counted(self, action):  # count the real env's steps independently of the harness's tally
        steps["n"] += 1
        return real_step(self, action)

    monkeypatch.setattr(StepCounter, "step", counted)
    spec = make_specs([method], [env], [0], "smoke", tasks=["control"])[0]
    record = run_one(spec)
    assert record.status == "ok", record.error
    budget, every = spec.protocol["rl_steps"], spec.protocol["eval_every"]
    assert steps["n"] == budget == record.info["real_steps"]
    curve = record.curves["steps"]
    assert curve == list(range(every, budget + 1, every)) and curve[-1] == budget
    assert len(record.curves["eval_return_mean"]) == len(curve) == len(record.curves["eval_return_std"])
    assert record.curves["train_episode_steps"] == sorted(record.curves["train_episode_steps"])
    assert all(s <= budget for s in record.curves["train_episode_steps"])
    assert record.metrics["final_eval_return"] == record.curves["eval_return_mean"][-1]
    assert np.isclose(record.metrics["auc_eval_return"], np.mean(record.curves["eval_return_mean"]))
    if method != "sac":  # world-model methods report open-loop errors at every evaluation
        for h in (1, 10, 30):
            assert len(record.curves[f"model_error_h{h}"]) == len(curve)
    assert record.task == "control" and "-control-" in record.run_id


def test_sac_same_seed_gives_the_same_curve():
    spec = make_specs(["sac"], ["pointmass"], [3], "smoke", tasks=["control"])[0]
    first, second = run_one(spec), run_one(spec)
    assert first.status == second.status == "ok", first.error
    assert first.curves["eval_return_mean"] == second.curves["eval_return_mean"]
    assert first.curves["train_episode_returns"] == second.curves["train_episode_returns"]


@pytest.mark.parametrize("trainer", ["stacked", "sb3"])
def test_a_method_over_its_budget_fails_the_run(monkeypatch, trainer):
    from methods.sac import SACAgent

    real_learn_block = SACAgent.learn_block  # what the harness calls, for one seed or a block

    def greedy(cls, methods, env_factories, budget, datasets, callbacks):
        return real_learn_block(methods, env_factories, budget + 5, datasets, callbacks)

    monkeypatch.setattr(SACAgent, "learn_block", classmethod(greedy))
    spec = make_specs(["sac"], ["toy-switching"], [0], "smoke", {"sac_trainer": trainer}, tasks=["control"])[0]
    record = run_one(spec)
    assert record.status == "failed" and "real env steps" in record.error


def test_tasks_and_run_ids():
    both = make_specs(["swmpo"], ["pointmass"], [0], "smoke")
    assert [s.task for s in both] == ["modes", "control"]
    modes, control = both
    assert "rl_steps" not in modes.protocol and {"rl_steps", "eval_every", "eval_episodes"} <= set(control.protocol)
    assert "rollout_horizon" not in modes.params and control.params["rollout_horizon"] == 30
    assert modes.run_id != control.run_id
    legacy = RunSpec.from_dict({k: v for k, v in modes.to_dict().items() if k != "task"})
    assert legacy.task == "modes" and legacy.run_id == modes.run_id  # old records keep their ids
    assert [s.task for s in make_specs(["swmpo"], ["pointmass"], [0], "smoke", tasks=["modes"])] == ["modes"]
    with pytest.raises(ValueError, match="no 'control' capability"):
        make_specs(["hmm"], ["pointmass"], [0], "smoke", tasks=["control"])


@pytest.mark.parametrize("env", suite.envs().ids())
def test_control_methods_share_the_sac_hyperparameters(env):
    """Every SAC setting is shared, except the update ratio: the model-based methods share theirs,
    and sac's ``model-utd`` preset (the fairness row: as many updates, no model) matches it."""
    resolved = {m: run_params(m, env, task="control") for m in CONTROL_METHODS}
    for key in SAC_DEFAULTS:
        if key != "gradient_steps":
            assert len({str(p[key]) for p in resolved.values()}) == 1, (env, key, resolved)
    model_based = {p["gradient_steps"] for m, p in resolved.items() if m != "sac"}
    assert len(model_based) == 1 and resolved["sac"]["gradient_steps"] == 1, (env, resolved)
    fair = run_params("sac", env, task="control", preset="model-utd")
    assert {fair["gradient_steps"]} == model_based and model_based != {1}


def _toy_fsm(threshold: float) -> FSM:
    """Two states on toy-switching: state 0 goes to 1 once next_obs[0] > threshold; 1 stays."""
    rng = np.random.default_rng(0)
    obs, act = rng.normal(size=(200, 2)), rng.uniform(-1, 1, size=(200, 1))
    std = Standardiser.fit(obs, act, obs + 0.1 * rng.normal(size=(200, 2)))
    # Features [obs[0], obs[1], act[0], next_obs[0], next_obs[1]]: split on next_obs[0] (index 3).
    tree = {"feature": [3, -1, -1], "threshold": [threshold, 0.0, 0.0], "left": [1, -1, -1],
            "right": [2, -1, -1], "next_state": [-1, 0, 1]}
    torch.manual_seed(0)
    return FSM(StackedMLP(2, 3, 2, 8, 1), std, [0, 1], {0: tree, 1: constant_tree(1)}, "transition")


def test_fsm_rollout_switches_where_the_predicate_fires_and_uses_reward_fn():
    env = make_env("toy-switching", "active-100")
    base = env.unwrapped
    fsm = _toy_fsm(threshold=0.0)
    model = FSMWorldModel(fsm)
    n = 64
    rng = np.random.default_rng(1)
    start = rng.normal(size=(n, 2)).astype(np.float32)
    act = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
    states = torch.zeros(n, dtype=torch.long)
    nxt, new_states = model.step(states, start, act)
    fired = nxt[:, 0] > 0.0
    assert fired.any() and (~fired).any()
    assert torch.equal(new_states, torch.as_tensor(fired.astype(np.int64)))
    out = model_rollout(model, lambda o: np.zeros((len(o), 1), np.float32), base.reward_fn, base.termination_fn,
                        start, act, nxt, horizon=5, rng=rng)
    assert np.allclose(out["rewards"], base.reward_fn(out["obs"], out["actions"], out["next_obs"]))
    env.close()


def test_open_loop_errors_are_zero_for_a_perfect_model_and_grow_for_a_biased_one():
    spec = make_specs(["sac"], ["toy-switching"], [0], "smoke", tasks=["control"])[0]
    from bench import protocol

    _, test = protocol.build("toy-switching", spec.protocol)
    lookup = {ep.observations[t].tobytes() + ep.actions[t].tobytes(): ep.observations[t + 1]
              for ep in test for t in range(len(ep))}

    class Replay:  # returns the recorded next observation: a perfect model of these episodes
        def initial_state(self, obs, action, next_obs):
            return None

        def step(self, state, obs, action, rng=None):
            return np.stack([lookup[o.tobytes() + a.tobytes()] for o, a in zip(obs, action)]), None

    assert set(open_loop_errors(Replay(), test)) == {1, 10, 30}
    assert all(v == 0.0 for v in open_loop_errors(Replay(), test).values())
    errors = open_loop_errors(_Drift(), test)
    assert errors[1] < errors[10] < errors[30]


class _Drift:
    """Predicts 'no change' plus a constant drift: its error grows with the horizon."""

    def initial_state(self, obs, action, next_obs):
        return None

    def step(self, state, obs, action, rng=None):
        return np.asarray(obs) + 0.05, None


def test_a_sac_run_writes_nothing_to_the_temp_directory(tmp_path, monkeypatch):
    """SB3's default logger made an empty ``SB3-<date>`` folder in the temp directory per run."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("TORCHINDUCTOR_CACHE_DIR", raising=False)  # torch's cache goes beside the datasets
    record = run_one(make_specs(["sac"], ["toy-switching"], [1], "smoke", tasks=["control"])[0])
    assert record.status == "ok", record.error
    assert not list(tmp_path.iterdir())
