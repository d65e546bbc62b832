"""Training budgets: every network trains for ``epochs`` passes over its rows, as Adam steps.

The steps are clipped to ``[min_steps, max_steps]`` so fit time stays bounded on big datasets and
tiny (smoke) datasets still get enough steps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from methods.swmpo.method import SWMPO


def train_steps(hp: SWMPO, epochs: float, n_rows: int, n_modes: int = 1) -> int:
    """Adam steps for ``epochs`` passes over ``n_rows`` rows at ``hp.batch_size * n_modes`` rows a
    step (the primitives draw a batch per mode), clipped to ``[hp.min_steps, hp.max_steps]``."""
    steps = int(np.ceil(epochs * n_rows / (hp.batch_size * n_modes)))
    return int(np.clip(steps, hp.min_steps, hp.max_steps))
