"""SWMPO performance: full fit on ~100k offline transitions (per-stage times) and the cost of one
batched FSM step against one step of a monolithic MLP world model of the same width and depth.

Usage:
    .venv/bin/python benchmarks/swmpo_perf.py                      # pointmass, 100k transitions
    .venv/bin/python benchmarks/swmpo_perf.py --transitions 20000 --batch 1024 --json out.json
    .venv/bin/python benchmarks/swmpo_perf.py --transitions 20000 --record  # + records/perf/swmpo_perf.jsonl
    .venv/bin/python benchmarks/swmpo_perf.py --smoke                        # seconds: a test's end-to-end run

Everything runs on one thread (``torch.set_num_threads(1)``). The fit uses the hyperparameters
resolved from ``methods/hparams/swmpo.yaml`` for the env. The step comparison times, per call
and batched over ``--batch`` parallel rollouts, ``FSM.step`` (standardise, per-state primitive,
de-standardise, predicate trees) against the same standardisation around one ``nn.Sequential``
MLP with the primitives' width and depth; each figure is the median of ``--repeats`` timings of
``--steps`` consecutive calls. On a shared machine the absolute times are noisy; the ratio,
measured back to back, less so.

``--smoke`` runs every part on a tiny budget (``SMOKE``: 1,500 transitions, the smoke profile's
active and test episodes, one restart of 50-step trainings, small step timings). ``--record``
appends the headline figures (``headline``) to the perf history (``bench.perf``; ``bench perf``
prints it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

# --smoke: the arguments it sets, the profile of the active and test episodes, SWMPO overrides.
SMOKE = {"args": {"transitions": 1500, "batch": 64, "steps": 20, "repeats": 2, "widths": ""},
         "profile": "smoke", "params": {"n_restarts": 1, "min_steps": 50, "max_steps": 50}}


def collect(env_id: str, n_transitions: int, seed: int, profile: str = "quick"):
    """Offline episodes (round robin over the offline variants) until ``n_transitions``, plus
    the active budget and test episodes of ``profile``."""
    from bench.rollout import rollout
    from envs import ENVS

    spec = ENVS.spec(env_id)
    budget = spec.budget(profile)
    offline, total, i = [], 0, 0
    variants = list(spec.offline_variants)
    chunk = 20
    while total < n_transitions:
        eps = rollout(env_id, variants[i % len(variants)], chunk, budget.episode_steps, seed + 1000 * i)
        for ep in eps:
            if total >= n_transitions:
                break
            offline.append(ep)
            total += len(ep)
        i += 1
    active_variant = spec.active_variant[0]
    active = rollout(env_id, active_variant, budget.active_episodes, budget.episode_steps, seed + 500_000)
    test = rollout(env_id, active_variant, budget.test_episodes, budget.episode_steps, seed + 700_000)
    return spec, offline, active, test


def time_calls(fn, steps: int, repeats: int) -> float:
    """Median seconds per call over ``repeats`` runs of ``steps`` calls (after one warm-up run)."""
    for _ in range(min(steps, 20)):
        fn()
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        runs.append((time.perf_counter() - t0) / steps)
    return statistics.median(runs)


def step_benchmark(fsm, batch: int, steps: int, repeats: int, seed: int = 0,
                   width: int | None = None) -> dict[str, float]:
    """Seconds per batched step: FSM (both predicate feature sets) vs a monolithic MLP.

    ``width`` other than the fitted primitives' swaps in untrained primitives of that width
    (same trees and states): the step's cost does not depend on the weights' values.
    """
    from methods.swmpo.fsm import FSM
    from methods.swmpo.primitives import StackedMLP

    net = fsm.primitives
    if width is not None and width != net.width:
        torch.manual_seed(seed)
        net = StackedMLP(net.n_modes, net.n_in, net.n_out, width, net.depth).eval()
        fsm = FSM(net, fsm.standardiser, fsm.states, fsm.trees, fsm.features)
    mono = nn.Sequential(*[layer for i in range(net.depth)
                           for layer in (nn.Linear(net.n_in if i == 0 else net.width, net.width), nn.ReLU())],
                         nn.Linear(net.width, net.n_out)).eval()
    g = torch.Generator().manual_seed(seed)
    mu, sd = (torch.as_tensor(v, dtype=torch.float32) for v in (fsm.standardiser.obs.mean, fsm.standardiser.obs.std))
    obs = mu + sd * torch.randn(batch, fsm.obs_dim, generator=g)
    act = torch.rand(batch, fsm.act_dim, generator=g) * 2 - 1
    states = torch.as_tensor(fsm.states)[torch.randint(len(fsm.states), (batch,), generator=g)]

    @torch.no_grad()
    def mono_step():
        return obs + mono(fsm.inputs(obs, act)) * fsm.model.sd_d + fsm.model.mu_d

    candidates = {"monolithic_mlp": mono_step, f"fsm_{fsm.features}": lambda: fsm.step(states, obs, act)}
    if fsm.features != "transition":
        other = _observation_only_copy(fsm, FSM, seed)
        candidates["fsm_transition"] = lambda: other.step(states, obs, act)
    times: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(2):  # interleaved rounds, so that machine load affects all alike
        for name, fn in candidates.items():
            times[name].append(time_calls(fn, steps, repeats))
    out: dict[str, float] = {"batch": batch, "n_states": len(fsm.states), "width": net.width,
                             "depth": net.depth}
    out.update({f"{name}_s": min(v) for name, v in times.items()})
    for name in candidates:
        if name.startswith("fsm_"):
            out[f"{name}_ratio"] = out[f"{name}_s"] / out["monolithic_mlp_s"]
    return out


def _observation_only_copy(fsm, fsm_cls, seed: int):
    """An FSM with the same primitives and trees of the same depth on ``"transition"`` columns."""
    from sklearn.tree import DecisionTreeClassifier

    from methods.swmpo.trees import tree_to_dict

    rng = np.random.default_rng(seed)
    n_feats = 2 * fsm.obs_dim + fsm.act_dim
    trees = {}
    for s in fsm.states:
        depth = max(_tree_depth(fsm.trees[s]), 1)
        x = rng.normal(size=(2000, n_feats)).astype(np.float32)
        y = np.asarray(fsm.states)[rng.integers(len(fsm.states), size=2000)]
        tree = DecisionTreeClassifier(max_depth=depth, random_state=0).fit(x, y)
        trees[s] = tree_to_dict(tree, tree.classes_)
    return fsm_cls(fsm.primitives, fsm.standardiser, fsm.states, trees, "transition")


def _tree_depth(tree: dict) -> int:
    def depth(node: int) -> int:
        if tree["left"][node] == -1:
            return 0
        return 1 + max(depth(tree["left"][node]), depth(tree["right"][node]))

    return depth(0)


def headline(report: dict[str, Any]) -> dict[str, float]:
    """The figures the perf history keeps: stage times, Eq. 1's cost per Adam step (over its
    restarts), the budgets that set them, and the step comparison (ms per batched step)."""
    stages, steps, step = report["fit_stage_s"], report["train_steps"], report["step"]
    eq1_calls = steps["eq1"] * report["n_restarts"]
    fsm = next(k for k in step if k.startswith("fsm_") and k.endswith("_s"))
    return {
        "fit_s": report["fit_s"],
        "eq1_s": stages["mode_inference"],
        "primitives_s": stages["primitives"],
        "eq1_steps": steps["eq1"],
        "eq1_ms_per_step": 1e3 * stages["mode_inference"] / eq1_calls if eq1_calls else float("nan"),
        "mlp_step_ms": 1e3 * step["monolithic_mlp_s"],
        "fsm_step_ms": 1e3 * step[fsm],
        "fsm_step_ratio": step[fsm[:-2] + "_ratio"],
        "test_levenshtein_accuracy": report["test_levenshtein_accuracy"],
    }


def main() -> None:
    from bench import perf

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pointmass")
    parser.add_argument("--transitions", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--widths", default="", help="extra primitive widths to time, e.g. 256,512")
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    parser.add_argument("--smoke", action="store_true", help="tiny budget (seconds), for the tests")
    perf.add_arguments(parser)
    args = parser.parse_args()
    if args.smoke:
        vars(args).update(SMOKE["args"])
    torch.set_num_threads(1)

    from bench.episode import ModeDataset
    from bench.hparams import run_params
    from bench.metrics import score_episodes
    from methods.swmpo import SWMPO

    t0 = time.perf_counter()
    spec, offline, active, test = collect(args.env, args.transitions, args.seed,
                                          SMOKE["profile"] if args.smoke else "quick")
    collect_s = time.perf_counter() - t0
    dataset = ModeDataset([e.without_labels() for e in offline], [e.without_labels() for e in active],
                          spec.n_modes, args.env)
    params = run_params("swmpo", args.env, SMOKE["params"] if args.smoke else None)
    t0 = time.perf_counter()
    model = SWMPO(**params, seed=args.seed).fit(dataset)
    fit_s = time.perf_counter() - t0
    info = model.run_info()
    scores = score_episodes([e.transition_modes for e in test], [model.predict_modes(e) for e in test])
    report = {
        "env": args.env,
        "offline_transitions": sum(len(e) for e in offline),
        "collect_s": round(collect_s, 2),
        "fit_s": round(fit_s, 2),
        "fit_stage_s": info["fit_times_s"],
        "train_steps": info["train_steps"],
        "n_restarts": params["n_restarts"],
        "eps": info["eps"],
        "fsm_size": info["fsm_size"],
        "test_levenshtein_accuracy": scores["levenshtein_accuracy"],
        "step": step_benchmark(model.fsm_, args.batch, args.steps, args.repeats, args.seed),
    }
    for width in [int(w) for w in args.widths.split(",") if w]:
        report[f"step_width_{width}"] = step_benchmark(model.fsm_, args.batch, args.steps, args.repeats,
                                                       args.seed, width)
    print(json.dumps(report, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    if args.record:
        print(f"recorded in {perf.append('swmpo_perf', headline(report), args, args.history)}")


if __name__ == "__main__":
    main()
