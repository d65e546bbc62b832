"""mbrl: the monolithic model-based baseline, MBPO with a probabilistic MLP-ensemble world model.

The world model (``EnsembleDynamics``) follows MBPO (Janner et al. 2019) and mbrl-lib's
``GaussianMLP`` and ``mbpo`` configs:

- Members: ``ensemble_size`` (7) MLPs, ``model_depth`` hidden SiLU layers of ``model_width`` units
  (3 x 200: MBPO's width, one layer fewer than its MuJoCo models since the suite's observations
  are small). Each predicts the mean and log-variance of the standardised observation change
  ``(o' - o - mu_d) / sd_d`` from the standardised ``[o, a]``; the loss is the Gaussian negative
  log-likelihood, with L2 weight decay ``model_weight_decay`` on the weight matrices.
- Variance: the log-variance is held between learned soft bounds (``max_logvar`` / ``min_logvar``,
  softplus clamping as in PETS) that the regulariser ``0.01 * (sum max - sum min)`` pulls together.
  The bounds are per member rather than shared, so a member's snapshot is the whole member.
- Hold-out: a fixed ``model_holdout_ratio`` (0.2) of the rows, at most ``model_max_holdout`` (5000,
  MBPO's cap), is never trained on. A row's side depends on (seed, row index) only, because
  with warm starts a split reshuffled each update (MBPO's) would score members on rows they were
  trained on in earlier updates.
- Training: each update draws one bootstrap of the training rows per member and trains in epochs
  over it (each member in its own shuffled order, minibatches of ``model_batch_size``). After each
  epoch every member's hold-out MSE is compared with its best in this update; a gain of more
  than 1% snapshots that member (the first epoch always gains, as in MBPO: the weights an update
  starts from never saw its new rows). Training stops when no member gained for
  ``model_patience`` (5) epochs, after ``model_max_epochs`` (None: no cap, as in MBPO) or after
  ``model_train_steps`` Adam steps, the cap that bounds a run's time; every member then gets its
  snapshot back. The ``n_elites`` (5) members with the lowest hold-out MSE are the elites.
  Updates warm-start from the previous weights and Adam state, as MBPO's do.
- ``step`` with an ``rng`` (the rollouts): each row draws one elite uniformly, only that member
  runs on the row, and ``o'`` is sampled from its Gaussian. ``rng`` None: the mean of the elites'
  means (the prediction the open-loop error metric scores).

Rows reach their member through a loop over the elites with ``index_select``: in a one-off
timing (7 members, 5 elites, 3 x 200, one thread, a quiet machine) a step of B = 400 / 1024 rows
took 2.6 / 5.1 ms, against 3.4 / 7.8 ms for a padded batched matmul, 11.8 / 42 ms for all members
on every row (the previous code's way) and 200 / 510 ms for a per-row weight gather.

In the MBPO loop (``methods.model_based``) ``_update_world_model`` runs every
``model_update_every`` real steps: the scalers are refitted on all real active-env transitions
so far (as MBPO refits its normaliser), then the ensemble trains as above. ``pretrain_offline``
first trains on the offline dataset (all its episodes) the same way, at most ``pretrain_steps``
Adam steps; later updates train on the active-env data only. ``run_info`` records per update the
elites' mean hold-out MSE, the epochs and Adam steps trained, the elites, and
``model_new_data_mse``: the MSE (standardised units) of the elites' mean on the real transitions
that arrived since the previous update, before it trains on them (an out-of-sample one-step error).

Torch runs on one thread in float32; initialisation, the split, the bootstraps and minibatches
come from ``seed``, the rollouts' member choices and noise from the ``rng`` passed to ``step``.

Cost, measured with ``benchmarks/control_perf.py`` (its ``time_learning``, i.e. ``--steps 12000
--methods mbrl --set sac_trainer=sb3 gradient_steps=1 sac_net_width=256``, the code defaults,
and ``--methods --world-models mlp-ensemble``), seed 0, one thread. Each run went side by side
with the previous code (5 deterministic members, 200 Adam steps an update, every member on every
rollout row) on a busy 2-core machine (load 2-5), so only the ratios carry over (the previous
code alone on a quiet machine: 225 s):

- 12,000-step PointMass run, these defaults: 1788 s wall, 888 s CPU, model training 1175 s,
  rollouts 18.7 s; previous code beside it: 1397 s wall, 500 s CPU, 513 s, 43.5 s. Early stopping
  ended 15 of the 45 updates before the 500-step cap (93 epochs at the first update, 14 at the
  last). With a 200-step cap (the previous budget): 596 s wall, model 277 s, rollouts 9.4 s,
  against 537 s, 200 s and 17.3 s.
- 1024 rollouts x 30 steps: ``step`` 132,931 transitions/s against 14,724; fitting on the quick
  dataset 105.5 s (early-stopped, <= 3000 steps) against 39.0 s (1000 steps).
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
from methods.stacked import stacked_forward

_MIN_STD = 1e-6
_IMPROVEMENT = 0.01  # relative hold-out gain that counts as an improvement (MBPO, mbrl-lib)
_BOUND_REG = 0.01  # weight of the log-variance bound regulariser (MBPO, PETS)


class GaussianEnsemble(nn.Module):
    """E independent MLPs with a leading member axis (one ``baddbmm`` a layer) that output the
    mean and the soft-bounded log-variance of a diagonal Gaussian."""

    def __init__(self, n_members: int, n_in: int, n_out: int, width: int, depth: int,
                 generator: torch.Generator | None = None):
        super().__init__()
        self.n_out = n_out
        sizes = [n_in] + [width] * depth + [2 * n_out]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default initialisation
            w, b = torch.empty(n_members, fan_in, fan_out), torch.empty(n_members, 1, fan_out)
            self.weights.append(nn.Parameter(w.uniform_(-bound, bound, generator=generator)))
            self.biases.append(nn.Parameter(b.uniform_(-bound, bound, generator=generator)))
        # MBPO's / mbrl-lib's initial bounds, in standardised units.
        self.max_logvar = nn.Parameter(torch.full((n_members, 1, n_out), 0.5))
        self.min_logvar = nn.Parameter(torch.full((n_members, 1, n_out), -10.0))

    def _bound(self, out: torch.Tensor, max_logvar: torch.Tensor,
               min_logvar: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, logvar = out[..., : self.n_out], out[..., self.n_out :]
        logvar = max_logvar - nn.functional.softplus(max_logvar - logvar)
        return mean, min_logvar + nn.functional.softplus(logvar - min_logvar)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(E, B, n_in) -> mean, log-variance (E, B, n_out)."""
        return self._bound(stacked_forward(self.weights, self.biases, x, nn.functional.silu),
                           self.max_logvar, self.min_logvar)

    def member(self, k: int, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Member ``k`` alone: (B, n_in) -> mean, log-variance (B, n_out)."""
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.addmm(b[k], x, w[k])
            if i < last:
                x = nn.functional.silu(x)
        return self._bound(x, self.max_logvar[k], self.min_logvar[k])


class EnsembleDynamics:
    """``WorldModel``: a ``GaussianEnsemble`` on standardised ``[o, a] -> o' - o``. State is None.

    Fitted attributes: ``elites_`` (member indices, best first), ``holdout_mse_`` ((E,), each
    member's hold-out MSE after the last ``fit``).
    """

    def __init__(self, obs_dim: int, act_dim: int, ensemble_size: int = 7, n_elites: int = 5,
                 width: int = 200, depth: int = 3, lr: float = 1e-3, weight_decay: float = 5e-5,
                 batch_size: int = 256, holdout_ratio: float = 0.2, max_holdout: int = 5000,
                 patience: int = 5, max_epochs: int | None = None, seed: int = 0):
        if not 1 <= n_elites <= ensemble_size:
            raise ValueError(f"n_elites must be in [1, ensemble_size={ensemble_size}], got {n_elites}")
        self.obs_dim, self.act_dim, self.ensemble_size, self.n_elites = obs_dim, act_dim, ensemble_size, n_elites
        self.batch_size, self.holdout_ratio, self.max_holdout = batch_size, holdout_ratio, max_holdout
        self.patience, self.max_epochs, self.seed = patience, max_epochs, seed
        self.net = GaussianEnsemble(ensemble_size, obs_dim + act_dim, obs_dim, width, depth,
                                    torch.Generator().manual_seed(seed))
        rest = [*self.net.biases, self.net.max_logvar, self.net.min_logvar]  # weight decay on weights only
        self.optimizer = torch.optim.Adam([{"params": list(self.net.weights), "weight_decay": weight_decay},
                                           {"params": rest, "weight_decay": 0.0}], lr=lr)
        self.rng = np.random.default_rng([seed, 2])
        self.elites_ = np.arange(n_elites)
        self.holdout_mse_ = np.full(ensemble_size, np.nan)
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

    def holdout_mask(self, n: int) -> np.ndarray:
        """(n,) bool: the rows held out. Row i's draw depends on (seed, i) only, so a growing data
        set keeps every earlier row on its side."""
        if self.holdout_ratio <= 0 or n < 2:
            return np.zeros(n, bool)
        u = np.random.default_rng([self.seed, 3]).random(n)
        held = u < self.holdout_ratio
        held &= np.cumsum(held) <= self.max_holdout
        if not held.any():
            held[np.argmin(u)] = True
        if held.all():
            held[np.argmax(u)] = False
        return held

    def member_mse(self, x: torch.Tensor, y: torch.Tensor) -> np.ndarray:
        """(E,) each member's mean-squared error of its mean on standardised (x, y)."""
        with torch.no_grad():
            mean, _ = self.net(x.expand(self.ensemble_size, -1, -1))
            return ((mean - y) ** 2).mean((1, 2)).numpy().astype(np.float64)

    def mse(self, obs: np.ndarray, act: np.ndarray, nxt: np.ndarray) -> float:
        """Mean-squared error of the elites' mean prediction, in standardised units."""
        x, y = self._data(obs, act, nxt)
        return float(((self._elite_mean(x) - y) ** 2).mean())

    def _loss(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Gaussian NLL (constants dropped), mean per member, summed over members, plus the bound
        regulariser. x: (E, b, n_in), y: (E, b, obs_dim)."""
        mean, logvar = self.net(x)
        nll = (((mean - y) ** 2) * torch.exp(-logvar) + logvar).mean((1, 2)).sum()
        return nll + _BOUND_REG * (self.net.max_logvar.sum() - self.net.min_logvar.sum())

    def fit(self, obs: np.ndarray, act: np.ndarray, nxt: np.ndarray, max_steps: int) -> dict[str, Any]:
        """Train on a hold-out split with per-member early stopping and best-snapshot restore
        (module docstring); at most ``max_steps`` Adam steps. Sets ``elites_``, ``holdout_mse_``.

        Returns ``epochs``, ``steps`` (Adam steps), ``holdout_history`` ((epochs + 1, E): each
        member's hold-out MSE before training and after each epoch), ``train_loss`` (the last
        epoch's mean loss per member) and ``holdout_mse`` (the elites' mean, after the restore).
        """
        x, y = self._data(obs, act, nxt)
        held = self.holdout_mask(len(x))
        train_idx = np.flatnonzero(~held)
        xh, yh = (x[held], y[held]) if held.any() else (x, y)  # no hold-out: score on the training data
        n, E, bs = len(train_idx), self.ensemble_size, self.batch_size
        boot = train_idx[self.rng.integers(0, n, size=(E, n))]  # a bootstrap of the rows per member
        history = [self.member_mse(xh, yh)]
        best = np.full(E, np.inf)  # MBPO: the first epoch always counts, the start weights never saw the new rows
        snapshot = [p.detach().clone() for p in self.net.parameters()]
        epochs = steps = since = 0
        train_loss = float("nan")
        while steps < max_steps and since < self.patience and (self.max_epochs is None or epochs < self.max_epochs):
            order = np.take_along_axis(boot, self.rng.permuted(np.tile(np.arange(n), (E, 1)), axis=1), axis=1)
            losses = []
            for start in range(0, n, bs):
                if steps >= max_steps:
                    break
                idx = torch.as_tensor(order[:, start : start + bs])
                loss = self._loss(x[idx], y[idx])
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                losses.append(loss.item() / E)
                steps += 1
            epochs += 1
            train_loss = float(np.mean(losses))
            score = self.member_mse(xh, yh)
            history.append(score)
            gained = score < (1 - _IMPROVEMENT) * best
            if gained.any():
                best[gained] = score[gained]
                members = torch.as_tensor(np.flatnonzero(gained))
                with torch.no_grad():
                    for snap, p in zip(snapshot, self.net.parameters(), strict=True):
                        snap[members] = p[members]
                since = 0
            else:
                since += 1
        with torch.no_grad():  # every member back to its best weights
            for snap, p in zip(snapshot, self.net.parameters(), strict=True):
                p.copy_(snap)
        self.holdout_mse_ = best
        self.elites_ = np.argsort(best, kind="stable")[: self.n_elites]
        return {"epochs": epochs, "steps": steps, "holdout_history": np.stack(history), "train_loss": train_loss,
                "holdout_mse": float(best[self.elites_].mean())}

    def _elite_mean(self, x: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return torch.stack([self.net.member(int(k), x)[0] for k in self.elites_]).mean(0)

    # --- WorldModel ---------------------------------------------------------------------------
    def initial_state(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> None:
        return None

    def step(self, state: Any, obs: np.ndarray, action: np.ndarray,
             rng: np.random.Generator | None = None) -> tuple[np.ndarray, None]:
        o = torch.as_tensor(obs, dtype=torch.float32)
        x = (torch.cat([o, torch.as_tensor(action, dtype=torch.float32)], 1) - self.in_mean) / self.in_std
        if rng is None:
            out = self._elite_mean(x)
        else:
            members = self.elites_[rng.integers(0, len(self.elites_), size=len(o))]
            noise = torch.as_tensor(rng.standard_normal((len(o), self.obs_dim)), dtype=torch.float32)
            out = torch.empty(len(o), self.obs_dim)
            with torch.no_grad():
                for k in np.unique(members):  # only each row's own member runs on it
                    rows = torch.as_tensor(np.flatnonzero(members == k))
                    mean, logvar = self.net.member(int(k), x.index_select(0, rows))
                    out.index_copy_(0, rows, mean + torch.exp(0.5 * logvar) * noise.index_select(0, rows))
        return (o + out * self.out_std + self.out_mean).numpy(), None


class MBRL(ModelBasedSAC):
    """MBPO with a monolithic probabilistic MLP-ensemble world model (``EnsembleDynamics``)."""

    param_constraints = {
        **ModelBasedSAC.param_constraints,
        "ensemble_size": "[1, inf)",
        "n_elites": "[1, inf)",  # and <= ensemble_size (EnsembleDynamics checks)
        "model_width": "[1, inf)",
        "model_depth": "[0, inf)",
        "model_lr": "(0, inf)",
        "model_weight_decay": "[0, inf)",
        "model_batch_size": "[1, inf)",
        "model_holdout_ratio": "[0, 1)",
        "model_max_holdout": "[1, inf)",
        "model_patience": "[1, inf)",
        "model_max_epochs": ("[1, inf)", None),
        "model_train_steps": "[1, inf)",
        "pretrain_steps": "[1, inf)",
    }

    def __init__(
        self,
        ensemble_size: int = 7,
        n_elites: int = 5,
        model_width: int = 200,
        model_depth: int = 3,
        model_lr: float = 1e-3,
        model_weight_decay: float = 5e-5,
        model_batch_size: int = 256,
        model_holdout_ratio: float = 0.2,
        model_max_holdout: int = 5000,
        model_patience: int = 5,
        model_max_epochs: int | None = None,
        model_train_steps: int = 500,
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
        sac_trainer: str = SAC_DEFAULTS["sac_trainer"],
        seed: int = 0,
    ):
        super().__init__(
            model_update_every=model_update_every, rollout_batch_size=rollout_batch_size,
            rollout_horizon=rollout_horizon, model_buffer_size=model_buffer_size, real_ratio=real_ratio,
            sac_learning_rate=sac_learning_rate, sac_batch_size=sac_batch_size, sac_gamma=sac_gamma, sac_tau=sac_tau,
            sac_net_width=sac_net_width, sac_learning_starts=sac_learning_starts, sac_ent_coef=sac_ent_coef,
            gradient_steps=gradient_steps, sac_trainer=sac_trainer, seed=seed)
        self.ensemble_size = ensemble_size
        self.n_elites = n_elites
        self.model_width = model_width
        self.model_depth = model_depth
        self.model_lr = model_lr
        self.model_weight_decay = model_weight_decay
        self.model_batch_size = model_batch_size
        self.model_holdout_ratio = model_holdout_ratio
        self.model_max_holdout = model_max_holdout
        self.model_patience = model_patience
        self.model_max_epochs = model_max_epochs
        self.model_train_steps = model_train_steps
        self.pretrain_offline = pretrain_offline
        self.pretrain_steps = pretrain_steps

    def make_dynamics(self, obs_dim: int, act_dim: int) -> EnsembleDynamics:
        """An untrained ``EnsembleDynamics`` with this method's hyperparameters."""
        return EnsembleDynamics(obs_dim, act_dim, self.ensemble_size, self.n_elites, self.model_width,
                                self.model_depth, self.model_lr, self.model_weight_decay, self.model_batch_size,
                                self.model_holdout_ratio, self.model_max_holdout, self.model_patience,
                                self.model_max_epochs, self.seed)

    def _init_world_model(self, dataset: ModeDataset | None, env: gym.Env) -> EnsembleDynamics:
        wm = self.make_dynamics(env.observation_space.shape[0], env.action_space.shape[0])
        self.pretrain_fit_: dict[str, Any] | None = None
        if self.pretrain_offline and dataset is not None and dataset.episodes:
            data = stack_transitions(dataset.episodes)
            wm.fit_scalers(*data)
            self.pretrain_fit_ = wm.fit(*data, self.pretrain_steps)
        self.fits_: list[dict[str, Any]] = []
        self.train_losses_: list[float] = []
        self.new_data_mse_: list[float] = []
        self._n_trained = 0
        return wm

    def _update_world_model(self, episodes: list[Episode], n_steps: int) -> None:
        obs, act, nxt = stack_transitions(episodes)
        if self._n_trained or self.pretrain_fit_ is not None:
            new = slice(self._n_trained, None)
            self.new_data_mse_.append(self.wm_.mse(obs[new], act[new], nxt[new]))
        self.wm_.fit_scalers(obs, act, nxt)
        fit = self.wm_.fit(obs, act, nxt, self.model_train_steps)
        self.fits_.append({**fit, "elites": self.wm_.elites_.tolist()})
        self.train_losses_.append(fit["train_loss"])
        self._n_trained = len(obs)

    def data_access(self) -> list[str]:
        return ["offline dataset"] if self.pretrain_offline else []

    def run_info(self) -> dict[str, Any]:
        pre = self.pretrain_fit_
        return {
            **super().run_info(),
            "ensemble_size": self.ensemble_size,
            "n_elites": self.n_elites,
            "model_width": self.model_width,
            "model_depth": self.model_depth,
            "pretrain_offline": bool(self.pretrain_offline),
            "pretrain_loss": pre["train_loss"] if pre else None,
            "pretrain_holdout_mse": round(pre["holdout_mse"], 5) if pre else None,
            "pretrain_epochs": pre["epochs"] if pre else None,
            "model_train_loss": self.train_losses_[-1] if self.train_losses_ else None,
            "model_holdout_mse": [round(f["holdout_mse"], 5) for f in self.fits_],
            "model_epochs": [f["epochs"] for f in self.fits_],
            "model_steps": [f["steps"] for f in self.fits_],
            "model_elites": [f["elites"] for f in self.fits_],
            "model_new_data_mse": [round(v, 5) for v in self.new_data_mse_],
        }
