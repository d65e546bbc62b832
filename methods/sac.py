"""sac: model-free Soft Actor-Critic (Stable-Baselines3) on the real active env.

The reference point of the control task: SB3 ``SAC("MlpPolicy")`` with one env, trained for
exactly ``budget`` real steps (``learn(total_timesteps=budget)``, ``train_freq=1``), the offline
dataset unused. ``gradient_steps`` SAC updates follow every real step once
``sac_learning_starts`` steps of uniform random actions are collected; ``sac_learning_starts`` is
clipped to ``budget // 3`` so that tiny (smoke) budgets still train. ``act`` is the
deterministic (mean) action. Torch and BLAS run on one thread; the same ``seed`` gives the same
policy.

The SAC hyperparameters are shared by every control method, with the same names and defaults
(``SAC_DEFAULTS``); ``sac_kwargs`` turns an estimator's into SB3 keyword arguments.
``sac_ent_coef`` is SB3's ``ent_coef``: ``"auto"``, ``"auto_0.1"`` (learnt, from 0.1) or a fixed
value; a fixed value is given as a string (``"0.05"``), since hyperparameters keep their
default's type.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from bench.episode import ModeDataset
from bench.threads import single_threaded
from methods.base import ControlMethod

SAC_DEFAULTS: dict[str, Any] = {
    "sac_learning_rate": 3e-4,
    "sac_batch_size": 256,
    "sac_gamma": 0.99,
    "sac_tau": 0.005,
    "sac_net_width": 256,  # two hidden layers, actor and critics
    "sac_learning_starts": 1000,  # clipped to budget // 3
    "sac_ent_coef": "auto",
    "gradient_steps": 1,  # SAC updates per real env step (the update-to-data ratio)
    "sac_trainer": "sb3",  # "sb3": Stable-Baselines3's SAC; "stacked": methods.sac_block (seeds train together)
}
TRAINERS = ("stacked", "sb3")


def make_sac(env: gym.Env, **kwargs: Any) -> SAC:
    """SB3's SAC with a logger that writes nowhere: by default ``learn`` configures one that
    creates an ``SB3-<date>`` folder in the temp directory on every run, even at verbose 0."""
    from stable_baselines3.common.logger import Logger

    model = SAC("MlpPolicy", env, **kwargs)
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def ent_coef_value(ent_coef: str | float) -> str | float:
    """``sac_ent_coef`` as SB3 and ``StackedSAC`` take it: ``"auto..."`` as is, a fixed value as a float."""
    return float(ent_coef) if isinstance(ent_coef, str) and not ent_coef.startswith("auto") else ent_coef


def sac_kwargs(est: Any, budget: int | None = None) -> dict[str, Any]:
    """SB3 ``SAC`` keyword arguments from an estimator's ``SAC_DEFAULTS`` attributes and ``seed``.

    ``budget`` (real steps) clips the learning start to ``budget // 3`` and sizes the buffer.
    """
    starts = est.sac_learning_starts if budget is None else min(est.sac_learning_starts, budget // 3)
    ent_coef = ent_coef_value(est.sac_ent_coef)
    width = est.sac_net_width
    return {
        "learning_rate": est.sac_learning_rate,
        "batch_size": est.sac_batch_size,
        "gamma": est.sac_gamma,
        "tau": est.sac_tau,
        "learning_starts": starts,
        "ent_coef": ent_coef,
        "gradient_steps": est.gradient_steps,
        "train_freq": 1,
        "buffer_size": max(int(budget), 1) if budget is not None else 1_000_000,
        "policy_kwargs": {"net_arch": [width, width]},
        "seed": est.seed,
        "device": "cpu",
        "verbose": 0,
    }


class StepCallback(BaseCallback):
    """Forwards SB3's step count to ``on_step(n)`` after every real env step, and calls
    ``after_step(n)`` once the transition is in the replay buffer (before that step's updates)."""

    def __init__(self, on_step: Callable[[int], None], after_step: Callable[[int], None] | None = None):
        super().__init__()
        self._forward = on_step
        self._after = after_step

    def _on_step(self) -> bool:
        self._forward(int(self.num_timesteps))
        return True

    def _on_rollout_end(self) -> None:
        # train_freq=1: a "rollout" is one env step, already stored, not yet trained on.
        if self._after is not None:
            self._after(int(self.num_timesteps))


class SACAgent(ControlMethod):
    """Stable-Baselines3 SAC on the real env; the offline dataset is ignored."""

    param_constraints = {
        "sac_learning_rate": "(0, inf)",
        "sac_batch_size": "[1, inf)",
        "sac_gamma": "[0, 1]",
        "sac_tau": "(0, 1]",
        "sac_net_width": "[1, inf)",
        "sac_learning_starts": "[0, inf)",
        "gradient_steps": "[1, inf)",
        "sac_trainer": set(TRAINERS),
    }

    def __init__(
        self,
        sac_learning_rate: float = SAC_DEFAULTS["sac_learning_rate"],
        sac_batch_size: int = SAC_DEFAULTS["sac_batch_size"],
        sac_gamma: float = SAC_DEFAULTS["sac_gamma"],
        sac_tau: float = SAC_DEFAULTS["sac_tau"],
        sac_net_width: int = SAC_DEFAULTS["sac_net_width"],
        sac_learning_starts: int = SAC_DEFAULTS["sac_learning_starts"],
        sac_ent_coef: str = SAC_DEFAULTS["sac_ent_coef"],
        gradient_steps: int = SAC_DEFAULTS["gradient_steps"],
        sac_trainer: str = SAC_DEFAULTS["sac_trainer"],
        seed: int = 0,
    ):
        self.sac_learning_rate = sac_learning_rate
        self.sac_batch_size = sac_batch_size
        self.sac_gamma = sac_gamma
        self.sac_tau = sac_tau
        self.sac_net_width = sac_net_width
        self.sac_learning_starts = sac_learning_starts
        self.sac_ent_coef = sac_ent_coef
        self.gradient_steps = gradient_steps
        self.sac_trainer = sac_trainer
        self.seed = seed

    def stacks(self) -> bool:
        """Whether seeds of this configuration can train together (``learn_block``)."""
        return self.sac_trainer == "stacked"

    def learn(self, env_factory: Callable[[int], gym.Env], budget: int, dataset: ModeDataset | None,
              callback: Callable[[int], None]) -> SACAgent:
        if self.stacks():
            error = type(self).learn_block([self], [env_factory], budget, [dataset], [callback])[0]
            if error is not None:
                raise error
            return self
        start = time.perf_counter()
        with single_threaded():
            self.sac_ = make_sac(env_factory(self.seed), **sac_kwargs(self, budget))
            self._learn_sb3(budget, callback)
        self.learn_time_s_ = time.perf_counter() - start
        return self

    def _learn_sb3(self, budget: int, callback: Callable[[int], None], after_step: Callable | None = None) -> None:
        self.sac_.learn(total_timesteps=budget, callback=StepCallback(callback, after_step))
        self.env_steps_ = int(self.sac_.num_timesteps)
        self.learning_starts_ = int(self.sac_.learning_starts)
        self.sac_updates_ = int(self.sac_._n_updates)

    @classmethod
    def learn_block(cls, agents: list[SACAgent], env_factories: list[Callable[[int], gym.Env]], budget: int,
                    datasets: list[ModeDataset | None],
                    callbacks: list[Callable[[int], None]]) -> list[BaseException | None]:
        """Train several seeds of one configuration; per agent None or the exception that ended it.
        Stacked agents train together (``methods.sac_block``), others one after another."""
        if not all(a.stacks() for a in agents):
            return super().learn_block(agents, env_factories, budget, datasets, callbacks)
        from methods.sac_block import train_block

        with single_threaded():
            return train_block(agents, env_factories, budget, datasets, callbacks)

    def act(self, obs: np.ndarray) -> np.ndarray:
        if hasattr(self, "block_"):
            scaled = self.block_.act(self.block_index_, obs)
            return self.action_scale_.unscale(scaled)
        return self.sac_.predict(obs, deterministic=True)[0]

    def data_access(self) -> list[str]:
        """What the method reads besides its own real steps: ``"offline dataset"`` (the modes
        task's unlabelled offline episodes), ``"active budget"`` (its unlabelled active-variant
        episodes); recorded in ``run_info`` so a board can say which rows read the same data."""
        return []

    def run_info(self) -> dict[str, Any]:
        return {
            "data_access": ["real steps", *self.data_access()],
            "learn_time_s": self.learn_time_s_,
            "env_steps": self.env_steps_,
            "learning_starts": self.learning_starts_,
            "gradient_steps": int(self.gradient_steps),
            "sac_updates": self.sac_updates_,
            "sac_trainer": self.sac_trainer,
            **({"block_seeds": self.block_seeds_} if hasattr(self, "block_seeds_") else {}),
        }
