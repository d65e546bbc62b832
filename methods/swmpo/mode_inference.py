"""Stage 1, mode inference (the paper's Eq. 1): a soft-mode encoder and a predictor, trained jointly.

The encoder ``m(o_{t-1}, a_{t-1}, o_t) -> z`` reads one transition and the predictor
``f(z, o_t, a_t) -> o_{t+1}`` must forecast the *next* one, so z can only help by carrying what
persists from one step to the next: the dynamics regime. Both are MLPs on standardised inputs
(``features.Standardiser``); the encoder reads ``[o_{t-1}, a_{t-1}, o_t - o_{t-1}]``, or, with
``SWMPO(eq1_window=W)`` (choice, not in the paper), the mean of those rows over the W transitions
ending at t - 1 (``window_mean``): a mode that lasts longer than a periodic gait cycle survives the
average, the cycle's phase does not.

Regulariser (choice; the paper gives none): z is a diagonal Gaussian ``N(mu, sigma^2)`` of
``z_dim`` dimensions sampled with the reparameterisation trick and penalised by
``beta * KL(N(mu, sigma^2) || N(0, I))`` (a variational information bottleneck). The noise means
z can carry only a few bits, so it keeps the coarse, persistent regime rather than a detailed
copy of the residual; ``beta`` (default 1e-3, in units of the standardised MSE) sets how few.
The mean ``mu`` is the soft mode clustered in stage 2.

Predictor (choice): by default ``f`` is affine in ``(o_t, a_t)`` with coefficients that are an MLP
of z alone (``predictor="linear"``). A generic MLP of ``[z, o_t, a_t]`` (``predictor="mlp"``)
can read the regime off the observation wherever the mode is a function of the state (in
toy-switching everywhere outside the band between the offline layouts' boundaries), and the
bottleneck then lets z ignore the regime there; on toy-switching k-means on such z matched the
true modes on only 89% of transitions. The affine form cannot do that, so z has to carry it.

Budget: training runs a given number of Adam steps on random minibatches of consecutive
transition pairs (``SWMPO`` derives it from epochs, clipped, so its cost stays bounded).

``eq1_points`` is the stage as the pipeline runs it: z of transition t - 1 is the point that labels
transition t (the paper's ``m(o_{t-1}, a_{t-1}, o_t) = m_t``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from methods.swmpo.budget import train_steps
from methods.swmpo.partition import PartitionInput

if TYPE_CHECKING:
    from methods.swmpo.features import OfflineData
    from methods.swmpo.method import SWMPO


def mlp(n_in: int, n_out: int, width: int, depth: int) -> nn.Sequential:
    """``depth`` hidden ReLU layers of ``width`` units, then a linear output layer."""
    layers: list[nn.Module] = []
    for i in range(depth):
        layers += [nn.Linear(n_in if i == 0 else width, width), nn.ReLU()]
    layers.append(nn.Linear(width if depth else n_in, n_out))
    return nn.Sequential(*layers)


class SoftModeModel(nn.Module):
    """Encoder ``m`` and predictor ``f`` of Eq. 1.

    ``predictor="linear"``: ``f(z, x) = W(z) [x, 1]`` with ``W(z)`` an MLP of z alone, affine in
    ``x = [o_t, a_t]``. ``predictor="mlp"``: an MLP of ``[z, x]``.
    """

    def __init__(self, enc_dim: int, pred_dim: int, out_dim: int, z_dim: int, width: int, depth: int,
                 predictor: str = "linear"):
        super().__init__()
        if predictor not in ("linear", "mlp"):
            raise ValueError(f"predictor must be 'linear' or 'mlp', got {predictor!r}")
        self.z_dim, self.pred_dim, self.out_dim, self.kind = z_dim, pred_dim, out_dim, predictor
        self.encoder = mlp(enc_dim, 2 * z_dim, width, depth)
        if predictor == "linear":
            self.predictor = mlp(z_dim, out_dim * (pred_dim + 1), width, depth)
        else:
            self.predictor = mlp(z_dim + pred_dim, out_dim, width, depth)

    def encode(self, enc_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, enc_dim) -> mean and log-variance of z, each (N, z_dim)."""
        mu, logvar = self.encoder(enc_in).chunk(2, dim=-1)
        return mu, logvar.clamp(-10.0, 5.0)

    def predict(self, z: torch.Tensor, pred_in: torch.Tensor) -> torch.Tensor:
        """(N, z_dim), (N, pred_dim) -> (N, out_dim) standardised observation change."""
        if self.kind == "mlp":
            return self.predictor(torch.cat([z, pred_in], dim=-1))
        w = self.predictor(z).view(-1, self.out_dim, self.pred_dim + 1)
        return torch.einsum("noi,ni->no", w[..., :-1], pred_in) + w[..., -1]


@dataclass
class ModeInferenceResult:
    """The trained Eq. 1 model and its learning curve.

    Attributes:
        model: the trained encoder/predictor.
        initial_mse: prediction MSE (standardised units) on the evaluation pairs before training.
        final_mse: the same after training, with z = mu (no sampling noise).
        prior_mse: after training, with z replaced by the prior mean 0 (no mode information);
            ``final_mse < prior_mse`` shows that z carries the regime.
        curve: (step, mse, kl) every ``steps // 20`` steps.
    """

    model: SoftModeModel
    initial_mse: float
    final_mse: float
    prior_mse: float
    curve: list[tuple[int, float, float]] = field(default_factory=list)


def encoder_inputs(obs_std: np.ndarray, act_std: np.ndarray, delta_std: np.ndarray) -> np.ndarray:
    """(N, 2 obs_dim + act_dim) float32 ``[o_std, a_std, delta_std]`` of each transition."""
    return np.hstack([obs_std, act_std, delta_std]).astype(np.float32)


def window_mean(features: np.ndarray, starts: np.ndarray, window: int, centred: bool = False) -> np.ndarray:
    """(N, D) per-transition rows -> each row's mean over the ``window`` rows ending at it, within
    its episode (fewer at an episode's start; ``starts`` as ``Transitions.starts``); ``centred``:
    over the ``window`` rows centred on it (fewer near either end)."""
    if window <= 1:
        return features
    out = np.empty_like(features)
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        csum = np.cumsum(np.vstack([np.zeros((1, features.shape[1])), features[a:b]]), axis=0)
        row = np.arange(b - a)
        if centred:
            lo, hi = np.maximum(row - window // 2, 0), np.minimum(row + window // 2 + 1, b - a)
        else:
            lo, hi = np.maximum(row + 1 - window, 0), row + 1
        out[a:b] = (csum[hi] - csum[lo]) / (hi - lo)[:, None]
    return out.astype(features.dtype)


@torch.no_grad()
def _pair_mse(model: SoftModeModel, enc: torch.Tensor, pred: torch.Tensor, tgt: torch.Tensor,
              pairs: torch.Tensor, use_z: bool = True) -> float:
    mu, _ = model.encode(enc[pairs])
    z = mu if use_z else torch.zeros_like(mu)
    return float(((model.predict(z, pred[pairs + 1]) - tgt[pairs + 1]) ** 2).mean())


def train_mode_inference(enc_in: np.ndarray, pred_in: np.ndarray, target: np.ndarray, pairs: np.ndarray,
                         z_dim: int = 2, width: int = 128, depth: int = 2, beta: float = 1e-3,
                         predictor: str = "linear",
                         steps: int = 3000, batch_size: int = 256, lr: float = 1e-3, seed: int = 0,
                         eval_size: int = 4096) -> ModeInferenceResult:
    """Solve Eq. 1 by minibatch Adam.

    Args:
        enc_in: (N, enc_dim) encoder input of every transition (``encoder_inputs``).
        pred_in: (N, pred_dim) predictor input ``[o_std, a_std]`` of every transition.
        target: (N, obs_dim) standardised observation change of every transition.
        pairs: (P,) indices i with transitions i, i + 1 consecutive in one episode; the encoder
            reads transition i and the predictor forecasts transition i + 1.
        z_dim, width, depth: soft-mode size and MLP shape.
        predictor: ``"linear"`` (z-conditioned affine) or ``"mlp"``; see ``SoftModeModel``.
        beta: weight of the KL regulariser on z.
        steps, batch_size, lr: the optimisation budget.
        seed: seeds initialisation and minibatch sampling.
        eval_size: pairs (a fixed random subset) on which the reported MSEs are measured.
    """
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    enc, pred, tgt = (torch.as_tensor(a, dtype=torch.float32) for a in (enc_in, pred_in, target))
    pairs_t = torch.as_tensor(pairs, dtype=torch.long)
    model = SoftModeModel(enc.shape[1], pred.shape[1], tgt.shape[1], z_dim, width, depth, predictor)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    eval_pairs = pairs_t[torch.randperm(len(pairs_t), generator=gen)[:eval_size]]
    initial = _pair_mse(model, enc, pred, tgt, eval_pairs)
    curve: list[tuple[int, float, float]] = []
    log_every = max(steps // 20, 1)
    for step in range(steps):
        idx = pairs_t[torch.randint(len(pairs_t), (batch_size,), generator=gen)]
        mu, logvar = model.encode(enc[idx])
        z = mu + torch.exp(0.5 * logvar) * torch.randn(mu.shape, generator=gen)
        mse = ((model.predict(z, pred[idx + 1]) - tgt[idx + 1]) ** 2).mean()
        kl = 0.5 * (mu**2 + logvar.exp() - logvar - 1.0).sum(dim=-1).mean()
        loss = mse + beta * kl
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % log_every == 0 or step == steps - 1:
            curve.append((step, float(mse.detach()), float(kl.detach())))
    model.eval()
    return ModeInferenceResult(
        model=model,
        initial_mse=initial,
        final_mse=_pair_mse(model, enc, pred, tgt, eval_pairs),
        prior_mse=_pair_mse(model, enc, pred, tgt, eval_pairs, use_z=False),
        curve=curve,
    )


@torch.no_grad()
def soft_modes(model: SoftModeModel, enc_in: np.ndarray, chunk: int = 65536) -> np.ndarray:
    """(N, enc_dim) -> (N, z_dim) float64 soft mode ``mu`` of each transition."""
    enc = torch.as_tensor(enc_in, dtype=torch.float32)
    parts = [model.encode(enc[i : i + chunk])[0] for i in range(0, len(enc), chunk)]
    return torch.cat(parts).double().numpy()


def eq1_points(hp: SWMPO, data: OfflineData, seed: int) -> PartitionInput:
    """Stage 1 (the paper's): train Eq. 1 on the offline transition pairs; z of transition t - 1 is
    the point of transition t."""
    std, tr = data.std, data.transitions
    enc = window_mean(encoder_inputs(std.obs_inputs(tr.obs), std.act.transform(tr.act), data.y_id), tr.starts,
                      int(hp.eq1_window))
    pairs = tr.consecutive_pairs()
    steps = train_steps(hp, hp.eq1_epochs, len(pairs))
    eq1 = train_mode_inference(enc, data.x, data.y_id, pairs, z_dim=hp.z_dim, width=hp.eq1_width,
                               depth=hp.eq1_depth, beta=hp.beta, predictor=hp.eq1_predictor, steps=steps,
                               batch_size=hp.batch_size, lr=hp.lr, seed=seed)
    return PartitionInput(soft_modes(eq1.model, enc)[pairs], pairs + 1, eq1, steps)
