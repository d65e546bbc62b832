"""Soft Actor-Critic for K seeds at once: every network has a leading seed axis, so one batched
forward, backward and Adam step updates all K agents.

The algorithm is Stable-Baselines3's ``SAC`` (Haarnoja et al. 2018, v2) step for step: a
tanh-squashed Gaussian actor (log-std clipped to [-20, 2]), twin critics with Polyak-averaged
targets, the entropy coefficient learnt towards ``-act_dim`` (or fixed), ReLU MLPs of two hidden
layers initialised as ``nn.Linear`` is; each update optimises the entropy coefficient, then the
critics, then the actor against the updated critics, then moves the targets.

Seeds never mix. Each seed's networks are initialised from its own generator, its minibatches and
its action noise come from its own generators, and the loss of the block is the sum of the seeds'
own mean losses, so the gradient, the Adam moments and the update of seed k's weights are those
of seed k trained alone: a batched matmul (``torch.baddbmm``) multiplies each seed's slice by a
separate matrix product, and Adam is elementwise. On one thread (the trainer always runs on one;
a multi-threaded matmul splits its sums by shape) a seed's weights are bit-identical whether it
trains alone or beside others, which ``tests/test_stacked_sac.py`` checks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from methods.stacked import stacked_forward

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SB3's clipping of the actor's log-std
_TANH_EPS = 1e-6  # SB3's TanhBijector epsilon in log(1 - tanh(u)^2 + eps)


class StackedMLP(nn.Module):
    """``n`` independent ReLU MLPs held as weight tensors with a leading member axis.

    Member i is initialised from ``generators[i]`` as ``nn.Linear`` initialises (uniform in
    +-1/sqrt(fan_in) for weights and biases), so a member's start does not depend on its neighbours.
    """

    def __init__(self, generators: Sequence[torch.Generator], n_in: int, n_out: int, width: int,
                 depth: int = 2):
        super().__init__()
        sizes = [n_in] + [width] * depth + [n_out]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)
            w = torch.stack([torch.empty(fan_in, fan_out).uniform_(-bound, bound, generator=g) for g in generators])
            b = torch.stack([torch.empty(1, fan_out).uniform_(-bound, bound, generator=g) for g in generators])
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(n, B, n_in) -> (n, B, n_out)."""
        return stacked_forward(self.weights, self.biases, x)

    def member(self, i: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``i`` alone on (B, n_in) inputs: one seed's policy at evaluation time."""
        last = len(self.weights) - 1
        for j, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.addmm(b[i], x, w[i])
            if j < last:
                x = torch.relu(x)
        return x


def squash(mean: torch.Tensor, log_std: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised tanh-Gaussian sample and its log-probability summed over action dims."""
    std = log_std.exp()
    u = mean + std * noise
    action = torch.tanh(u)
    log_prob = (-0.5 * noise**2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
    log_prob = log_prob - torch.log(1.0 - action**2 + _TANH_EPS).sum(-1)
    return action, log_prob


class StackedSAC:
    """K SAC agents updated together (module doc). Actions are in [-1, 1] (SB3's scaled space).

    Args:
        seeds: one seed per agent; agent k's initial weights and noise come from ``seeds[k]``.
        obs_dim, act_dim: sizes.
        width: hidden units of both layers of the actor and each critic.
        lr, gamma, tau: Adam learning rate (all networks and the entropy coefficient), discount,
            Polyak coefficient.
        ent_coef: ``"auto"``, ``"auto_<init>"`` (learnt from <init>) or a fixed float.
    """

    def __init__(self, seeds: Sequence[int], obs_dim: int, act_dim: int, width: int = 256, lr: float = 3e-4,
                 gamma: float = 0.99, tau: float = 0.005, ent_coef: str | float = "auto"):
        self.seeds = [int(s) for s in seeds]
        self.k, self.obs_dim, self.act_dim = len(self.seeds), obs_dim, act_dim
        self.gamma, self.tau = gamma, tau
        self.generators = [torch.Generator().manual_seed(s) for s in self.seeds]
        self.actor = StackedMLP(self.generators, obs_dim, 2 * act_dim, width)
        # Two critics per seed: members 2k and 2k + 1 belong to seed k.
        critic_gens = [g for g in self.generators for _ in range(2)]
        self.critic = StackedMLP(critic_gens, obs_dim + act_dim, 1, width)
        self.critic_target = StackedMLP(critic_gens, obs_dim + act_dim, 1, width)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=lr)
        self.target_entropy = -float(act_dim)
        self.learn_alpha = isinstance(ent_coef, str) and ent_coef.startswith("auto")
        init = float(ent_coef.split("_")[1]) if self.learn_alpha and "_" in ent_coef else 1.0
        alpha0 = init if self.learn_alpha else float(ent_coef)
        self.log_alpha = torch.full((self.k,), math.log(alpha0), requires_grad=self.learn_alpha)
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=lr) if self.learn_alpha else None
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        self.n_updates = 0

    # -- acting ------------------------------------------------------------------------------

    def _noise(self, shape: tuple[int, ...]) -> torch.Tensor:
        """(K, *shape) standard normal noise, row k from seed k's generator."""
        return torch.stack([torch.randn(shape, generator=g) for g in self.generators])

    def _policy(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.actor(obs)
        mean, log_std = out[..., : self.act_dim], out[..., self.act_dim:]
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(K, B, obs_dim) -> sampled actions (K, B, act_dim) and their log-probabilities (K, B)."""
        mean, log_std = self._policy(obs)
        return squash(mean, log_std, self._noise(tuple(mean.shape[1:])))

    @torch.no_grad()
    def explore(self, obs: np.ndarray) -> np.ndarray:
        """(K, obs_dim) observations, one per agent -> (K, act_dim) sampled actions."""
        action, _ = self.sample(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(1))
        return action[:, 0].numpy()

    @torch.no_grad()
    def sample_member(self, k: int, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Agent ``k``'s sampled actions for (B, obs_dim) observations, noise from ``rng`` (model
        rollouts: their randomness stays with the seed's rollout generator)."""
        out = self.actor.member(k, torch.as_tensor(np.asarray(obs, dtype=np.float32)))
        mean, log_std = out[:, : self.act_dim], out[:, self.act_dim:].clamp(LOG_STD_MIN, LOG_STD_MAX)
        noise = torch.as_tensor(rng.standard_normal(mean.shape), dtype=torch.float32)
        return torch.tanh(mean + log_std.exp() * noise).numpy()

    @torch.no_grad()
    def act(self, k: int, obs: np.ndarray) -> np.ndarray:
        """Agent ``k``'s deterministic action (tanh of the mean) for one or a batch of observations."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        single = x.ndim == 1
        out = self.actor.member(k, x.reshape(-1, self.obs_dim))
        action = torch.tanh(out[:, : self.act_dim]).numpy()
        return action[0] if single else action

    # -- learning ----------------------------------------------------------------------------

    def _q(self, net: StackedMLP, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(K, B, .) -> (K, 2, B): both critics of each seed."""
        x = torch.cat([obs, action], -1).repeat_interleave(2, dim=0)
        return net(x).view(self.k, 2, -1)

    def update(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor, next_obs: torch.Tensor,
               done: torch.Tensor) -> dict[str, torch.Tensor]:
        """One SAC update of every agent on its own (K, B, .) minibatch (``reward``, ``done``: (K, B)).

        Returns each agent's losses and entropy coefficient, (K,) each. A seed whose loss is not
        finite spoils only its own weights (the sum's gradient is 1 for every seed's term).
        """
        pi, log_prob = self.sample(obs)
        if self.learn_alpha:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy).mean(1))
            self.alpha_optimizer.zero_grad(set_to_none=True)
            alpha_loss.sum().backward()
            self.alpha_optimizer.step()
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            next_pi, next_log_prob = self.sample(next_obs)
            next_q = self._q(self.critic_target, next_obs, next_pi).min(1).values - alpha[:, None] * next_log_prob
            target = reward + (1.0 - done) * self.gamma * next_q
        q = self._q(self.critic, obs, action)
        critic_loss = 0.5 * ((q - target[:, None]) ** 2).mean(2).sum(1)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.sum().backward()
        self.critic_optimizer.step()
        q_pi = self._q(self.critic, obs, pi).min(1).values
        actor_loss = (alpha[:, None] * log_prob - q_pi).mean(1)
        grads = torch.autograd.grad(actor_loss.sum(), self._actor_params)
        for p, g in zip(self._actor_params, grads, strict=True):
            p.grad = g
        self.actor_optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, self.tau)
        self.n_updates += 1
        return {"actor_loss": actor_loss.detach(), "critic_loss": critic_loss.detach(), "alpha": alpha}
