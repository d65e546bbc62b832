"""Steps per second of every registered env (or those named), raw and through gymnasium.make.

    python benchmarks/env_throughput.py [ENV_ID ...] [--steps N] [--smoke] [--record [--history DIR]]

Runs each env on one core with uniform random actions, resetting on episode end. "raw" is the
unwrapped env; "made" includes gymnasium's TimeLimit/OrderEnforcing wrappers. A parallel
(PettingZoo) env has no wrappers: both columns step the env itself, each step moving every agent. A benchmark, not a
test: the figures depend on the machine and its load. ``--smoke``: 200 steps per env (seconds in
all, for the tests). ``--record``: append the figures (``<env>_raw`` / ``<env>_made`` steps/s) to
the perf history (``bench.perf``; ``bench perf`` prints it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

SMOKE_STEPS = 200


def steps_per_second(env, n_steps: int) -> float:
    if callable(env.action_space):  # a PettingZoo ParallelEnv: action_space(agent)
        return parallel_steps_per_second(env, n_steps)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    start = time.perf_counter()
    for i in range(n_steps):
        _, _, terminated, truncated, _ = env.step(actions[i % 1000])
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def parallel_steps_per_second(env, n_steps: int) -> float:
    """Env steps (each moves every agent still in) per second of a parallel env."""
    env.reset(seed=0)
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    for i, space in enumerate(spaces.values()):
        space.seed(i)
    actions = [{a: space.sample() for a, space in spaces.items()} for _ in range(1000)]
    start = time.perf_counter()
    for i in range(n_steps):
        env.step({a: actions[i % 1000][a] for a in env.agents})
        if not env.agents:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    from bench import perf
    from bench.rollout import make_env
    from envs import ENVS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("envs", nargs="*", default=ENVS.ids())
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--smoke", action="store_true", help=f"{SMOKE_STEPS} steps per env, for the tests")
    perf.add_arguments(parser)
    args = parser.parse_args()
    if args.smoke:
        args.steps = SMOKE_STEPS
    figures = {}
    print(f"{'env':<20} {'raw steps/s':>12} {'made steps/s':>13}")
    for env_id in args.envs:
        spec = ENVS.spec(env_id)
        made = make_env(env_id, spec.active_variant[0])
        raw = made.unwrapped
        figures[f"{env_id}_raw"] = steps_per_second(raw, args.steps)
        figures[f"{env_id}_made"] = steps_per_second(made, args.steps)
        print(f"{env_id:<20} {figures[f'{env_id}_raw']:>12,.0f} {figures[f'{env_id}_made']:>13,.0f}", flush=True)
        made.close()
    if args.record:
        print(f"recorded in {perf.append('env_throughput', figures, args, args.history)}")


if __name__ == "__main__":
    main()
