"""Stage 2 from a monolithic model's residuals (``partition_input="residual"``; choice, not in the paper).

One forward model ``f(o, a) -> o'`` is trained on every offline transition. Where the dynamics
switch, it explains each mode only on average, so its residual ``r_t = y_t - f(x_t)`` on the error
dims carries a mode-specific bias (on salamander, drag and buoyancy in water against contact on
land). A single transition's residual is mostly noise and the gait's phase; its mean over a centred
window of ``window`` transitions within the episode (181 by default; modes there last ~170 steps) is
the bias. The features are that mean of ``[r, |r|]`` per transition (the absolute value keeps a mode
that only widens the residual), each standardised, reduced to ``RESIDUAL_COMPONENTS`` principal
components, then clustered by k-means as the paper clusters z. Unlike Eq. 1's z, a split of the
input space (a gait, a region) leaves no bias for the window to find, since the monolithic model
fits it; a medium that changes the outcome of the same input does.

``repartition_features`` (``repartition_rounds``; choice, not in the paper) reads the same window
over the primitives' log errors once primitives exist: k-means on it re-partitions the transitions
by which primitive explains their neighbourhood best, and the primitives are trained afresh on that.

``residual_points`` and ``repartition`` are these two as the pipeline runs them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from sklearn.decomposition import PCA

from methods.swmpo.budget import train_steps
from methods.swmpo.mode_inference import window_mean
from methods.swmpo.partition import PartitionInput, kmeans_modes
from methods.swmpo.primitives import Primitives, train_on_partition, train_primitives

if TYPE_CHECKING:
    from methods.swmpo.features import OfflineData
    from methods.swmpo.method import SWMPO

RESIDUAL_COMPONENTS = 8  # principal components kept: enough for every env's error dims here


def residual_features(inputs: np.ndarray, targets: np.ndarray, dims: tuple[int, ...] | None,
                      starts: np.ndarray, window: int, width: int, depth: int, steps: int, batch_size: int,
                      lr: float, seed: int) -> np.ndarray:
    """(N, n_in), (N, n_out) standardised transitions -> (N, C) windowed residual features (module doc)."""
    net = train_primitives(inputs, targets, np.zeros(len(inputs), dtype=np.int64), 1, width, depth, steps,
                           batch_size, lr, seed)
    with torch.no_grad():
        pred = net.forward_all(torch.as_tensor(inputs, dtype=torch.float32))[0].double().numpy()
    res = targets - pred
    if dims is not None:
        res = res[:, list(dims)]
    feats = window_mean(np.hstack([res, np.abs(res)]), starts, window, centred=True)
    feats = (feats - feats.mean(axis=0)) / np.maximum(feats.std(axis=0), 1e-9)
    n_comp = min(RESIDUAL_COMPONENTS, feats.shape[1], len(feats))
    return PCA(n_comp, random_state=seed).fit_transform(feats)


def repartition_features(errors: np.ndarray, starts: np.ndarray, window: int) -> np.ndarray:
    """(N, M) primitive errors -> (N, M) centred-window mean log errors, each row less its mean (so
    only how the primitives compare counts, not how hard the neighbourhood is to predict)."""
    feats = window_mean(np.log(errors + 1e-12), starts, window, centred=True)
    return feats - feats.mean(axis=1, keepdims=True)


def residual_points(hp: SWMPO, data: OfflineData, seed: int) -> PartitionInput:
    """Stage 1 with ``partition_input="residual"``: every offline transition's windowed residual
    features are its own point; no Eq. 1 is trained."""
    tr = data.transitions
    points = residual_features(data.x, data.y, data.std.error_dims, tr.starts, int(hp.residual_window),
                               hp.primitive_width, hp.primitive_depth, train_steps(hp, hp.primitive_epochs, len(tr)),
                               hp.batch_size, hp.lr, seed)
    return PartitionInput(points, np.arange(len(tr)), eq1=None, eq1_steps=0)


def repartition(hp: SWMPO, data: OfflineData, primitives: Primitives, seed: int) -> Primitives:
    """``repartition_rounds`` times: k-means on the primitives' windowed log errors gives a new
    partition, and primitives are trained afresh on it (0 rounds: ``primitives`` unchanged)."""
    for _ in range(hp.repartition_rounds):
        feats = repartition_features(primitives.errors, data.transitions.starts, int(hp.residual_window))
        labels, _ = kmeans_modes(feats, primitives.k, seed)
        primitives = train_on_partition(hp, data, labels, primitives.k, seed)
    return primitives
