"""Control methods' cost on PointMass: learning wall time and real env steps/s per method, and
the batched model-rollout throughput of each world model.

Usage:
    .venv/bin/python benchmarks/control_perf.py                          # sac + mbrl, 2000 steps
    .venv/bin/python benchmarks/control_perf.py --steps 12000 --methods mbrl --set gradient_steps=2
    .venv/bin/python benchmarks/control_perf.py --methods --rollouts 1024 --horizon 30  # rollouts only
    .venv/bin/python benchmarks/control_perf.py --smoke      # seconds: a test's end-to-end run
    .venv/bin/python benchmarks/control_perf.py --record     # + records/perf/control_perf.jsonl

Everything runs on one thread. Each method is built with its resolved ``control``
hyperparameters (``methods/hparams/<id>.yaml``, then ``--set``, which applies to the methods that
have the key) and learns as the harness runs it: on the active layout through the harness's
step counter, with the quick profile's unlabelled dataset and time limit, but with
``--steps`` real steps and no evaluations. For the rollout figures each world model in
``WORLD_MODELS`` is fitted on that dataset, then ``--rollouts`` branched rollouts of
``--horizon`` steps run from real transitions of it: "model step" times ``wm.step`` alone,
"rollout" all of ``model_based.model_rollout`` (an untrained SAC actor's sampled actions, the
reward and termination functions, rows stopping on termination). Throughputs are model
transitions per second, the median of ``--repeats`` runs. On a shared machine the absolute
figures are noisy.

Adding a world model = one entry in ``WORLD_MODELS``: ``name -> fit(dataset, seed, smoke) ->
WorldModel`` (``smoke``: a tiny training budget). Every registered method with the ``control``
capability can be timed (``--methods``).

``--smoke`` runs every part on a tiny budget (``SMOKE``: the smoke profile's dataset, 150 real
steps, small model updates and rollouts; seconds). ``--record`` appends the figures (per method
``<id>_steps_per_s``, per world model ``<name>_model_step_tps`` / ``_rollout_tps`` / ``_fit_s``)
to the perf history (``bench.perf``; ``bench perf`` prints it).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.episode import ModeDataset, stack_transitions  # noqa: E402
from methods.base import WorldModel  # noqa: E402

ENV_ID = "pointmass"
PROFILE = "quick"
# --smoke: the arguments it sets, the profile, hyperparameter overrides (each method takes the
# ones it has, before --set), the ensemble's Adam steps.
SMOKE = {"args": {"steps": 150, "rollouts": 64, "horizon": 5, "repeats": 1}, "profile": "smoke",
         "params": {"model_train_steps": 20, "rollout_batch_size": 32, "rollout_horizon": 5,
                    "n_restarts": 1, "min_steps": 50, "max_steps": 50},
         "ensemble_steps": 50}


def fit_mlp_ensemble(dataset: ModeDataset, seed: int, smoke: bool = False) -> WorldModel:
    """MBRL's ensemble (default shape) after 1,000 Adam steps on the dataset."""
    from methods.mbrl import MBRL, EnsembleDynamics

    p = MBRL().get_params()
    data = stack_transitions(dataset.episodes)
    wm = EnsembleDynamics(data[0].shape[1], data[1].shape[1], p["ensemble_size"], p["model_width"],
                          p["model_depth"], p["model_lr"], seed)
    wm.fit_scalers(*data)
    wm.train(*data, SMOKE["ensemble_steps"] if smoke else 1000, p["model_batch_size"])
    return wm


def fit_swmpo_fsm(dataset: ModeDataset, seed: int, smoke: bool = False) -> WorldModel:
    """SWMPO's FSM (its pointmass hyperparameters) fitted on the dataset, as its control task does."""
    from bench.hparams import run_params, signature_defaults
    from methods.swmpo import SWMPO
    from methods.swmpo.control import FSMWorldModel

    known = signature_defaults(SWMPO)
    overrides = {k: v for k, v in SMOKE["params"].items() if k in known} if smoke else None
    model = SWMPO(**run_params("swmpo", ENV_ID, overrides, task="modes"), seed=seed).fit(dataset)
    return FSMWorldModel(model.fsm_)


WORLD_MODELS: dict[str, Callable[[ModeDataset, int], WorldModel]] = {"mlp-ensemble": fit_mlp_ensemble,
                                                                      "swmpo-fsm": fit_swmpo_fsm}


def protocol_data(seed: int, profile: str = PROFILE) -> tuple[dict, ModeDataset]:
    from bench import protocol

    params = protocol.protocol_params(ENV_ID, profile, seed, "control")
    return params, protocol.build(ENV_ID, params)[0]


def time_learning(method_id: str, steps: int, overrides: dict, seed: int, profile: str = PROFILE) -> dict:
    from bench.control import StepCounter
    from bench.hparams import method_class, run_params, signature_defaults
    from bench.rollout import make_env

    cls = method_class(method_id)
    known = signature_defaults(cls)
    params = run_params(method_id, ENV_ID, {k: v for k, v in overrides.items() if k in known}, task="control")
    method = cls(**params, seed=seed)
    p, dataset = protocol_data(seed, profile)
    tally = {"steps": 0, "budget": steps, "episode_steps": [], "episode_returns": []}
    calls = []
    start = time.perf_counter()
    method.learn(lambda s: StepCounter(make_env(ENV_ID, p["active_variant"], p["episode_steps"]), tally, s),
                 steps, dataset, calls.append)
    wall = time.perf_counter() - start
    assert tally["steps"] == steps == len(calls), "budget not matched"
    return {"wall_s": wall, "steps_per_s": steps / wall, "run_info": method.run_info()}


def time_rollouts(fit: Callable, n_rollouts: int, horizon: int, repeats: int, seed: int,
                  smoke: bool = False) -> dict:
    from stable_baselines3 import SAC

    from bench.rollout import make_env
    from methods.model_based import model_rollout
    from methods.sac import SACAgent, sac_kwargs

    p, dataset = protocol_data(seed, SMOKE["profile"] if smoke else PROFILE)
    t0 = time.perf_counter()
    wm = fit(dataset, seed, smoke)
    fit_s = time.perf_counter() - t0
    env = make_env(ENV_ID, p["active_variant"], p["episode_steps"])
    sac = SAC("MlpPolicy", env, **sac_kwargs(SACAgent(seed=seed), 1000))

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            a = sac.actor(torch.as_tensor(obs), deterministic=False).numpy()
        return sac.policy.unscale_action(a)

    obs, act, nxt = (x.astype(np.float32) for x in stack_transitions(dataset.active or dataset.offline))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(obs), n_rollouts)
    o, a, n = obs[idx], act[idx], nxt[idx]
    actions = policy(n)  # the model step's cost does not depend on the actions' values
    base = env.unwrapped

    def model_steps() -> int:
        state, cur = wm.initial_state(o, a, n), n
        for _ in range(horizon):
            cur, state = wm.step(state, cur, actions, rng)
        return n_rollouts * horizon

    def full() -> int:
        return len(model_rollout(wm, policy, base.reward_fn, base.termination_fn, o, a, n, horizon, rng)["obs"])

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
    from bench import perf, suite
    from bench.hparams import parse_overrides
    from bench.threads import single_threaded

    control = [m.id for m in suite.methods() if "control" in m.capabilities]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="real env steps per method")
    parser.add_argument("--methods", nargs="*", default=["sac", "mbrl"], choices=control)
    parser.add_argument("--world-models", nargs="*", default=list(WORLD_MODELS), choices=list(WORLD_MODELS))
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="hyperparameter overrides")
    parser.add_argument("--rollouts", type=int, default=1024)
    parser.add_argument("--horizon", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="tiny budget (seconds), for the tests")
    perf.add_arguments(parser)
    args = parser.parse_args()
    if args.smoke:
        vars(args).update(SMOKE["args"])

    overrides = {**(SMOKE["params"] if args.smoke else {}), **parse_overrides(args.set)}
    profile = SMOKE["profile"] if args.smoke else PROFILE
    figures: dict[str, float] = {}
    with single_threaded():
        for m in args.methods:
            r = time_learning(m, args.steps, overrides, args.seed, profile)
            figures[f"{m}_steps_per_s"] = r["steps_per_s"]
            info = r["run_info"]
            parts = [f"{label} {info[k]:.1f} s" for k, label in
                     (("model_train_time_s", "model training"), ("rollout_time_s", "rollouts")) if k in info]
            print(f"{m:6s} {args.steps} real steps: {r['wall_s']:.1f} s wall, {r['steps_per_s']:.1f} steps/s; "
                  f"{info['sac_updates']} SAC updates (gradient_steps={info['gradient_steps']})"
                  + (f"; {', '.join(parts)}, {info['model_updates']} model updates" if parts else ""), flush=True)
        for name in args.world_models:
            r = time_rollouts(WORLD_MODELS[name], args.rollouts, args.horizon, args.repeats, args.seed, args.smoke)
            figures.update({f"{name}_model_step_tps": r["model_step_transitions_per_s"],
                            f"{name}_rollout_tps": r["rollout_transitions_per_s"], f"{name}_fit_s": r["fit_s"]})
            print(f"{name}: {args.rollouts} rollouts x {args.horizon}: model step "
                  f"{r['model_step_transitions_per_s']:,.0f} transitions/s; full rollout "
                  f"{r['rollout_transitions_per_s']:,.0f} transitions/s ({r['rollout_transitions']} transitions); "
                  f"fit {r['fit_s']:.1f} s", flush=True)
    if args.record:
        print(f"recorded in {perf.append('control_perf', figures, args, args.history)}")


if __name__ == "__main__":
    main()
