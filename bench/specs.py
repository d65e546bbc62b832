"""Frozen, JSON-round-trippable specs: what an env is, what a method is, what one run is."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

PROFILES = ("smoke", "quick", "paper")
CAPABILITIES = ("modes", "control")  # a run's task is one of these
ENV_APIS = ("gymnasium", "parallel")  # EnvSpec.api: a gymnasium.Env or a pettingzoo.ParallelEnv
# The statistical env contracts of tests/test_envs.py an env may be measured not to meet (known_limits).
ENV_CONTRACTS = ("single_step_identifiable", "distinct_dynamics")


def check_profile(profile: str) -> None:
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; choose from {', '.join(PROFILES)}")


def check_seeds(seeds: list[int]) -> None:
    if any(s < 0 for s in seeds):
        raise ValueError("seeds must be non-negative integers")


def check_tasks(tasks: list[str]) -> None:
    unknown = [t for t in tasks if t not in CAPABILITIES]
    if unknown:
        raise ValueError(f"unknown task {unknown[0]!r}; choose from {', '.join(CAPABILITIES)}")


@dataclass(frozen=True)
class Budget:
    """Data and training budgets of one profile for one environment.

    Attributes:
        offline_episodes: episodes collected per offline variant (the methods' training data).
        active_episodes: episodes of the active variant a method may see while fitting, without
            labels (SWMPO synthesises its FSM from them).
        test_episodes: held-out active-variant episodes that are scored.
        episode_steps: steps per collected episode (time limit).
        n_seeds: seeds a matrix runs by default under this profile.
        fit_time_limit_s: a method that would exceed this stops with status ``failed``.
        rl_steps: real active-variant environment steps of a ``control`` run (0: no control task).
        eval_every: real steps between evaluations of a control run's deterministic policy.
        eval_episodes: episodes per evaluation, on a separate evaluation env.
        control_time_limit_s: a control run that would exceed this stops with status ``failed``.
        rl_seeds: seeds a control matrix runs by default (0: ``n_seeds``).
    """

    offline_episodes: int
    active_episodes: int
    test_episodes: int
    episode_steps: int
    n_seeds: int = 1
    fit_time_limit_s: float = 600.0
    rl_steps: int = 0
    eval_every: int = 0
    eval_episodes: int = 0
    control_time_limit_s: float = 3600.0
    rl_seeds: int = 0

    def default_seeds(self, task: str) -> int:
        return self.rl_seeds or self.n_seeds if task == "control" else self.n_seeds


# What an env's Budget holds unless its registration says otherwise (``budgets``); the control
# entries only for an env with a control task. Changing one changes the protocol, and so the run
# ids, of every env that does not override it.
DEFAULT_BUDGETS = {
    "smoke": Budget(offline_episodes=3, active_episodes=2, test_episodes=3, episode_steps=100, n_seeds=2,
                    fit_time_limit_s=300),
    "quick": Budget(offline_episodes=20, active_episodes=3, test_episodes=10, episode_steps=200, n_seeds=5,
                    fit_time_limit_s=600),
    "paper": Budget(offline_episodes=100, active_episodes=5, test_episodes=50, episode_steps=200, n_seeds=10,
                    fit_time_limit_s=3600),
}
DEFAULT_CONTROL = {
    "smoke": {"rl_steps": 300, "eval_every": 100, "eval_episodes": 2},
    "quick": {"rl_steps": 12000, "eval_every": 1000, "eval_episodes": 5},
    "paper": {"rl_steps": 100000, "eval_every": 5000, "eval_episodes": 10, "rl_seeds": 64},
}


def budgets(*, control: bool = False, **overrides: dict[str, Any]) -> dict[str, Budget]:
    """Every profile's Budget: ``DEFAULT_BUDGETS`` (with ``DEFAULT_CONTROL`` where the env has a
    control task), updated by ``overrides[profile]``, so a registration states only what differs."""
    unknown = sorted(set(overrides) - set(PROFILES))
    if unknown:
        raise ValueError(f"unknown profile {unknown[0]!r} in budgets; choose from {', '.join(PROFILES)}")
    return {p: dataclasses.replace(DEFAULT_BUDGETS[p], **{**(DEFAULT_CONTROL[p] if control else {}),
                                                          **overrides.get(p, {})})
            for p in PROFILES}


@dataclass(frozen=True)
class EnvSpec:
    """A suite environment.

    Attributes:
        id: CLI id, e.g. ``"pointmass"``.
        gym_id: gymnasium id under the ``modebench/`` namespace (``""`` for a parallel env).
        entry_point: ``"module:Class"`` of the gymnasium.Env (or the pettingzoo.ParallelEnv).
        mode_names: the ground-truth modes, in label order.
        offline_variants: variant name -> constructor kwargs (same modes, other layouts).
        active_variant: the held-out variant's name; its kwargs are in ``variants``.
        behaviour_policy: ``"module:function"``; ``function(env, seed) -> policy(obs) -> action``,
            built after each reset, may read ``env.unwrapped`` (it only collects data); for a
            parallel env ``function(env, seed, agent)``, one policy per agent.
        profiles: profile name -> Budget (``budgets``: the defaults, updated where the env differs).
        description: one line for ``bench list``.
        min_mode_share: every mode's least share of offline behaviour-policy steps (tested).
        paper: one of the SWMPO paper's environments; the leaderboard aggregates a method over these.
        observational_modes: the modes differ in what the observation shows, not in the dynamics
            (o, a) -> o' (bipedal-hardcore's terrains: one rigid ground, different geometry). The
            contract then asks that o alone identifies the mode instead of distinct forward models.
        api: ``"gymnasium"`` (a gymnasium.Env, registered with gymnasium) or ``"parallel"`` (a
            PettingZoo ParallelEnv, built from its entry point; its data holds one episode per
            agent per env episode, ``extra["agent"]`` the agent's index).
        dynamics_dims: the observation dims whose change carries the dynamics (what ``obs_dims:
            dynamics`` resolves to; None: the env names none). The env's own ``dynamics_dims``,
            stated here so nothing builds an env to read it (``tests/test_envs.py`` checks they agree).
        known_limits: an env contract in ``ENV_CONTRACTS`` that the env is measured not to meet ->
            the measured reason (``tests/test_envs.py`` marks that check an expected failure).
    """

    id: str
    gym_id: str
    entry_point: str
    mode_names: tuple[str, ...]
    offline_variants: dict[str, dict[str, Any]]
    active_variant: tuple[str, dict[str, Any]]
    behaviour_policy: str
    profiles: dict[str, Budget] = field(default_factory=budgets)
    description: str = ""
    min_mode_share: float = 0.05
    paper: bool = False
    observational_modes: bool = False
    api: str = "gymnasium"
    dynamics_dims: tuple[int, ...] | None = None
    known_limits: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.api not in ENV_APIS:
            raise ValueError(f"env {self.id!r}: unknown api {self.api!r}; choose from {', '.join(ENV_APIS)}")
        unknown = sorted(set(self.known_limits) - set(ENV_CONTRACTS))
        if unknown:
            raise ValueError(f"env {self.id!r}: unknown contract {unknown[0]!r} in known_limits; "
                             f"choose from {', '.join(ENV_CONTRACTS)}")

    @property
    def multi_agent(self) -> bool:
        return self.api == "parallel"

    @property
    def n_modes(self) -> int:
        return len(self.mode_names)

    def variant_kwargs(self, variant: str) -> dict[str, Any]:
        if variant == self.active_variant[0]:
            return dict(self.active_variant[1])
        return dict(self.offline_variants[variant])

    def budget(self, profile: str) -> Budget:
        return self.profiles[profile]


@dataclass(frozen=True)
class MethodSpec:
    """A suite method.

    Attributes:
        id: CLI id, e.g. ``"hmm"``.
        entry_point: ``"module:Class"`` of an estimator following scikit-learn conventions.
        capabilities: subset of ``CAPABILITIES``.
        sees_labels: reference methods (the oracle) are handed test labels; nothing else is.
        train_labels: the method is trained on the labelled offline episodes (the supervised
            reference); it still predicts test modes from unlabelled episodes.
        extra: the pip extra that provides its optional dependency, if any.
        extra_module: the module whose presence proves the extra is installed.
        install_hint: how to install the extra (shown when it is missing).
        hparams_file: the YAML of per-env hyperparameters (None: code defaults only).
        added_params: hyperparameters added after records of the method existed -> the value that
            reproduces the runs made before them (``bench.hparams.canonical``).
        reference: ``""`` for a method under evaluation; for a reference, what it marks on every
            table: ``"exact"`` (handed the labels), ``"ceiling"`` (trained on labels), ``"floor"``.
        description: one line for ``bench list``.
    """

    id: str
    entry_point: str
    capabilities: tuple[str, ...] = ("modes",)
    sees_labels: bool = False
    train_labels: bool = False
    extra: str | None = None
    extra_module: str | None = None
    install_hint: str = ""
    hparams_file: str | None = None
    added_params: dict[str, Any] = field(default_factory=dict)
    reference: str = ""
    description: str = ""


@dataclass(frozen=True)
class RunSpec:
    """Everything that determines one run; its hash is the run id.

    ``task`` is ``"modes"`` or ``"control"``. A ``modes`` spec hashes without the field, as
    specs did before control existed, so earlier records keep their run ids. ``preset`` names the
    YAML preset the params came from (``bench.hparams``); it is hashed only when set, likewise.
    ``settings`` is the row label the spec's params imply (``hparams.settings``), computed once
    when the spec is made and stored in its record; never hashed (the params determine it).
    """

    method: str
    env: str
    seed: int
    profile: str
    params: dict[str, Any] = field(default_factory=dict)
    protocol: dict[str, Any] = field(default_factory=dict)
    task: str = "modes"
    preset: str = ""
    settings: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        data = self.to_dict()
        del data["settings"]
        if data["task"] == "modes":
            del data["task"]
        if not data["preset"]:
            del data["preset"]
        return json.dumps(data, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        return cls(**data)

    @property
    def run_id(self) -> str:
        digest = hashlib.sha256(self.to_json().encode()).hexdigest()[:12]
        kind = "" if self.task == "modes" else f"-{self.task}"
        return f"{self.method}-{self.env}{kind}-s{self.seed}-{digest}"
