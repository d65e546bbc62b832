"""Labelling a whole recorded episode with a fitted SWMPO model (``SWMPO.predict_modes``).

Three decoders, by what they read:

``"viterbi"`` (default): the FSM read as a hidden Markov model over its states. Emission: the
    state's primitive with Gaussian noise, ``log p_s(t) = -(D / 2) * (e_s(t) / v_s + log v_s)``,
    with ``e_s(t)`` the mean standardised squared error of primitive s on transition t (D dims)
    and ``v_s`` the median in-state error on the offline partition (the median, so that rare
    wall hits and contacts do not inflate it). Transition: stay with probability ``1 - p``,
    switch to each other state with ``p / (S - 1)``, where p is the switch rate of the FSM's own
    synthesis labels on the active budget. ``temperature`` weights the emissions: below 1 it
    discounts dims that repeat one another (PointMass's position and goal vector change by the
    same step as its velocity). Choice, not in the paper, which scores FSM states: hmm decodes
    with Viterbi, and a causal tracker is one step late at every switch. Reading the predicate
    trees as the transition model instead (``(1 - l) [tree says j] + l * sticky``) changed
    nothing measurable (PointMass seeds 0-2: 0.9961 at l = 0.5 and 0.9, toy 0.9998 / 1.0000),
    so the chain stays the simple one.
``"segment"``: the labelling of synthesis: best primitive among the FSM's states, then pruning
    with the fitted eps (the paper's partition step applied to the episode).
``"track"``: the FSM run causally (``fsm.FSM.track``), as a filter.

Measured (quick profile, seeds 0-2, mean Levenshtein accuracy; hmm over 5 seeds: toy 0.9998,
PointMass 0.9954): toy-switching viterbi 1.0000 (temperature 1: 0.9993), segment 0.9993, track
0.9993; PointMass viterbi 0.9961, segment 0.9962, track 0.971.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from methods.swmpo.synthesis import active_labels, mask_errors

DECODERS = ("viterbi", "segment", "track")


@dataclass(frozen=True)
class StickyChain:
    """The chain ``"viterbi"`` reads, as the fit's viterbi refinement and likelihood restart
    selection read it too: ``switch_rate`` given (None: each labelling's own, ``switch_rate``),
    the emission ``temperature``, and the ``n_dims`` each error is the mean over."""

    switch_rate: float | None
    temperature: float
    n_dims: int

    def rate(self, labels: list[np.ndarray]) -> float:
        """The switch probability: the given one, else that of the labelled episodes."""
        return float(self.switch_rate) if self.switch_rate is not None else switch_rate(labels)


def switch_counts(labels: list[np.ndarray]) -> tuple[int, int]:
    """(switches, consecutive pairs) over labelled episodes: pairs whose labels differ, all pairs."""
    switches = sum(int(np.sum(lab[1:] != lab[:-1])) for lab in labels)
    return switches, sum(max(len(lab) - 1, 0) for lab in labels)


def switch_rate(labels: list[np.ndarray], floor: float = 1e-4) -> float:
    """Fraction of consecutive transitions whose labels differ, clipped to [floor, 0.5]."""
    switches, pairs = switch_counts(labels)
    return float(np.clip(switches / max(pairs, 1), floor, 0.5))


def state_variances(errors: np.ndarray, labels: np.ndarray, n_modes: int) -> np.ndarray:
    """(M,) median error of primitive m on the transitions labelled m (1.0 where none)."""
    out = np.ones(n_modes)
    for m in range(n_modes):
        own = errors[labels == m, m]
        if len(own):
            out[m] = max(float(np.median(own)), 1e-12)
    return out


def viterbi(log_lik: np.ndarray, p_switch: float) -> np.ndarray:
    """(T, S) emission log-likelihoods -> (T,) most likely state indices under a sticky chain."""
    n_steps, n_states = log_lik.shape
    if n_steps == 0:
        return np.zeros(0, dtype=np.int64)
    log_a = np.full((n_states, n_states), np.log(p_switch / max(n_states - 1, 1)))
    np.fill_diagonal(log_a, np.log1p(-p_switch) if n_states > 1 else 0.0)
    score = log_lik[0] - np.log(n_states)
    back = np.zeros((n_steps, n_states), dtype=np.int64)
    for t in range(1, n_steps):
        cand = score[:, None] + log_a
        back[t] = cand.argmax(axis=0)
        score = cand.max(axis=0) + log_lik[t]
    path = np.empty(n_steps, dtype=np.int64)
    path[-1] = int(score.argmax())
    for t in range(n_steps - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


def emission_log_lik(errors: np.ndarray, variances: np.ndarray, n_dims: int, temperature: float) -> np.ndarray:
    """(T, M) primitive errors -> (T, M) the chain's emission log-likelihoods (module doc)."""
    return -0.5 * n_dims * temperature * (errors / variances + np.log(variances))


def decode_viterbi(errors: np.ndarray, states: list[int], variances: np.ndarray, p_switch: float,
                   n_dims: int, temperature: float) -> np.ndarray:
    """(T, M) primitive errors of one episode -> (T,) FSM states (ids from ``states``)."""
    cols = np.asarray(states)
    return cols[viterbi(emission_log_lik(errors[:, cols], variances[cols], n_dims, temperature), p_switch)]


def chain_nll(errors: list[np.ndarray], labels: list[np.ndarray], n_states: int, variances: np.ndarray,
              p_switch: float, n_dims: int, temperature: float) -> float:
    """Mean negative log-likelihood per transition of labelled episodes under the sticky chain
    ``decode_viterbi`` reads: each transition's emission under its label, plus -log(1 - p) per
    stay and -log(p / (S - 1)) per switch."""
    steps = sum(len(lab) for lab in labels)
    if steps == 0:
        return 0.0
    emission = sum(float(emission_log_lik(e[np.arange(len(lab)), lab], variances[lab], n_dims, temperature).sum())
                   for e, lab in zip(errors, labels, strict=True))
    transition = 0.0
    if n_states > 1:  # one state: the chain has no choice to pay for
        switches, pairs = switch_counts(labels)
        transition = switches * np.log(p_switch / (n_states - 1)) + (pairs - switches) * np.log1p(-p_switch)
    return float(-(emission + transition) / steps)


def decode_segment(errors: np.ndarray, states: list[int], eps: float, max_len: int | None) -> np.ndarray:
    """(T, M) primitive errors of one episode -> (T,) best primitive among ``states``, pruned."""
    allowed = np.zeros(errors.shape[1], dtype=bool)
    allowed[states] = True
    return active_labels([mask_errors(errors, allowed)], eps, allowed, max_len)[0]
