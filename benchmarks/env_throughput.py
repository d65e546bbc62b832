"""Steps per second of every registered env (or those named), raw and through gymnasium.make.

    python benchmarks/env_throughput.py [ENV_ID ...] [--steps N]

Runs each env on one core with uniform random actions, resetting on episode end. "raw" is the
unwrapped env; "made" includes gymnasium's TimeLimit/OrderEnforcing wrappers. A benchmark, not a
test: the figures depend on the machine and its load.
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


def steps_per_second(env, n_steps: int) -> float:
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    start = time.perf_counter()
    for i in range(n_steps):
        _, _, terminated, truncated, _ = env.step(actions[i % 1000])
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    from bench.rollout import make_env
    from envs import ENVS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("envs", nargs="*", default=ENVS.ids())
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    print(f"{'env':<20} {'raw steps/s':>12} {'made steps/s':>13}")
    for env_id in args.envs:
        spec = ENVS.spec(env_id)
        made = make_env(env_id, spec.active_variant[0])
        raw = made.unwrapped
        print(f"{env_id:<20} {steps_per_second(raw, args.steps):>12,.0f} {steps_per_second(made, args.steps):>13,.0f}",
              flush=True)
        made.close()


if __name__ == "__main__":
    main()
