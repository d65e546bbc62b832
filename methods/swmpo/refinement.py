"""Stage 3's hard-EM refinement (``refine_rounds``; choice, not in the paper).

Each round relabels every offline transition by the current primitives (an assignment rule) and
continues training them on the new labels; a last relabelling follows the last round. The rounds do
not prune: pruning inside the loop erased toy-switching's genuinely short visits (``NOTES.md``).

Assignment rules (``refine_assign``; the pipeline's ``REFINE_ASSIGN``), all
``(errors, labels, k, transitions, chain) -> labels``:

``"error"`` (``by_error``): the primitive of smallest error.
``"likelihood"`` (``by_likelihood``): the highest Gaussian likelihood, each primitive with its own
    noise variance, the median error on its current transitions: a noisy mode's transitions no
    longer go to whichever cleaner primitive happens to be closer.
``"viterbi"`` (``by_viterbi``): those likelihoods decoded per episode by the sticky chain, whose
    switch rate is the current labels' or the given ``switch_rate`` (``decoding.StickyChain``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from bench.episode import Transitions
from methods.swmpo.budget import train_steps
from methods.swmpo.decoding import StickyChain, decode_viterbi, state_variances
from methods.swmpo.primitives import Primitives, train_primitives, transition_errors
from methods.swmpo.synthesis import label_by_primitives, mask_errors

if TYPE_CHECKING:
    from methods.swmpo.features import OfflineData
    from methods.swmpo.method import SWMPO

Assign = Callable[[np.ndarray, np.ndarray, int, Transitions, StickyChain], np.ndarray]


def present_modes(labels: np.ndarray, k: int) -> np.ndarray:
    return np.bincount(labels, minlength=k) > 0


def by_error(errors: np.ndarray, labels: np.ndarray, k: int, tr: Transitions, chain: StickyChain) -> np.ndarray:
    """(N, k) errors -> (N,) the present primitive of smallest error."""
    return label_by_primitives(errors, present_modes(labels, k))


def by_likelihood(errors: np.ndarray, labels: np.ndarray, k: int, tr: Transitions,
                  chain: StickyChain) -> np.ndarray:
    """(N, k) errors -> (N,) the present primitive of highest likelihood under its own variance."""
    variances = state_variances(errors, labels, k)
    return label_by_primitives(errors / variances + np.log(variances), present_modes(labels, k))


def by_viterbi(errors: np.ndarray, labels: np.ndarray, k: int, tr: Transitions, chain: StickyChain) -> np.ndarray:
    """(N, k) errors -> (N,) those likelihoods decoded per episode by the sticky chain."""
    variances = state_variances(errors, labels, k)
    states, rate = list(np.flatnonzero(present_modes(labels, k))), chain.rate(tr.split(labels))
    return np.concatenate([decode_viterbi(e, states, variances, rate, chain.n_dims, chain.temperature)
                           for e in tr.split(errors)])


def refine(hp: SWMPO, data: OfflineData, primitives: Primitives, seed: int, assign: Assign,
           chain: StickyChain) -> Primitives:
    """``refine_rounds`` rounds of hard EM by ``assign`` (module doc), each ``refine_epochs`` long;
    the errors of primitives left without transitions are masked so they never win."""
    k, labels, net, errors = primitives.k, primitives.labels, primitives.net, primitives.errors
    steps = train_steps(hp, hp.refine_epochs, len(data), k)
    for r in range(hp.refine_rounds):
        labels = assign(errors, labels, k, data.transitions, chain)
        net = train_primitives(data.x, data.y, labels, k, steps=steps, batch_size=hp.batch_size, lr=hp.lr,
                               seed=seed + 1 + r, net=net)
        errors = transition_errors(net, data.x, data.y, dims=data.std.error_dims)
    if hp.refine_rounds:
        labels = assign(errors, labels, k, data.transitions, chain)
    return replace(primitives, labels=labels, net=net, errors=mask_errors(errors, present_modes(labels, k)),
                   train_steps={**primitives.train_steps, "refine_per_round": steps})
