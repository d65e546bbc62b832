"""Control methods' cost on PointMass: learning wall time and real env steps/s per method, and
the batched model-rollout throughput of each world model.

Usage:
    .venv/bin/python benchmarks/control_perf.py                          # sac + mbrl, 2000 steps
    .venv/bin/python benchmarks/control_perf.py --steps 12000 --methods mbrl --set gradient_steps=2
    .venv/bin/python benchmarks/control_perf.py --methods --rollouts 1024 --horizon 30  # rollouts only

Everything runs on one thread. Methods learn on the held-out active layout (time limit of the
quick profile) with their resolved hyperparameters (``methods/hparams/<id>.yaml``, then
``--set``; the code defaults if the method is not registered yet); the env is wrapped to count
its steps. For the rollout figures each world model in ``WORLD_MODELS`` is fitted on behaviour-
policy episodes of the same layout, then ``--rollouts`` branched rollouts of ``--horizon`` steps
run from real transitions: "model step" times ``wm.step`` alone, "rollout" all of
``model_based.model_rollout`` (an untrained SAC actor's sampled actions, reward and termination
functions, rows stopping on termination). Throughputs are model transitions per second, the
median of ``--repeats`` runs. On a shared machine the absolute figures are noisy.

Adding a world model = one entry in ``WORLD_MODELS``: ``name -> fit(episodes, seed) -> WorldModel``;
adding a control method = one entry in ``CONTROL_METHODS``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.episode import Episode, stack_transitions  # noqa: E402
from methods.base import WorldModel  # noqa: E402

ENV_ID = "pointmass"
CONTROL_METHODS = {"sac": "methods.sac:SACAgent", "mbrl": "methods.mbrl:MBRL"}


def fit_mlp_ensemble(episodes: list[Episode], seed: int) -> WorldModel:
    """MBRL's ensemble (default shape) after 1,000 Adam steps on the episodes."""
    from methods.mbrl import MBRL, EnsembleDynamics

    p = MBRL().get_params()
    data = stack_transitions(episodes)
    wm = EnsembleDynamics(data[0].shape[1], data[1].shape[1], p["ensemble_size"], p["model_width"],
                          p["model_depth"], p["model_lr"], seed)
    wm.fit_scalers(*data)
    wm.train(*data, 1000, p["model_batch_size"])
    return wm


WORLD_MODELS: dict[str, Callable[[list[Episode], int], WorldModel]] = {"mlp-ensemble": fit_mlp_ensemble}


class StepCounter(gym.Wrapper):
    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.steps = 0

    def step(self, action):
        self.steps += 1
        return super().step(action)


def method_params(method_id: str, overrides: dict) -> dict:
    from bench.hparams import resolve
    from bench.registry import UnknownIdError

    try:
        return resolve(method_id, ENV_ID, overrides)
    except UnknownIdError:
        return dict(overrides)  # not registered yet: code defaults


def time_learning(method_id: str, steps: int, overrides: dict, seed: int) -> dict:
    from bench.registry import load_entry_point
    from bench.rollout import make_env
    from envs import ENVS

    spec = ENVS.spec(ENV_ID)
    cls = load_entry_point(CONTROL_METHODS[method_id])
    method = cls(**method_params(method_id, overrides), seed=seed)
    envs: list[StepCounter] = []

    def factory(s: int) -> gym.Env:
        envs.append(StepCounter(make_env(ENV_ID, spec.active_variant[0], spec.budget("quick").episode_steps)))
        return envs[-1]

    calls = []
    start = time.perf_counter()
    method.learn(factory, steps, None, calls.append)
    wall = time.perf_counter() - start
    assert sum(e.steps for e in envs) == steps == len(calls), "budget not matched"
    return {"wall_s": wall, "steps_per_s": steps / wall, "run_info": method.run_info()}


def time_rollouts(name: str, fit: Callable, n_rollouts: int, horizon: int, repeats: int, seed: int) -> dict:
    from stable_baselines3 import SAC

    from bench.rollout import make_env, rollout
    from envs import ENVS
    from methods.model_based import model_rollout
    from methods.sac import SACAgent, sac_kwargs

    spec = ENVS.spec(ENV_ID)
    variant, t_max = spec.active_variant[0], spec.budget("quick").episode_steps
    episodes = rollout(ENV_ID, variant, 10, t_max, seed)
    t0 = time.perf_counter()
    wm = fit(episodes, seed)
    fit_s = time.perf_counter() - t0
    env = make_env(ENV_ID, variant, t_max)
    sac = SAC("MlpPolicy", env, **sac_kwargs(SACAgent(seed=seed), 1000))

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            a = sac.actor(torch.as_tensor(obs), deterministic=False).numpy()
        return sac.policy.unscale_action(a)

    obs, act, nxt = (x.astype(np.float32) for x in stack_transitions(episodes))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(obs), n_rollouts)
    o, a, n = obs[idx], act[idx], nxt[idx]
    base = env.unwrapped

    def model_steps() -> int:
        state, cur = wm.initial_state(o, a, n), n
        for _ in range(horizon):
            cur, state = wm.step(state, cur, policy_actions, rng)
        return n_rollouts * horizon

    def full() -> int:
        out = model_rollout(wm, policy, base.reward_fn, base.termination_fn, o, a, n, horizon, rng)
        return len(out["obs"])

    policy_actions = policy(n)
    result = {"fit_s": fit_s}
    for key, fn in (("model_step", model_steps), ("rollout", full)):
        rates = []
        for _ in range(repeats):
            t = time.perf_counter()
            count = fn()
            rates.append(count / (time.perf_counter() - t))
        result[f"{key}_transitions_per_s"] = statistics.median(rates)
        result[f"{key}_transitions"] = count
    return result


def main() -> None:
    from bench.hparams import parse_overrides

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="real env steps per method")
    parser.add_argument("--methods", nargs="*", default=list(CONTROL_METHODS), choices=list(CONTROL_METHODS))
    parser.add_argument("--world-models", nargs="*", default=list(WORLD_MODELS), choices=list(WORLD_MODELS))
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="hyperparameter overrides (applied to every method that has the key)")
    parser.add_argument("--rollouts", type=int, default=1024)
    parser.add_argument("--horizon", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    torch.set_num_threads(1)
    import envs  # noqa: F401  (gymnasium ids)
    from bench.hparams import signature_defaults
    from bench.registry import load_entry_point

    overrides = parse_overrides(args.set)
    for m in args.methods:
        known = signature_defaults(load_entry_point(CONTROL_METHODS[m]))
        r = time_learning(m, args.steps, {k: v for k, v in overrides.items() if k in known}, args.seed)
        info = r["run_info"]
        parts = [f"{label} {info[k]:.1f} s" for k, label in
                 (("model_train_time_s", "model training"), ("rollout_time_s", "rollouts")) if k in info]
        print(f"{m:6s} {args.steps} real steps: {r['wall_s']:.1f} s wall, {r['steps_per_s']:.1f} steps/s; "
              f"{info['sac_updates']} SAC updates (gradient_steps={info['gradient_steps']})"
              + (f"; {', '.join(parts)}, {info['model_updates']} model updates" if parts else ""))
    for name in args.world_models:
        r = time_rollouts(name, WORLD_MODELS[name], args.rollouts, args.horizon, args.repeats, args.seed)
        print(f"{name}: {args.rollouts} rollouts x {args.horizon}: model step "
              f"{r['model_step_transitions_per_s']:,.0f} transitions/s; full rollout "
              f"{r['rollout_transitions_per_s']:,.0f} transitions/s ({r['rollout_transitions']} transitions); "
              f"fit {r['fit_s']:.1f} s")


if __name__ == "__main__":
    main()
