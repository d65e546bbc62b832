"""The forward pass shared by the suite's stacked networks (SAC's seed axis, mbrl's ensemble
members, SWMPO's primitives): independent MLPs held as weight tensors with a leading axis."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch


def stacked_forward(weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor,
                    activation: Callable[[torch.Tensor], torch.Tensor] = torch.relu) -> torch.Tensor:
    """(M, B, n_in) -> (M, B, n_out): slice m of ``x`` through network m, one ``torch.baddbmm`` a
    layer (weights (M, fan_in, fan_out), biases (M, 1, fan_out)), ``activation`` between layers."""
    last = len(weights) - 1
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        x = torch.baddbmm(b, x, w)
        if i < last:
            x = activation(x)
    return x
