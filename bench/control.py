"""The ``control`` task's evaluator: a method learns in the held-out active variant for exactly
``rl_steps`` real steps; its deterministic policy is evaluated on a separate env every
``eval_every`` steps, and a world-model method's open-loop error is measured at the same points.

Curves (``RunRecord.curves``): ``steps`` (real steps at each evaluation, ending at ``rl_steps``),
``eval_return_mean`` / ``eval_return_std`` over ``eval_episodes`` episodes reset with
``eval_seed + i`` (the same start states at every evaluation), ``train_episode_steps`` /
``train_episode_returns`` (the real training episodes, kept apart), and for world-model methods
``model_error_h{1,10,30}``: open-loop standardised MSE (per observation dim, divided by that dim's
variance over the test episodes, averaged) of the model rolled h steps from real states with
the recorded actions of the protocol's held-out test episodes.

Metrics: ``final_eval_return`` (the last evaluation) and ``auc_eval_return``, the area under
the evaluation curve divided by ``rl_steps`` (each evaluation stands for the steps since the
previous one: the step-weighted mean of the curve), and ``learn_time_s``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from bench import protocol
from bench.episode import Episode
from bench.hparams import method_class
from bench.rollout import make_env
from bench.specs import RunSpec

HORIZONS = (1, 10, 30)
MAX_ERROR_STARTS = 256  # start points of the open-loop error, spread over the test episodes


class BudgetExceeded(RuntimeError):
    """A method took more real env steps than its budget."""


class StepCounter(gym.Wrapper):
    """Counts the real steps of every env a run's factory makes (one shared tally) and keeps the
    training episodes' returns; a step past the budget raises."""

    def __init__(self, env: gym.Env, tally: dict[str, Any], seed: int):
        super().__init__(env)
        self.tally = tally
        self._first_seed: int | None = seed
        self._return = 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed, self._first_seed = (seed if seed is not None else self._first_seed), None
        self._return = 0.0
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        if self.tally["steps"] >= self.tally["budget"]:
            raise BudgetExceeded(f"the method took more than its {self.tally['budget']} real env steps")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.tally["steps"] += 1
        self._return += float(reward)
        if terminated or truncated:
            self.tally["episode_steps"].append(self.tally["steps"])
            self.tally["episode_returns"].append(self._return)
            self._return = 0.0
        return obs, reward, terminated, truncated, info


def evaluate_policy(act: Callable[[np.ndarray], np.ndarray], env: gym.Env, seeds: Sequence[int]) -> np.ndarray:
    """(len(seeds),) returns of the deterministic policy, one episode per seed."""
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return np.asarray(returns)


def open_loop_errors(model, episodes: Sequence[Episode], horizons: Sequence[int] = HORIZONS,
                     max_starts: int = MAX_ERROR_STARTS) -> dict[int, float]:
    """Standardised MSE of ``model`` (a ``methods.base.WorldModel``) h steps ahead, per h (module doc).

    Rollouts start at o_t (t >= 1, the model's state from the real transition t - 1) and replay
    the recorded actions; only starts whose whole window lies in one episode are used.
    """
    longest = max(horizons)
    starts = [(e, t) for e, ep in enumerate(episodes) for t in range(1, len(ep) - longest + 1)]
    if not starts:
        return {}
    pick = np.linspace(0, len(starts) - 1, min(max_starts, len(starts))).round().astype(int)
    starts = [starts[i] for i in pick]
    obs = np.stack([episodes[e].observations[t - 1: t + longest + 1] for e, t in starts])  # (B, H + 2, d)
    act = np.stack([episodes[e].actions[t - 1: t + longest] for e, t in starts])  # (B, H + 1, a)
    scale = np.concatenate([ep.observations for ep in episodes]).astype(np.float64).var(axis=0)
    scale = np.maximum(scale, 1e-12)
    state = model.initial_state(obs[:, 0], act[:, 0], obs[:, 1])
    current = obs[:, 1]
    out = {}
    for h in range(1, longest + 1):
        current, state = model.step(state, current, act[:, h])
        if h in horizons:
            err = (np.asarray(current, dtype=np.float64) - obs[:, h + 1]) ** 2 / scale
            out[h] = float(np.mean(err))
    return out


class _SeedRun:
    """One seed of a control block: its data, step tally, evaluation env and curves."""

    def __init__(self, spec: RunSpec):
        p = spec.protocol
        self.spec = spec
        self.budget, self.every = int(p["rl_steps"]), int(p["eval_every"])
        if self.budget <= 0 or self.every <= 0:
            raise ValueError(f"{spec.env} has no control budget under the {spec.profile} profile")
        self.dataset, self.test = protocol.build(spec.env, p)
        self.tally: dict[str, Any] = {"steps": 0, "budget": self.budget, "episode_steps": [], "episode_returns": []}
        self.eval_env = make_env(spec.env, p["active_variant"], p["episode_steps"])
        self.eval_seeds = [p["eval_seed"] + i for i in range(p["eval_episodes"])]
        self.method = method_class(spec.method)(**spec.params, seed=spec.seed)
        self.curves: dict[str, list] = {"steps": [], "eval_return_mean": [], "eval_return_std": []}

    def env_factory(self, seed: int) -> gym.Env:
        p = self.spec.protocol
        return StepCounter(make_env(self.spec.env, p["active_variant"], p["episode_steps"]), self.tally, seed)

    def evaluate(self) -> None:
        curves = self.curves
        if curves["steps"] and curves["steps"][-1] == self.tally["steps"]:
            return
        returns = evaluate_policy(self.method.act, self.eval_env, self.eval_seeds)
        curves["steps"].append(self.tally["steps"])
        curves["eval_return_mean"].append(float(returns.mean()))
        curves["eval_return_std"].append(float(returns.std()))
        model = self.method.world_model()
        if model is not None:
            for h, err in open_loop_errors(model, self.test).items():
                curves.setdefault(f"model_error_h{h}", []).append(err)

    def callback(self, n_steps: int) -> None:
        if self.tally["steps"] % self.every == 0 or self.tally["steps"] == self.budget:
            self.evaluate()

    def result(self, learn_time: float) -> tuple[dict[str, float], dict[str, Any], dict[str, list]]:
        budget, curves, tally = self.budget, self.curves, self.tally
        if tally["steps"] != budget:
            raise RuntimeError(f"the method took {tally['steps']} real env steps; its budget is {budget}")
        if not curves["steps"] or curves["steps"][-1] != budget:
            raise RuntimeError("the method did not call back after its last real step")
        curves["train_episode_steps"] = list(tally["episode_steps"])
        curves["train_episode_returns"] = list(tally["episode_returns"])
        xs = np.asarray(curves["steps"], dtype=np.float64)
        widths = np.diff(np.concatenate([[0.0], xs]))
        metrics = {
            "final_eval_return": curves["eval_return_mean"][-1],
            "auc_eval_return": float(np.dot(widths, curves["eval_return_mean"]) / budget),
            "learn_time_s": learn_time,
        }
        for h in HORIZONS:
            if f"model_error_h{h}" in curves:
                metrics[f"model_error_h{h}"] = curves[f"model_error_h{h}"][-1]
        info = {"real_steps": tally["steps"], "train_episodes": len(tally["episode_steps"]),
                "eval_seeds": self.eval_seeds, **self.method.run_info()}
        return metrics, info, curves


Result = tuple[dict[str, float], dict[str, Any], dict[str, list]]


def evaluate_control_block(specs: list[RunSpec]) -> list[Result | BaseException]:
    """Seeds of one configuration learning together (``ControlMethod.learn_block``; a method that
    does not stack trains them one after another); each seed is evaluated on its own schedule
    (module doc). Per spec its result, or the exception that ended that seed alone."""
    runs = [_SeedRun(spec) for spec in specs]
    cls = type(runs[0].method)
    t0 = time.perf_counter()
    try:
        errors = cls.learn_block([r.method for r in runs], [r.env_factory for r in runs], runs[0].budget,
                                 [r.dataset for r in runs], [r.callback for r in runs])
    finally:
        for r in runs:
            r.eval_env.close()
    learn_time = (time.perf_counter() - t0) / len(runs)  # each seed's share of the block's time
    out: list[Result | BaseException] = []
    for run, error in zip(runs, errors, strict=True):
        if error is None:
            try:
                out.append(run.result(learn_time))
            except Exception as exc:  # noqa: BLE001 - this seed's failure
                out.append(exc)
        else:
            out.append(error)
    return out


def evaluate_control(spec: RunSpec) -> Result:
    """Let the method learn for ``rl_steps`` real steps, evaluating on schedule (module doc)."""
    result = evaluate_control_block([spec])[0]
    if isinstance(result, BaseException):
        raise result
    return result
