"""Stage 4, partition pruning with error tolerance eps.

A labelling of an episode is a sequence of segments (maximal runs of one mode). A segment is
spurious when a neighbouring segment's mode explains it almost as well as the best primitive:
with ``cost_m`` the summed error of primitive m over the segment, the segment is relabelled to
its neighbour n (the cheaper of its left and right neighbours) when

    cost_n <= (1 + eps) * min_m cost_m.

Segments are visited shortest first; a segment whose neighbour changed in the same pass waits
for the next pass; passes repeat until nothing changes. Every relabelling merges the segment
into a neighbour, so the number of segments strictly falls and the loop ends. A genuine segment
of length L stays because its neighbours' costs grow with L times the gap between primitives.

Default eps (choice, after the authors' advice to start from "the error between models"): for
every offline transition, rho = (error of the runner-up primitive) / (error of the best one);
with q the 5% quantile of rho (``quantile``), eps = sqrt(q) - 1, the geometric midpoint between
"as good as the best" (ratio 1) and the separation that 95% of transitions exceed. A first
choice, sqrt(min_ij E[i,j] / E[i,i]) - 1 on the mean error matrix, gave eps = 32 on
toy-switching and 6.9 on PointMass, where pruning then merged true segments (active-variant
labelling accuracy 0.88 and 0.86 against 0.99 and 0.98 at eps ~ 1); the means are dominated by
strongly excited transitions, while pruning has to respect the weakly excited ones.

``prune_partition`` is the stage as the pipeline runs it, on the kept restart's refined labels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from bench.episode import Transitions
    from methods.swmpo.primitives import Primitives


@dataclass
class Pruned:
    """Stage 4: the tolerance and the (N,) pruned offline labels."""

    eps: float
    labels: np.ndarray


def segments(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs of (T,) labels as (start, stop, label), stop exclusive."""
    labels = np.asarray(labels)
    if len(labels) == 0:
        return []
    cuts = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    bounds = np.concatenate([[0], cuts, [len(labels)]])
    return [(int(a), int(b), int(labels[a])) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def prune_labels(labels: np.ndarray, errors: np.ndarray, eps: float,
                 max_len: int | None = None) -> np.ndarray:
    """Relabel spurious short segments of one episode.

    Args:
        labels: (T,) int initial labelling.
        errors: (T, M) error of every primitive on every transition.
        eps: tolerance; 0 merges only segments a neighbour explains as well as the best primitive.
        max_len: if set, only segments of at most this many transitions are candidates.
    Returns:
        (T,) int pruned labels.
    """
    labels = np.asarray(labels, dtype=np.int64).copy()
    cum = np.vstack([np.zeros((1, errors.shape[1])), np.cumsum(errors, axis=0)])
    changed = True
    while changed:
        changed = False
        runs = segments(labels)
        if len(runs) < 2:
            break
        touched = np.zeros(len(runs), dtype=bool)
        for r in sorted(range(len(runs)), key=lambda i: (runs[i][1] - runs[i][0], runs[i][0])):
            start, stop, _ = runs[r]
            if max_len is not None and stop - start > max_len:
                break
            if touched[max(r - 1, 0) : r + 2].any():
                continue
            cost = cum[stop] - cum[start]
            neighbours = [runs[i][2] for i in (r - 1, r + 1) if 0 <= i < len(runs)]
            best_n = min(neighbours, key=lambda m: cost[m])
            if cost[best_n] <= (1.0 + eps) * cost.min():
                labels[start:stop] = best_n
                touched[r] = changed = True
    return labels


def default_eps(errors: np.ndarray, quantile: float = 0.05) -> float:
    """``sqrt(q) - 1`` with q the ``quantile`` of the runner-up / best error ratio (see module doc).

    Args:
        errors: (N, M) error of every primitive on every offline transition (M >= 2; columns of
            primitives without data may be inf and never count as runner-up unless all are).
        quantile: which lower quantile of the ratio sets the tolerance.
    """
    e = np.asarray(errors, dtype=np.float64)
    e = e[:, np.isfinite(e).all(axis=0)]
    if e.shape[1] < 2 or len(e) == 0:
        return 0.0
    best_two = np.sort(e, axis=1)[:, :2]
    rho = best_two[:, 1] / np.maximum(best_two[:, 0], 1e-12)
    return float(max(np.sqrt(np.quantile(rho, quantile)) - 1.0, 0.0))


def prune_partition(primitives: Primitives, tr: Transitions, eps: float | None, quantile: float,
                    max_len: int | None) -> Pruned:
    """Prune each offline episode's labels with ``eps`` (None: ``default_eps`` of the present
    primitives' errors at ``quantile``)."""
    errors = primitives.errors
    eps = float(eps) if eps is not None else default_eps(errors[:, primitives.present], quantile)
    labels = np.concatenate([prune_labels(lab, err, eps, max_len)
                             for lab, err in zip(tr.split(primitives.labels), tr.split(errors), strict=True)])
    return Pruned(eps, labels)
