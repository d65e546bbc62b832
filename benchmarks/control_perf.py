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
import os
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
OBS_DIM, ACT_DIM = 6, 2  # PointMass's
PROFILE = "quick"
# --smoke: the arguments it sets, the profile, hyperparameter overrides (each method takes the
# ones it has, before --set), the ensemble's Adam-step cap.
SMOKE = {"args": {"steps": 150, "rollouts": 64, "horizon": 5, "repeats": 1, "updates": 3, "widths": [16],
                  "blocks": [2], "throughput": 60, "utds": [1]}, "profile": "smoke",
         "params": {"model_train_steps": 20, "rollout_batch_size": 32, "rollout_horizon": 5,
                    "n_restarts": 1, "min_steps": 50, "max_steps": 50},
         "ensemble_steps": 50}


def fit_mlp_ensemble(dataset: ModeDataset, seed: int, smoke: bool = False) -> WorldModel:
    """MBRL's ensemble (its default hyperparameters) trained on the dataset as ``pretrain_offline``
    trains it: hold-out early stopping, at most ``pretrain_steps`` Adam steps."""
    from methods.mbrl import MBRL

    method = MBRL(seed=seed)
    data = stack_transitions(dataset.episodes)
    wm = method.make_dynamics(data[0].shape[1], data[1].shape[1])
    wm.fit_scalers(*data)
    wm.fit(*data, SMOKE["ensemble_steps"] if smoke else method.pretrain_steps)
    return wm


def fit_swmpo_fsm(dataset: ModeDataset, seed: int, smoke: bool = False) -> WorldModel:
    """SWMPO's FSM (its pointmass hyperparameters) fitted on the dataset, as its control task does."""
    from bench.hparams import run_params, signature_defaults
    from methods.swmpo import SWMPO

    known = signature_defaults(SWMPO)
    overrides = {k: v for k, v in SMOKE["params"].items() if k in known} if smoke else None
    model = SWMPO(**run_params("swmpo", ENV_ID, overrides, task="control"), seed=seed)
    return model._init_world_model(dataset, None)  # fits, then the control task's FSM (rollout features)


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


# -- SAC update time and stacked throughput ----------------------------------------------------

MATMUL_OPS = ("aten::bmm", "aten::baddbmm", "aten::addmm", "aten::mm")


def _batch_tensors(k: int, batch: int, obs_dim: int, act_dim: int, seed: int = 0) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(k, batch, obs_dim, generator=g), torch.rand(k, batch, act_dim, generator=g) * 2 - 1,
            torch.randn(k, batch, generator=g), torch.randn(k, batch, obs_dim, generator=g), torch.zeros(k, batch)]


def time_stacked_update(width: int, k: int, n: int, batch: int = 256) -> dict[str, float]:
    """ms per ``StackedSAC.update`` of K seeds (median of 3 runs of ``n``) and the matmul floor: the
    time its matrix products alone take inside one update (profiled), a bound no implementation of
    the same networks on this BLAS goes below."""
    from torch.profiler import ProfilerActivity, profile

    from methods.stacked_sac import StackedSAC

    sac = StackedSAC(list(range(k)), OBS_DIM, ACT_DIM, width)
    data = _batch_tensors(k, batch, OBS_DIM, ACT_DIM)
    for _ in range(5):
        sac.update(*data)
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(n):
            sac.update(*data)
        runs.append((time.perf_counter() - t) / n)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(n):
            sac.update(*data)
    matmul = sum(e.self_cpu_time_total for e in prof.key_averages() if e.key in MATMUL_OPS) / n / 1e3
    return {"update_ms": statistics.median(runs) * 1e3, "matmul_floor_ms": matmul}


def time_sb3_update(width: int, n: int, batch: int = 256, seed: int = 0) -> float:
    """ms per SB3 SAC update (``SAC.train``) of the same networks on a filled replay buffer."""
    from bench.rollout import make_env
    from methods.sac import make_sac

    env = make_env(ENV_ID, "active-1000", 200)
    model = make_sac(env, learning_starts=batch, batch_size=batch, gradient_steps=1, train_freq=1,
                     policy_kwargs={"net_arch": [width, width]}, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=batch + 10)  # fills the buffer past one batch
    model.train(gradient_steps=5, batch_size=batch)
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        model.train(gradient_steps=n, batch_size=batch)
        runs.append((time.perf_counter() - t) / n)
    return statistics.median(runs) * 1e3


def time_block(method_id: str, k: int, steps: int, overrides: dict, profile: str = PROFILE) -> float:
    """Aggregate real steps/s of K seeds of ``method_id`` trained together (``sac_trainer=stacked``)
    for ``steps`` real steps each, learning from step ``steps // 10`` (steady state dominates)."""
    from bench.control import StepCounter
    from bench.hparams import method_class, run_params, signature_defaults
    from bench.rollout import make_env

    cls = method_class(method_id)
    known = signature_defaults(cls)
    params = run_params(method_id, ENV_ID, {k: v for k, v in overrides.items() if k in known}, task="control")
    params.update(sac_trainer="stacked", sac_learning_starts=steps // 10)
    agents = [cls(**params, seed=s) for s in range(k)]
    p, dataset = protocol_data(0, profile)
    tallies = [{"steps": 0, "budget": steps, "episode_steps": [], "episode_returns": []} for _ in range(k)]
    factories = [(lambda s, t=t: StepCounter(make_env(ENV_ID, p["active_variant"], p["episode_steps"]), t, s))
                 for t in tallies]
    start = time.perf_counter()
    errors = cls.learn_block(agents, factories, steps, [dataset] * k, [lambda n: None] * k)
    wall = time.perf_counter() - start
    assert all(e is None for e in errors) and all(t["steps"] == steps for t in tallies), errors
    return k * steps / wall


SB3_PROCESS = """
import sys, time
sys.path.insert(0, {root!r})
from bench.rollout import make_env
from bench.threads import single_threaded
from methods.sac import SACAgent
agent = SACAgent(sac_net_width={width}, gradient_steps={utd}, sac_learning_starts={starts}, seed={seed})
with single_threaded():
    start = time.perf_counter()
    agent.learn(lambda s: make_env({env!r}, "active-1000", 200), {steps}, None, lambda n: None)
print(time.perf_counter() - start)
"""


def time_sb3_processes(k: int, steps: int, width: int, utd: int) -> float:
    """Aggregate real steps/s of K separate SB3 SAC processes run at once (one thread each): K x
    ``steps`` over the slowest process's learning time (its imports and start-up left out)."""
    import subprocess

    root = str(Path(__file__).resolve().parent.parent)
    code = [SB3_PROCESS.format(root=root, width=width, utd=utd, starts=steps // 10, seed=s, env=ENV_ID, steps=steps)
            for s in range(k)]
    procs = [subprocess.Popen([sys.executable, "-c", c], stdout=subprocess.PIPE, text=True) for c in code]
    learn_s = [float(p.communicate()[0].split()[-1]) for p in procs]
    assert all(p.returncode == 0 for p in procs), "an SB3 process failed"
    return k * steps / max(learn_s)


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
    parser.add_argument("--updates", type=int, default=0, metavar="N",
                        help="time N SAC updates: SB3 vs the stacked update (K = --blocks) vs its matmul floor")
    parser.add_argument("--widths", nargs="*", type=int, default=[64, 256])
    parser.add_argument("--blocks", nargs="*", type=int, default=[1, 4, 10], metavar="K")
    parser.add_argument("--throughput", type=int, default=0, metavar="STEPS",
                        help="aggregate real steps/s on one core of K stacked seeds vs K SB3 processes, "
                             "STEPS real steps each")
    parser.add_argument("--utds", nargs="*", type=int, default=[1, 10], help="SAC updates per real step")
    parser.add_argument("--smoke", action="store_true", help="tiny budget (seconds), for the tests")
    perf.add_arguments(parser)
    args = parser.parse_args()
    if args.smoke:
        vars(args).update(SMOKE["args"])

    overrides = {**(SMOKE["params"] if args.smoke else {}), **parse_overrides(args.set)}
    profile = SMOKE["profile"] if args.smoke else PROFILE
    figures: dict[str, float] = {}
    with single_threaded():
        for width in args.widths if args.updates else []:
            sb3 = time_sb3_update(width, args.updates)
            figures[f"sb3_update_ms_w{width}"] = sb3
            print(f"width {width}: SB3 SAC update {sb3:.2f} ms", flush=True)
            for k in args.blocks:
                r = time_stacked_update(width, k, args.updates)
                figures.update({f"stacked_update_ms_w{width}_k{k}": r["update_ms"],
                                f"matmul_floor_ms_w{width}_k{k}": r["matmul_floor_ms"]})
                print(f"width {width}, K={k}: stacked update {r['update_ms']:.2f} ms ({r['update_ms'] / k:.2f} ms a "
                      f"seed, {sb3 * k / r['update_ms']:.1f}x SB3); matmul floor {r['matmul_floor_ms']:.2f} ms "
                      f"(update / floor {r['update_ms'] / r['matmul_floor_ms']:.2f})", flush=True)
        if args.throughput and hasattr(os, "sched_setaffinity"):
            # Both sides on one core (the SB3 processes inherit it): throughput per core.
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        for utd in args.utds if args.throughput else []:
            for width in args.widths:
                for k in args.blocks:
                    over = {**overrides, "gradient_steps": utd, "sac_net_width": width}
                    stacked = time_block("sac", k, args.throughput, over, profile)
                    sb3 = time_sb3_processes(k, args.throughput, width, utd)
                    figures.update({f"stacked_steps_per_s_w{width}_k{k}_utd{utd}": stacked,
                                    f"sb3_processes_steps_per_s_w{width}_k{k}_utd{utd}": sb3})
                    print(f"UTD {utd}, width {width}, K={k}: stacked {stacked:.0f} real steps/s, {k} SB3 processes "
                          f"{sb3:.0f} steps/s ({stacked / sb3:.2f}x)", flush=True)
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
