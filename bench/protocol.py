"""The evaluation protocol: which data a method may see, and what it is scored on.

For a run (env, profile, seed), with the profile's Budget:
- offline data: ``offline_episodes`` behaviour-policy episodes of each offline variant, labels
  withheld from the method;
- active budget: ``active_episodes`` unlabelled episodes of the held-out active variant (SWMPO
  synthesises its FSM from them; every method may use them);
- test: ``test_episodes`` further active-variant episodes, scored against their ground-truth
  modes. Only reference methods (``sees_labels``) are handed the test labels.

A ``control`` run sees the same unlabelled offline dataset and interacts with the active
variant for ``rl_steps`` real steps; every ``eval_every`` steps its deterministic policy runs
``eval_episodes`` episodes on a separate evaluation env reset with ``eval_seed + i``, and a
world-model method's open-loop error is measured on the test episodes.

Each dataset has its own seed derived from the run seed, so the same run seed gives the same
data and different seeds give independent data.
"""

from __future__ import annotations

from typing import Any

from bench import suite
from bench.data import DataRequest, collect
from bench.episode import Episode, ModeDataset

SEED_STRIDE = 100_000  # data seeds of run seed s lie in [s * stride, (s + 1) * stride)
ACTIVE_FIT_OFFSET = 50_000
TEST_OFFSET = 70_000
EVAL_OFFSET = 90_000  # the control run's evaluation episodes


def protocol_params(env_id: str, profile: str, seed: int, task: str = "modes") -> dict[str, Any]:
    """The protocol's parameters of one run, recorded in its RunSpec."""
    spec = suite.envs().spec(env_id)
    budget = spec.budget(profile)
    base = seed * SEED_STRIDE
    params = {
        "offline_variants": list(spec.offline_variants),
        "active_variant": spec.active_variant[0],
        "offline_episodes": budget.offline_episodes,
        "active_episodes": budget.active_episodes,
        "test_episodes": budget.test_episodes,
        "episode_steps": budget.episode_steps,
        "fit_time_limit_s": budget.fit_time_limit_s,
        "offline_seeds": [base + 1000 * i for i in range(len(spec.offline_variants))],
        "active_seed": base + ACTIVE_FIT_OFFSET,
        "test_seed": base + TEST_OFFSET,
    }
    if task == "control":
        params.update({"rl_steps": budget.rl_steps, "eval_every": budget.eval_every,
                       "eval_episodes": budget.eval_episodes,
                       "eval_seed": base + EVAL_OFFSET, "fit_time_limit_s": budget.control_time_limit_s})
    return params


def data_requests(env_id: str, protocol: dict[str, Any]) -> dict[str, list[DataRequest]]:
    """The datasets a run needs: {"offline": [...], "active": [...], "test": [...]}."""
    steps = protocol["episode_steps"]
    offline = [
        DataRequest(env_id, v, protocol["offline_episodes"], steps, s)
        for v, s in zip(protocol["offline_variants"], protocol["offline_seeds"])
    ]
    active = protocol["active_variant"]
    return {
        "offline": offline,
        "active": [DataRequest(env_id, active, protocol["active_episodes"], steps, protocol["active_seed"])]
        if protocol["active_episodes"]
        else [],
        "test": [DataRequest(env_id, active, protocol["test_episodes"], steps, protocol["test_seed"])],
    }


def load(env_id: str, protocol: dict[str, Any]) -> dict[str, dict[DataRequest, list[Episode]]]:
    """Every dataset of a run, collected or read from the cache: group -> {request: episodes}."""
    return {group: {r: collect(r) for r in requests} for group, requests in data_requests(env_id, protocol).items()}


def pooled(datasets: dict[DataRequest, list[Episode]]) -> list[Episode]:
    """One group's episodes, in request order."""
    return [ep for episodes in datasets.values() for ep in episodes]


def build(env_id: str, protocol: dict[str, Any], offline_labels: bool = False,
          groups: dict[str, dict[DataRequest, list[Episode]]] | None = None) -> tuple[ModeDataset, list[Episode]]:
    """(training dataset with labels withheld, labelled test episodes). ``offline_labels``: the
    offline episodes keep theirs (only for a method whose spec says ``train_labels``). ``groups``:
    the run's datasets already loaded (``load``), so a caller that also needs them reads them once."""
    groups = groups if groups is not None else load(env_id, protocol)
    offline = [ep if offline_labels else ep.without_labels() for ep in pooled(groups["offline"])]
    active = [ep.without_labels() for ep in pooled(groups["active"])]
    dataset = ModeDataset(offline=offline, active=active, n_modes=suite.envs().spec(env_id).n_modes, env_id=env_id)
    return dataset, pooled(groups["test"])
