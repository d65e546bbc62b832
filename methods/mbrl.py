"""mbrl: the monolithic model-based baseline, MBPO with an ensemble of MLP dynamics models.

The world model is ``ensemble_size`` MLPs (``model_depth`` hidden SiLU layers of ``model_width``
units; 3 x 200 by default, MBPO's width, one layer fewer than its MuJoCo models since the suite's
observations are small), each predicting the standardised observation change
``(o' - o - mu_d) / sd_d`` from the standardised ``[o, a]``. The members are deterministic
(mean-squared error, no predicted variance): the suite's envs are nearly noise-free, and the
members' disagreement supplies the rollouts' randomness. ``step`` with ``rng`` None returns the
ensemble mean; with an ``rng`` each row goes through a member drawn uniformly (MBPO).

Training (``_update_world_model``, every ``model_update_every`` real steps of the MBPO loop in
``methods.model_based``): the scalers are refitted on all real active-env transitions so far, as
MBPO refits its normaliser, and the members continue (warm start, the same Adam state) for
``model_train_steps`` Adam steps; each member draws its own minibatch of ``model_batch_size``
rows, so each sees a different bootstrap of the data. ``pretrain_offline`` first trains
``pretrain_steps`` steps on the offline dataset (all its episodes); later updates train on the
active-env data only. ``run_info`` records, per update, the mean-squared error (standardised
units) of the model on the real transitions that arrived since the previous update, before it
trains on them: an out-of-sample one-step error.

Torch runs on one thread in float32; initialisation and minibatches come from ``seed``.

The defaults are sized for the quick profile (``benchmarks/control_perf.py``, one thread, a
lightly loaded 2-core machine): a 12,000-step PointMass run took 225 s, of which 45 model
updates x 200 Adam steps took 79 s and the rollouts 7 s; SAC alone took 138 s.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from bench.episode import Episode, ModeDataset, stack_transitions
from methods.model_based import LOOP_DEFAULTS, ModelBasedSAC
from methods.sac import SAC_DEFAULTS

_MIN_STD = 1e-6


class MLPEnsemble(nn.Module):
    """E independent MLPs as weight tensors with a leading member axis (one ``baddbmm`` a layer)."""

    def __init__(self, n_members: int, n_in: int, n_out: int, width: int, depth: int,
                 generator: torch.Generator | None = None):
        super().__init__()
        sizes = [n_in] + [width] * depth + [n_out]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default initialisation
            w, b = torch.empty(n_members, fan_in, fan_out), torch.empty(n_members, 1, fan_out)
            self.weights.append(nn.Parameter(w.uniform_(-bound, bound, generator=generator)))
            self.biases.append(nn.Parameter(b.uniform_(-bound, bound, generator=generator)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(E, B, n_in) -> (E, B, n_out)."""
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = nn.functional.silu(x)
        return x


class EnsembleDynamics:
    """``WorldModel``: an ``MLPEnsemble`` on standardised ``[o, a] -> o' - o``. State is None."""

    def __init__(self, obs_dim: int, act_dim: int, ensemble_size: int = 5, width: int = 200,
                 depth: int = 3, lr: float = 1e-3, seed: int = 0):
        self.obs_dim, self.act_dim, self.ensemble_size = obs_dim, act_dim, ensemble_size
        self.net = MLPEnsemble(ensemble_size, obs_dim + act_dim, obs_dim, width, depth,
                               torch.Generator().manual_seed(seed))
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.rng = np.random.default_rng([seed, 2])
        self.set_scalers(np.zeros(obs_dim + act_dim), np.ones(obs_dim + act_dim), np.zeros(obs_dim), np.ones(obs_dim))

    def set_scalers(self, in_mean: np.ndarray, in_std: np.ndarray, out_mean: np.ndarray, out_std: np.ndarray) -> None:
        f32 = torch.float32
        self.in_mean, self.in_std = torch.as_tensor(in_mean, dtype=f32), torch.as_tensor(in_std, dtype=f32)
        self.out_mean, self.out_std = torch.as_tensor(out_mean, dtype=f32), torch.as_tensor(out_std, dtype=f32)

    def fit_scalers(self, obs: np.ndarray, act: np.ndarray, nxt: np.ndarray) -> None:
        x, d = np.hstack([obs, act]), nxt - obs
        self.set_scalers(x.mean(0), np.maximum(x.std(0), _MIN_STD), d.mean(0), np.maximum(d.std(0), _MIN_STD))

    def _data(self, obs: np.ndarray, act: np.ndarray, nxt: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Standardised (N, obs_dim + act_dim) inputs and (N, obs_dim) targets."""
        f32 = torch.float32
        x = (torch.as_tensor(np.hstack([obs, act]), dtype=f32) - self.in_mean) / self.in_std
        y = (torch.as_tensor(nxt - obs, dtype=f32) - self.out_mean) / self.out_std
        return x, y

    def mse(self, obs: np.ndarray, act: np.ndarray, nxt: np.ndarray) -> float:
        """Mean-squared error of the ensemble mean, in standardised units."""
        x, y = self._data(obs, act, nxt)
        with torch.no_grad():
            pred = self.net(x.expand(self.ensemble_size, -1, -1)).mean(0)
        return float(((pred - y) ** 2).mean())

    def train(self, obs: np.ndarray, act: np.ndarray, nxt: np.ndarray, steps: int,
              batch_size: int = 256) -> float:
        """``steps`` Adam steps, each member on its own minibatch; the mean loss of the last 10%."""
        x, y = self._data(obs, act, nxt)
        losses = []
        for _ in range(steps):
            idx = torch.as_tensor(self.rng.integers(0, len(x), size=(self.ensemble_size, batch_size)))
            loss = ((self.net(x[idx]) - y[idx]) ** 2).mean()
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            losses.append(loss.item())
        tail = losses[-max(1, steps // 10):]
        return float(np.mean(tail)) if tail else float("nan")

    # --- WorldModel ---------------------------------------------------------------------------
    def initial_state(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> None:
        return None

    def step(self, state: Any, obs: np.ndarray, action: np.ndarray,
             rng: np.random.Generator | None = None) -> tuple[np.ndarray, None]:
        o = torch.as_tensor(obs, dtype=torch.float32)
        x = (torch.cat([o, torch.as_tensor(action, dtype=torch.float32)], 1) - self.in_mean) / self.in_std
        with torch.no_grad():
            out = self.net(x.expand(self.ensemble_size, -1, -1))
            if rng is None:
                out = out.mean(0)
            else:
                out = out[torch.as_tensor(rng.integers(0, self.ensemble_size, size=len(o))), torch.arange(len(o))]
            nxt = o + out * self.out_std + self.out_mean
        return nxt.numpy(), None


class MBRL(ModelBasedSAC):
    """MBPO with a monolithic MLP-ensemble world model (``EnsembleDynamics``)."""

    param_constraints = {
        **ModelBasedSAC.param_constraints,
        "ensemble_size": "[1, inf)",
        "model_width": "[1, inf)",
        "model_depth": "[0, inf)",
        "model_lr": "(0, inf)",
        "model_batch_size": "[1, inf)",
        "model_train_steps": "[1, inf)",
        "pretrain_steps": "[1, inf)",
    }

    def __init__(
        self,
        ensemble_size: int = 5,
        model_width: int = 200,
        model_depth: int = 3,
        model_lr: float = 1e-3,
        model_batch_size: int = 256,
        model_train_steps: int = 200,
        pretrain_offline: bool = False,
        pretrain_steps: int = 3000,
        model_update_every: int = LOOP_DEFAULTS["model_update_every"],
        rollout_batch_size: int = LOOP_DEFAULTS["rollout_batch_size"],
        rollout_horizon: int = LOOP_DEFAULTS["rollout_horizon"],
        model_buffer_size: int = LOOP_DEFAULTS["model_buffer_size"],
        real_ratio: float = LOOP_DEFAULTS["real_ratio"],
        sac_learning_rate: float = SAC_DEFAULTS["sac_learning_rate"],
        sac_batch_size: int = SAC_DEFAULTS["sac_batch_size"],
        sac_gamma: float = SAC_DEFAULTS["sac_gamma"],
        sac_tau: float = SAC_DEFAULTS["sac_tau"],
        sac_net_width: int = SAC_DEFAULTS["sac_net_width"],
        sac_learning_starts: int = SAC_DEFAULTS["sac_learning_starts"],
        sac_ent_coef: str = SAC_DEFAULTS["sac_ent_coef"],
        gradient_steps: int = SAC_DEFAULTS["gradient_steps"],
        seed: int = 0,
    ):
        super().__init__(model_update_every, rollout_batch_size, rollout_horizon, model_buffer_size, real_ratio,
                         sac_learning_rate, sac_batch_size, sac_gamma, sac_tau, sac_net_width, sac_learning_starts,
                         sac_ent_coef, gradient_steps, seed)
        self.ensemble_size = ensemble_size
        self.model_width = model_width
        self.model_depth = model_depth
        self.model_lr = model_lr
        self.model_batch_size = model_batch_size
        self.model_train_steps = model_train_steps
        self.pretrain_offline = pretrain_offline
        self.pretrain_steps = pretrain_steps

    def _init_world_model(self, dataset: ModeDataset | None, env: gym.Env) -> EnsembleDynamics:
        wm = EnsembleDynamics(env.observation_space.shape[0], env.action_space.shape[0], self.ensemble_size,
                              self.model_width, self.model_depth, self.model_lr, self.seed)
        self.pretrain_loss_ = None
        if self.pretrain_offline and dataset is not None and dataset.episodes:
            data = stack_transitions(dataset.episodes)
            wm.fit_scalers(*data)
            self.pretrain_loss_ = wm.train(*data, self.pretrain_steps, self.model_batch_size)
        self.train_losses_: list[float] = []
        self.new_data_mse_: list[float] = []
        self._n_trained = 0
        return wm

    def _update_world_model(self, episodes: list[Episode], n_steps: int) -> None:
        obs, act, nxt = stack_transitions(episodes)
        if self._n_trained or self.pretrain_loss_ is not None:
            new = slice(self._n_trained, None)
            self.new_data_mse_.append(self.wm_.mse(obs[new], act[new], nxt[new]))
        self.wm_.fit_scalers(obs, act, nxt)
        self.train_losses_.append(self.wm_.train(obs, act, nxt, self.model_train_steps, self.model_batch_size))
        self._n_trained = len(obs)

    def run_info(self) -> dict[str, Any]:
        return {
            **super().run_info(),
            "ensemble_size": self.ensemble_size,
            "model_width": self.model_width,
            "model_depth": self.model_depth,
            "pretrain_offline": bool(self.pretrain_offline),
            "pretrain_loss": self.pretrain_loss_,
            "model_train_loss": self.train_losses_[-1] if self.train_losses_ else None,
            "model_new_data_mse": [round(v, 5) for v in self.new_data_mse_],
        }
