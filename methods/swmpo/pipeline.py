"""SWMPO's structure learning as the paper's algorithm, top to bottom: ``learn``.

Features: the offline transitions standardised once (``features.OfflineData``).
1. Mode inference: Eq. 1 on the offline transition pairs gives soft modes z; z read from
   transition t - 1 labels transition t (``mode_inference``).
2. Partition: k-means on z, a mode per offline transition (``partition``).
3. Primitives: one forward model per mode, trained on the partition (``primitives``), then hard-EM
   refinement: relabel by the primitives, train on the new labels (``refinement``).
Restart selection: stages 1-3 run from ``n_restarts`` seeds; the restart of lowest score is kept
   (``restarts``).
4. Pruning: spurious short segments of the kept partition merged, with tolerance eps (``pruning``).
5. Synthesis: on the active budget, best-primitive labels, pruned, become the FSM's states and the
   targets of its CART predicate trees (``synthesis``).

A hyperparameter that picks a stage's variant names it in one of the registries below, the paper's
entry first; the other entries go beyond the paper (``SWMPO``'s Args, ``NOTES.md``). Two more
beyond-the-paper steps are counts, 0 or 1 by default: ``history`` (a delay embedding before the
features, ``history`` module) and ``repartition_rounds`` (re-partitions by the primitives' windowed errors
before the refinement, ``residual`` module). Every stage seeds its own generators, so a fixed
``seed`` gives the same result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from bench.episode import Episode, ModeDataset
from methods.swmpo.decoding import StickyChain, state_variances
from methods.swmpo.features import OfflineData
from methods.swmpo.history import embed_dataset
from methods.swmpo.mode_inference import eq1_points
from methods.swmpo.partition import kmeans_partition
from methods.swmpo.primitives import train_on_partition
from methods.swmpo.pruning import Pruned, prune_partition
from methods.swmpo.refinement import by_error, by_likelihood, by_viterbi, refine
from methods.swmpo.residual import repartition, residual_points
from methods.swmpo.restarts import Restart, by_chain_likelihood, by_mean_error, restart_seeds, select_restart
from methods.swmpo.synthesis import Synthesis, active_episodes, all_episodes, synthesise

if TYPE_CHECKING:
    import numpy as np

    from methods.swmpo.method import SWMPO

# partition_input: what stage 2 clusters (a ``partition.PartitionInput``).
PARTITION_INPUTS = {"eq1": eq1_points, "residual": residual_points}
# refine_assign: how a hard-EM round relabels the offline transitions.
REFINE_ASSIGN = {"error": by_error, "likelihood": by_likelihood, "viterbi": by_viterbi}
# restart_select: the score whose lowest restart is kept.
RESTART_SELECT = {"error": by_mean_error, "likelihood": by_chain_likelihood}
# synthesis_data: the episodes stage 5 reads (the offline ones where there are none).
SYNTHESIS_DATA = {"active": active_episodes, "all": all_episodes}


@dataclass
class Learnt:
    """What ``learn`` produced, stage by stage.

    Attributes:
        dataset: the dataset as the stages read it (delay-embedded where ``history`` > 1).
        data: the standardised offline transitions.
        restarts: stages 1-3 from each seed; ``kept`` indexes the one kept and ``scores`` holds
            every restart's ``restart_select`` score.
        pruned: stage 4.
        synthesis_episodes: the ``synthesis_data`` episodes (offline ones first); stage 5 read the
            offline episodes instead where this is empty.
        synthesis: stage 5.
        state_variances, switch_rate: the chain ``decode="viterbi"`` reads: each state's median
            error on the pruned partition, and the given or the synthesis labels' switch rate.
        times: wall seconds per stage, summed over restarts.
    """

    dataset: ModeDataset
    data: OfflineData
    restarts: list[Restart]
    kept: int
    scores: list[float]
    pruned: Pruned
    synthesis_episodes: list[Episode]
    synthesis: Synthesis
    state_variances: np.ndarray
    switch_rate: float
    times: dict[str, float]

    @property
    def best(self) -> Restart:
        return self.restarts[self.kept]


def learn(hp: SWMPO, dataset: ModeDataset) -> Learnt:
    """SWMPO's structure on ``dataset`` (unlabelled), with the hyperparameters of ``hp`` (module doc)."""
    clock = StageClock()
    dataset = embed_dataset(dataset, int(hp.history))
    data = OfflineData.of(dataset.offline, hp.obs_dims, hp.error_dims, int(hp.history))  # features
    chain = StickyChain(hp.switch_rate, hp.viterbi_temperature, data.n_error_dims)
    restarts = []
    for seed in restart_seeds(hp.seed, hp.n_restarts):
        points = PARTITION_INPUTS[hp.partition_input](hp, data, seed)  # 1. soft modes z (Eq. 1)
        clock.lap("mode_inference")
        partition = kmeans_partition(points, hp.n_modes, hp.auto_candidates, dataset.n_modes,  # 2. k-means
                                     data.transitions.starts, seed)
        clock.lap("partition")
        primitives = train_on_partition(hp, data, partition.labels, partition.k, seed)  # 3. primitives
        primitives = repartition(hp, data, primitives, seed)  # repartition_rounds (0: unchanged)
        primitives = refine(hp, data, primitives, seed, REFINE_ASSIGN[hp.refine_assign], chain)  # hard EM
        clock.lap("primitives")
        restarts.append(Restart(points, partition, primitives))
    kept, scores = select_restart(restarts, RESTART_SELECT[hp.restart_select], data.transitions, chain)  # restarts
    best = restarts[kept].primitives
    pruned = prune_partition(best, data.transitions, hp.eps, hp.eps_quantile, hp.prune_max_len)  # 4. pruning
    clock.lap("pruning")
    episodes = SYNTHESIS_DATA[hp.synthesis_data](dataset)
    synthesis = synthesise(best.net, data.std, best.present, pruned.eps, episodes or list(dataset.offline),
                           hp.predicate_features, hp)  # 5. FSM synthesis
    clock.lap("synthesis")
    variances = state_variances(best.errors, pruned.labels, best.k)  # the chain the decoder reads
    return Learnt(dataset, data, restarts, kept, scores, pruned, episodes, synthesis, variances,
                  chain.rate(synthesis.labels), clock.times)


class StageClock:
    """Wall seconds per stage; a stage run again (a restart) adds to its total."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.times[stage] = round(self.times.get(stage, 0.0) + now - self._last, 3)
        self._last = now
