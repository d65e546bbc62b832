"""Stage 3, primitives: one forward model ``f_m(o, a) -> o'`` per mode, as one stacked network.

``StackedMLP`` holds the M per-mode MLPs as weight tensors with a leading mode axis
(``(M, n_in, n_out)`` per layer), so training all primitives is one batched matrix product per
layer (``torch.baddbmm``) on an (M, B, ...) minibatch of B transitions drawn from each mode's
own subset. The loss is the sum of the per-mode losses and Adam is elementwise, so this is
exactly M independent trainings run in lockstep. Evaluation comes in three shapes:
``forward_all`` (every primitive on every transition, for error matrices and labelling),
``forward_stacked`` (training) and ``forward_grouped`` (each row through its own mode's network;
the FSM's step), which sorts rows by mode so the total work equals one monolithic MLP's.

``train_on_partition`` is the stage as the pipeline runs it: fresh primitives on a partition and
their errors on every offline transition (``Primitives``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from methods.stacked import stacked_forward
from methods.swmpo.budget import train_steps

if TYPE_CHECKING:
    from methods.swmpo.features import OfflineData
    from methods.swmpo.method import SWMPO


class StackedMLP(nn.Module):
    """M independent MLPs with ``depth`` hidden ReLU layers of ``width`` units."""

    def __init__(self, n_modes: int, n_in: int, n_out: int, width: int, depth: int):
        super().__init__()
        self.n_modes, self.n_in, self.n_out, self.width, self.depth = n_modes, n_in, n_out, width, depth
        sizes = [n_in] + [width] * depth + [n_out]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default initialisation, per mode
            self.weights.append(nn.Parameter(torch.empty(n_modes, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n_modes, 1, fan_out).uniform_(-bound, bound)))

    def forward_stacked(self, x: torch.Tensor) -> torch.Tensor:
        """(M, B, n_in) -> (M, B, n_out): row block m through primitive m."""
        return stacked_forward(self.weights, self.biases, x)

    def forward_all(self, x: torch.Tensor) -> torch.Tensor:
        """(N, n_in) -> (M, N, n_out): every primitive on every row."""
        return self.forward_stacked(x.unsqueeze(0).expand(self.n_modes, -1, -1))

    def per_mode_layers(self) -> list[tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, ...]]]:
        """Per layer, the (weights, biases) of each mode as views (in-place training shows through)."""
        return [(w.unbind(0), b.unbind(0)) for w, b in zip(self.weights, self.biases, strict=True)]

    def forward_grouped(self, x: torch.Tensor, mode: torch.Tensor,
                        layers: list | None = None) -> torch.Tensor:
        """(N, n_in), (N,) long -> (N, n_out): row i through primitive ``mode[i]``.

        ``layers``: ``per_mode_layers()`` kept by the caller; per-op overhead is what a grouped
        step pays over a monolithic one, so a model stepped many times passes them once made.
        """
        order = torch.argsort(mode, stable=True)
        counts = torch.bincount(mode, minlength=self.n_modes).tolist()
        chunks = torch.split(x.index_select(0, order), counts)
        layers = layers if layers is not None else self.per_mode_layers()
        outs = []
        last = len(layers) - 1
        for m, h in enumerate(chunks):
            if not len(h):
                continue
            for i, (ws, bs) in enumerate(layers):
                h = torch.addmm(bs[m], h, ws[m])
                if i < last:
                    h = torch.relu_(h)
            outs.append(h)
        return torch.empty(len(x), self.n_out, dtype=x.dtype).index_copy_(0, order, torch.cat(outs))


def train_primitives(inputs: np.ndarray, targets: np.ndarray, labels: np.ndarray, n_modes: int,
                     width: int = 128, depth: int = 2, steps: int = 3000, batch_size: int = 256,
                     lr: float = 1e-3, seed: int = 0, net: StackedMLP | None = None) -> StackedMLP:
    """Fit primitive m on the transitions labelled m, all modes at once.

    Args:
        inputs: (N, n_in) standardised ``[o, a]``.
        targets: (N, n_out) standardised observation change.
        labels: (N,) int mode of each transition; a mode without transitions keeps its
            initial weights (callers mask it out).
        n_modes, width, depth: shape of the stack.
        steps, batch_size, lr: Adam budget; each step draws ``batch_size`` rows per mode.
        seed: seeds initialisation and sampling.
        net: continue training this stack instead of a fresh one (refitting after pruning).
    """
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    x = torch.as_tensor(inputs, dtype=torch.float32)
    y = torch.as_tensor(targets, dtype=torch.float32)
    net = net if net is not None else StackedMLP(n_modes, x.shape[1], y.shape[1], width, depth)
    members = [torch.as_tensor(np.flatnonzero(labels == m), dtype=torch.long) for m in range(n_modes)]
    present = torch.tensor([len(ix) > 0 for ix in members])
    sizes = torch.tensor([max(len(ix), 1) for ix in members])
    pool = torch.stack([ix[:1] if len(ix) else torch.zeros(1, dtype=torch.long) for ix in members])
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    for _ in range(steps):
        # One uniform draw per mode and row, scaled to that mode's subset size.
        u = torch.rand(n_modes, batch_size, generator=gen)
        pos = (u * sizes[:, None]).long().clamp_max(sizes[:, None] - 1)
        idx = torch.stack([members[m][pos[m]] if present[m] else pool[m].expand(batch_size)
                           for m in range(n_modes)])
        err = ((net.forward_stacked(x[idx]) - y[idx]) ** 2).mean(dim=(1, 2))
        loss = (err * present).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    net.eval()
    return net


@torch.no_grad()
def transition_errors(net: StackedMLP, inputs: np.ndarray, targets: np.ndarray,
                      chunk: int = 32768, dims: tuple[int, ...] | None = None) -> np.ndarray:
    """(N, M) float64 squared error (mean over the ``dims`` of the change, all when None) of every
    primitive on every transition."""
    x = torch.as_tensor(inputs, dtype=torch.float32)
    y = torch.as_tensor(targets, dtype=torch.float32)
    keep = None if dims is None else torch.as_tensor(dims, dtype=torch.long)
    parts = []
    for i in range(0, len(x), chunk):
        sq = (net.forward_all(x[i : i + chunk]) - y[i : i + chunk]) ** 2
        parts.append((sq if keep is None else sq.index_select(-1, keep)).mean(dim=-1).T)
    return torch.cat(parts).double().numpy()


def error_matrix(errors: np.ndarray, labels: np.ndarray, n_modes: int) -> np.ndarray:
    """(M, M) mean error E[i, j] of primitive j on the transitions labelled i (NaN rows: empty)."""
    out = np.full((n_modes, n_modes), np.nan)
    for i in range(n_modes):
        rows = labels == i
        if rows.any():
            out[i] = errors[rows].mean(axis=0)
    return out


@dataclass
class Primitives:
    """Stage 3's result: primitives and the labels they were trained on.

    Attributes:
        labels: (N,) the mode of each offline transition they were (last) trained on.
        net: the stacked primitives.
        errors: (N, k) the error of every primitive on every offline transition.
        train_steps: Adam steps by phase (``"primitives"``: a fit on a partition;
            ``"refine_per_round"``: a hard-EM round, ``refinement`` module).
    """

    labels: np.ndarray
    net: StackedMLP
    errors: np.ndarray
    train_steps: dict[str, int]

    @property
    def k(self) -> int:
        return self.errors.shape[1]

    @property
    def present(self) -> np.ndarray:
        """(k,) bool: the modes some transition is labelled with."""
        return np.bincount(self.labels, minlength=self.k) > 0

    @property
    def mean_best_error(self) -> float:
        return float(self.errors.min(axis=1).mean())


def train_on_partition(hp: SWMPO, data: OfflineData, labels: np.ndarray, k: int, seed: int) -> Primitives:
    """Fresh primitives trained on the (N,) ``labels`` for ``primitive_epochs``."""
    steps = train_steps(hp, hp.primitive_epochs, len(data), k)
    net = train_primitives(data.x, data.y, labels, k, hp.primitive_width, hp.primitive_depth, steps,
                           hp.batch_size, hp.lr, seed)
    return Primitives(labels, net, transition_errors(net, data.x, data.y, dims=data.std.error_dims),
                      {"primitives": steps})
