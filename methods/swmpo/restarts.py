"""Restarts: stages 1-3 run from ``n_restarts`` seeds, and the one of lowest score is kept.

Scores (``restart_select``; the pipeline's ``RESTART_SELECT``), both unlabelled and
``(primitives, transitions, chain) -> float``:

``"error"`` (``by_mean_error``): the refined primitives' mean best error on the offline
    transitions. A partition that lumps two modes into one primitive leaves that primitive a
    large error.
``"likelihood"`` (``by_chain_likelihood``; choice, not in the paper): the negative log-likelihood
    per transition of the refined offline labels under the chain ``decode="viterbi"`` reads: each
    state's Gaussian emission with its median in-state error as variance, plus the switch cost at
    ``switch_rate`` or the labels' own rate (``decoding.chain_nll``). A split by gait phase pays for
    its many switches and for states whose own errors are spread wide.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bench.episode import Transitions
from methods.swmpo.decoding import StickyChain, chain_nll, state_variances
from methods.swmpo.partition import Partition, PartitionInput
from methods.swmpo.primitives import Primitives

RESTART_STRIDE = 7919  # restart r runs from seed + RESTART_STRIDE * r

Score = Callable[[Primitives, Transitions, StickyChain], float]


@dataclass
class Restart:
    """Stages 1-3 from one seed: stage 1's points, the k-means partition and the refined primitives."""

    points: PartitionInput
    partition: Partition
    primitives: Primitives


def restart_seeds(seed: int, n_restarts: int) -> list[int]:
    return [seed + RESTART_STRIDE * r for r in range(max(int(n_restarts), 1))]


def by_mean_error(primitives: Primitives, tr: Transitions, chain: StickyChain) -> float:
    return primitives.mean_best_error


def by_chain_likelihood(primitives: Primitives, tr: Transitions, chain: StickyChain) -> float:
    labels = tr.split(primitives.labels)
    return chain_nll(tr.split(primitives.errors), labels, int(primitives.present.sum()),
                     state_variances(primitives.errors, primitives.labels, primitives.k), chain.rate(labels),
                     chain.n_dims, chain.temperature)


def select_restart(restarts: list[Restart], score: Score, tr: Transitions,
                   chain: StickyChain) -> tuple[int, list[float]]:
    """The index of the restart of lowest ``score``, and every restart's score."""
    scores = [score(r.primitives, tr, chain) for r in restarts]
    return int(np.argmin(scores)), scores
