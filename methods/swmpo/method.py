"""The ``swmpo`` suite method: the five stages of SWMPO's structure learning, top to bottom.

``fit(dataset)``:
    1. ``mode_inference``: Eq. 1 on all offline transitions -> soft mode z per transition.
    2. ``partition``: k-means on z -> a mode per offline transition. z read from transition
       t - 1 labels transition t (the paper's ``m(o_{t-1}, a_{t-1}, o_t) = m_t``); the first
       transition of an episode copies the second's label. ``partition_input="residual"``
       (choice, not in the paper) replaces stages 1-2: k-means on a monolithic forward model's
       residuals averaged over ``residual_window`` transitions (``residual`` module).
    3. ``primitives``: one stacked network of per-mode forward models trained on the partition,
       then ``refine_rounds`` rounds of hard EM (choice, not in the paper): relabel every offline
       transition by its best primitive and continue training on the new labels. On PointMass
       k-means on z matched the true modes on 73% of transitions and three rounds raised the
       primitives' labelling to 94%; the rounds relabel without pruning because pruning inside
       the loop erased toy-switching's genuinely short visits and the loop then drifted (with
       pruning in the loop PointMass fell from 0.996 to 0.980, quick seeds 0-2).
       ``refine_assign`` picks how a round relabels (choice, not in the paper): ``"error"`` (the
       smallest error), ``"likelihood"`` (the highest Gaussian likelihood, each primitive with
       its own noise variance, the median error on its current transitions: a noisy mode's
       transitions no longer go to whichever cleaner primitive happens to be closer) or
       ``"viterbi"`` (those likelihoods decoded per episode by a sticky chain whose switch rate
       is the current labels', or ``switch_rate`` where given).
    Stages 1-3 run ``n_restarts`` times from different seeds; the restart whose primitives
    explain the offline transitions best is kept (an unlabelled criterion: a partition that
    lumps two modes into one primitive leaves that primitive a large error), or with
    ``restart_select="likelihood"`` (choice, not in the paper) the one whose refined labels the
    decoder's sticky chain finds most likely.
    ``obs_dims`` restricts what the networks read (not what they predict): on PointMass the
    positions carry no dynamics, and primitives that read them learnt each mode only where the
    offline layouts put it (best-primitive labels on the held-out layout 0.959 -> 0.993).
    ``history`` > 1 (choice, not in the paper; modes task only) runs every stage on a delay
    embedding of the observation, ``[o_t, o_t - o_{t-1}, ...]`` (``history`` module), for envs
    whose observation hides part of the state.
    4. ``pruning``: eps (given, or derived from the errors between primitives) and the
       pruned offline partition, reported in ``run_info``.
    5. ``synthesis``: on ``dataset.active`` (the protocol's unlabelled active-variant budget; the
       offline episodes if it is empty), best-primitive labels, pruned, become the FSM's states
       and the targets of its predicate trees. ``synthesis_data="all"`` (choice, not in the
       paper) synthesises from the offline and active episodes together, so every primitive the
       offline data supports is a state even where the small active budget never visits its mode
       (lidar-racing quick seed 0: no gravel in the 600 active transitions, 789 in the test
       episodes, and test accuracy 0.715 after 0.977 on the active budget).

``predict_modes(episode)`` labels a whole recorded episode with the fitted FSM, by ``decode``
(``decoding`` module: ``"viterbi"`` by default, ``"segment"``, or ``"track"``, the causal run).
Fitting and prediction run torch and BLAS on one thread; with a fixed ``seed`` the predictions
are reproducible.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.episode import Episode, ModeDataset, Transitions
from bench.threads import single_threaded
from methods.base import ModeMethod
from methods.model_based import LOOP_DEFAULTS, ModelBasedSAC
from methods.sac import SAC_DEFAULTS
from methods.swmpo.control import FSMWorldModel
from methods.swmpo.decoding import DECODERS, chain_nll, decode_segment, decode_viterbi, state_variances, switch_rate
from methods.swmpo.features import Standardiser
from methods.swmpo.fsm import FSM, ROLLOUT_FEATURES, PrimitiveModel, predicate_features
from methods.swmpo.history import embed_dataset, embed_episode, embedded_error_dims, embedded_input_dims
from methods.swmpo.mode_inference import (
    ModeInferenceResult,
    encoder_inputs,
    soft_modes,
    train_mode_inference,
    window_mean,
)
from methods.swmpo.partition import choose_n_modes, kmeans_modes
from methods.swmpo.primitives import StackedMLP, error_matrix, train_primitives, transition_errors
from methods.swmpo.pruning import default_eps, prune_labels
from methods.swmpo.render import format_fsm
from methods.swmpo.residual import repartition_features, residual_features
from methods.swmpo.synthesis import active_labels, fit_predicates, label_by_primitives, mask_errors


@dataclass
class Structure:
    """Stages 1-3 from one seed.

    Attributes:
        eq1: the trained Eq. 1 model and its losses (None with ``partition_input="residual"``).
        k: number of modes.
        auto_scores: silhouette per candidate k (``n_modes="auto"``), else None.
        kmeans_labels: (N,) stage-2 partition of the offline transitions.
        labels: (N,) labels after the hard-EM refinement.
        net: the stacked primitives.
        errors: (N, k) offline errors of every primitive, absent modes masked.
    """

    eq1: ModeInferenceResult | None
    k: int
    auto_scores: dict | None
    kmeans_labels: np.ndarray
    labels: np.ndarray
    net: StackedMLP
    errors: np.ndarray

    @property
    def present(self) -> np.ndarray:
        return np.bincount(self.labels, minlength=self.k) > 0

    @property
    def mean_best_error(self) -> float:
        return float(self.errors.min(axis=1).mean())


@dataclass
class Synthesis:
    """Stage 5: the FSM and the pruned best-primitive labels of the episodes it was read from."""

    fsm: FSM
    labels: list[np.ndarray]
    n_transitions: int


REFINE_ASSIGN = ("error", "likelihood", "viterbi")
RESTART_SELECT = ("error", "likelihood")
PARTITION_INPUTS = ("eq1", "residual")
CONTROL_PARAMS = ("resynthesis_every", "control_predicate_features", *LOOP_DEFAULTS, *SAC_DEFAULTS)


class SWMPO(ModeMethod, ModelBasedSAC):
    """Structured world model: soft modes, k-means, neural primitives, pruning, FSM synthesis;
    for ``control``, the MBPO loop with the FSM as world model (``control`` module).

    Args:
        n_modes: number of modes k; None: the dataset's true count; ``"auto"``: the k in
            ``auto_candidates`` of best silhouette on z.
        z_dim: soft-mode dimensions.
        eq1_width, eq1_depth: hidden width / layers of the Eq. 1 encoder and predictor.
        eq1_predictor: ``"linear"`` (z-conditioned affine) or ``"mlp"``.
        beta: weight of the KL regulariser on z (standardised-MSE units).
        eq1_epochs: Eq. 1 budget in passes over the offline transition pairs.
        eq1_window: [beyond the paper] the encoder reads the mean of its input rows over this many transitions
            ending at t - 1 (1: the paper's one transition; choice, ``mode_inference`` module). On
            salamander the partition SWMPO finds switches every ~4.5 steps, half the 8-10 step
            gait cycle (2-2.5 Hz at dt 0.05 s): it splits the cycle's phases, not the media.
        partition_input: [beyond the paper] what stage 2 clusters: ``"eq1"`` (the paper's z) or ``"residual"`` (the
            windowed residuals of one forward model of the primitives' shape trained on all
            offline transitions for ``primitive_epochs``; stage 2 above, ``residual`` module).
            Salamander dev seeds 1000 / 1001: stage-2 agreement with the media 0.854 / 0.822 at a
            121-step window (31: 0.757 / 0.608; 241: 0.868 / 0.842), where the best Eq. 1
            configuration's k-means reaches 0.54-0.73 over its restarts. Dev seeds 1000-1003 (one
            restart, 3 rounds, ``switch_rate=0.01``, ``viterbi_temperature=0.1``): mean test
            accuracy 0.897 at 121, 0.907 at 181, 0.905 at 241; more restarts keep the same
            partition (the residuals barely depend on the seed), 0 or 8 rounds 0.889 / 0.892.
            A mode that changes a gain around a zero-mean state leaves no bias: toy-switching stays
            near chance (0.56 at a 21-step window, the tests' small budget).
        history: [beyond the paper] observations each transition reads (1: the paper's o_t); h > 1 appends the
            h - 1 latest differences ``o_t - o_{t-1}``, ... (``history`` module; modes task only:
            the FSM world model steps on the env's own observation). ``obs_dims`` and
            ``error_dims`` keep indexing the raw observation. three-mode (a 1-D emission of a
            2-D latent) dev seeds 1000-1003 with ``primitive_depth=0``: mean test accuracy 0.744
            at history 3 (0.712 / 0.809 / 0.699 / 0.757); the default 0.434 / 0.524 on 1000 / 1001,
            history 2 0.583 / 0.761, history 4 0.584 / 0.429.
        residual_window: transitions in the centred window of ``partition_input="residual"`` and
            of ``repartition_rounds``.
        repartition_rounds: [beyond the paper] after the primitives on the stage-2 partition, this many times:
            k-means on the centred-window mean of their log errors (``residual`` module) gives a
            new partition and the primitives are trained afresh on it (choice, not in the paper),
            before the hard-EM rounds. Salamander dev seeds 1000-1003 (``partition_input=
            "residual"``, the settings above): mean test accuracy 0.907 -> 0.922 with one round,
            0.918 with two; labelling by the window's best primitive instead of k-means 0.907.
        primitive_width, primitive_depth: hidden width / layers of each primitive.
        primitive_epochs: budget of the primitives on the k-means partition, in passes over the
            offline transitions (each step draws ``batch_size`` rows per mode).
        refine_rounds, refine_epochs: hard-EM rounds after that, and the budget of each. Lidar-racing
            dev seeds 1002 / 1004 (as under ``n_restarts``): 3 rounds 0.936 / 0.908 test accuracy,
            8 rounds 0.956 / 0.922, 15 rounds 0.944 / 0.951.
        refine_assign: [beyond the paper] how each round (and the final offline labelling) assigns transitions to
            primitives: ``"error"``, ``"likelihood"`` or ``"viterbi"`` (stage 3 above).
        min_steps, max_steps: every training budget is ``epochs * N / rows per step`` Adam
            steps clipped to [min_steps, max_steps], so fit time stays bounded on big datasets
            and tiny (smoke) datasets still get enough steps.
        batch_size, lr: minibatch size (per mode for primitives) and Adam learning rate.
        eps: pruning tolerance; None: ``pruning.default_eps`` of the primitives' offline errors.
        eps_quantile: the quantile ``pruning.default_eps`` uses.
        prune_max_len: only segments this short are pruned; None: any length.
        predicate_features: ``"transition"`` or ``"transition+errors"`` (``fsm`` module doc): what the
            modes task's FSM reads on real transitions (``decode="track"``, and the FSM a modes run's
            ``run_info`` shows); the control task's world model reads ``control_predicate_features``.
        tree_max_depth, tree_min_samples_leaf: CART limits of the predicate trees.
        counterfactual_weight: weight of other states' transitions in a state's tree
            (``synthesis`` module doc; 0 is the paper's in-state rows only).
        auto_candidates: the k tried by ``n_modes="auto"``.
        obs_dims: observation dims the networks read (None: all); they predict every dim's
            change. Per env, like hmm's ``obs_dims``: PointMass's positions carry no dynamics.
        error_dims: [beyond the paper] observation dims whose predicted change identifies the mode (None: all, the
            paper): Eq. 1's input and target, and the primitive errors that label, prune, select
            restarts, decode and feed the predicates. The primitives still learn and predict the
            change of every dim, so the FSM stays a full world model. ``"dynamics"``: the env's
            ``dynamics_dims`` (choice, not in the paper; lidar-racing's LiDAR ranges change with
            the track's geometry, which no input carries, and swamped the speed and yaw entries).
            On lidar-racing it pays only with ``obs_dims="dynamics"`` too: with the LiDAR ranges
            as inputs a primitive can tell where on the track it is and fit two surfaces at once
            (gravel with part of mud, offline partition ~0.65 whatever ``refine_assign``); reading
            speed, yaw rate and actions only, dev seeds 1000/1001 reach 0.983/0.982 test accuracy.
        switch_rate: [beyond the paper] the per-step switch probability of the sticky chain that ``refine_assign=
            "viterbi"`` and ``decode="viterbi"`` read; None: estimated from the current labels (the
            refinement) and from the synthesis labels (decoding). A prior on how long modes last
            (choice, not in the paper). On salamander the partition SWMPO finds switches every
            ~4.5 steps (rate 0.21-0.23, quick seeds 7-9), a split by gait phase that explains the
            transitions as well as the medium does (mean best-primitive error 0.075-0.087 vs 0.090
            for primitives trained on the true modes, dev seed 1000); an estimated rate keeps it.
        restart_select: [beyond the paper] which restart is kept: ``"error"`` (lowest mean best-primitive error) or
            ``"likelihood"`` (lowest negative log-likelihood per transition of its refined offline
            labels under the chain ``decode="viterbi"`` reads: each state's Gaussian emission with
            its median in-state error as variance, plus the switch cost at ``switch_rate`` or the
            labels' own rate; ``decoding.chain_nll``). Salamander dev seed 1000 (``eq1_window=10``,
            viterbi refinement, ``switch_rate=0.01``, 6 restarts): the restarts' refined agreement
            with the media is 0.60-0.84 while their mean errors lie within 4% and are lowest for
            the 0.60 one (test accuracy 0.589); the likelihood ranks the six in the order of their
            agreement but one swap and keeps the 0.84 one (test 0.866). A phase split pays for its
            many switches and for states whose own errors are spread wide.
        synthesis_data: [beyond the paper] the episodes stage 5 reads: ``"active"`` (the paper's) or ``"all"`` (the
            offline and active episodes; stage 5 above). Control re-syntheses add to the same.
        decode: how ``predict_modes`` labels a whole episode: ``"viterbi"``, ``"segment"`` or
            ``"track"`` (``decoding`` module doc).
        viterbi_temperature: weight of the emission log-likelihoods of ``"viterbi"`` (the decoder,
            the viterbi refinement and ``restart_select="likelihood"``). Salamander dev seed 1000
            (the ``restart_select`` configuration): at 0.5 the refined labels switch at rate
            0.05-0.13 (the media: 0.006); at 0.1 at 0.010-0.030, the six restarts' refined
            agreement 0.54-0.85 (0.60-0.84 at 0.5), test accuracy 0.877 (0.866).
        n_restarts: stages 1-3 run from this many seeds (``seed + 7919 r``); the restart of lowest
            mean best-primitive error on the offline transitions is kept (``restart_select``). One
            Eq. 1 solution can separate the modes poorly (PointMass quick seed 3: water and ice
            shared a primitive, 0.60 accuracy), and that is visible without labels in the
            primitives' error. On lidar-racing (obs/error dims ``"dynamics"``, 8 restarts, 8
            rounds) the restart of lowest error was also the one of best offline agreement with the
            surfaces on dev seeds 1002 / 1004 (0.917 / 0.900; the other seven 0.59-0.90 /
            0.58-0.75): the failures there are initialisations that hard EM cannot escape, and more
            restarts find a good one.
        resynthesis_every: control only: real steps between re-syntheses of the FSM's predicates
            from the growing active data (0: never; ``control`` module doc).
        control_predicate_features: control only: the predicate features of the world model's FSM,
            at its first synthesis and every re-synthesis, whatever ``predicate_features``. Only
            ``"transition"`` (``fsm.ROLLOUT_FEATURES``): a rollout has (o, a, predicted o') and no
            real next observation to score the other primitives on, so an FSM on
            ``"transition+errors"`` never fires an error predicate in imagination; on
            ``"transition"`` imagined rollouts take every state change tracking the real episodes
            takes (PointMass quick data, seeds 0-4; ``fsm`` module doc, with what remains). The
            control run's ``run_info`` shows this FSM.
        model_update_every, rollout_batch_size, rollout_horizon, model_buffer_size, real_ratio:
            control only: the MBPO loop's (``methods.model_based``), as for ``mbrl``.
        sac_*, gradient_steps: control only: the SAC hyperparameters every control method shares
            (``methods.sac``).
        seed: seeds every stage.
    """

    # The paper's value of each hyperparameter whose other values go beyond it (marked so in Args):
    # the code defaults and the YAML's default and env entries keep these; presets may not.
    paper_values = {"eq1_window": 1, "partition_input": "eq1", "history": 1, "repartition_rounds": 0,
                    "refine_assign": "error", "error_dims": None, "switch_rate": None, "restart_select": "error",
                    "synthesis_data": "active"}
    # history: a modes-task choice; a control run keeps the env's own observation (and ignores it).
    task_params = {"control": CONTROL_PARAMS, "modes": ("history",)}
    param_constraints = {
        **ModelBasedSAC.param_constraints,
        "n_modes": (None, {"auto"}, "[1, inf)"),
        "z_dim": "[1, inf)",
        "eq1_width": "[1, inf)",
        "eq1_depth": "[0, inf)",
        "eq1_predictor": {"linear", "mlp"},
        "beta": "[0, inf)",
        "eq1_epochs": "(0, inf)",
        "eq1_window": "[1, inf)",
        "partition_input": set(PARTITION_INPUTS),
        "residual_window": "[1, inf)",
        "repartition_rounds": "[0, inf)",
        "history": "[1, inf)",
        "primitive_width": "[1, inf)",
        "primitive_depth": "[0, inf)",
        "primitive_epochs": "(0, inf)",
        "refine_rounds": "[0, inf)",
        "refine_epochs": "(0, inf)",
        "refine_assign": set(REFINE_ASSIGN),
        "min_steps": "[1, inf)",
        "max_steps": "[1, inf)",
        "batch_size": "[1, inf)",
        "lr": "(0, inf)",
        "eps": (None, "[0, inf)"),
        "eps_quantile": "[0, 1]",
        "prune_max_len": (None, "[1, inf)"),
        "predicate_features": {"transition", "transition+errors"},
        "tree_max_depth": (None, "[1, inf)"),
        "tree_min_samples_leaf": "[1, inf)",
        "counterfactual_weight": "[0, inf)",
        "decode": set(DECODERS),
        "viterbi_temperature": "(0, inf)",
        "n_restarts": "[1, inf)",
        "switch_rate": (None, "(0, 0.5]"),
        "restart_select": set(RESTART_SELECT),
        "synthesis_data": {"active", "all"},
        "resynthesis_every": "[0, inf)",
        "control_predicate_features": set(ROLLOUT_FEATURES),
    }

    def __init__(
        self,
        n_modes: int | str | None = None,
        z_dim: int = 2,
        eq1_width: int = 128,
        eq1_depth: int = 2,
        eq1_predictor: str = "linear",
        beta: float = 1e-3,
        eq1_epochs: float = 60.0,
        eq1_window: int = 1,
        partition_input: str = "eq1",
        residual_window: int = 181,
        repartition_rounds: int = 0,
        history: int = 1,
        primitive_width: int = 128,
        primitive_depth: int = 2,
        primitive_epochs: float = 40.0,
        refine_rounds: int = 3,
        refine_epochs: float = 15.0,
        refine_assign: str = "error",
        min_steps: int = 300,
        max_steps: int = 8000,
        batch_size: int = 256,
        lr: float = 1e-3,
        eps: float | None = None,
        eps_quantile: float = 0.05,
        prune_max_len: int | None = None,
        predicate_features: str = "transition+errors",
        tree_max_depth: int | None = 4,
        tree_min_samples_leaf: int = 10,
        counterfactual_weight: float = 0.3,
        auto_candidates: tuple[int, ...] = (2, 3, 4, 5, 6),
        obs_dims: list | None = None,
        error_dims: list | None = None,
        decode: str = "viterbi",
        viterbi_temperature: float = 0.5,
        n_restarts: int = 3,
        switch_rate: float | None = None,
        restart_select: str = "error",
        synthesis_data: str = "active",
        resynthesis_every: int = 1000,
        control_predicate_features: str = "transition",
        model_update_every: int = LOOP_DEFAULTS["model_update_every"],
        rollout_batch_size: int = LOOP_DEFAULTS["rollout_batch_size"],
        rollout_horizon: int = LOOP_DEFAULTS["rollout_horizon"],
        model_buffer_size: int = LOOP_DEFAULTS["model_buffer_size"],
        real_ratio: float = LOOP_DEFAULTS["real_ratio"],
        sac_learning_rate: float = SAC_DEFAULTS["sac_learning_rate"],
        sac_batch_size: int = SAC_DEFAULTS["sac_batch_size"],
        sac_gamma: float = SAC_DEFAULTS["sac_gamma"],
        sac_tau: float = SAC_DEFAULTS["sac_tau"],
        sac_net_width: int = SAC_DEFAULTS["sac_net_width"],
        sac_learning_starts: int = SAC_DEFAULTS["sac_learning_starts"],
        sac_ent_coef: str = SAC_DEFAULTS["sac_ent_coef"],
        gradient_steps: int = SAC_DEFAULTS["gradient_steps"],
        sac_trainer: str = SAC_DEFAULTS["sac_trainer"],
        seed: int = 0,
    ):
        ModelBasedSAC.__init__(self, model_update_every, rollout_batch_size, rollout_horizon, model_buffer_size,
                               real_ratio, sac_learning_rate, sac_batch_size, sac_gamma, sac_tau, sac_net_width,
                               sac_learning_starts, sac_ent_coef, gradient_steps, sac_trainer, seed)
        self.resynthesis_every = resynthesis_every
        self.control_predicate_features = control_predicate_features
        self.n_restarts = n_restarts
        self.switch_rate = switch_rate
        self.restart_select = restart_select
        self.synthesis_data = synthesis_data
        self.obs_dims = obs_dims
        self.error_dims = error_dims
        self.decode = decode
        self.viterbi_temperature = viterbi_temperature
        self.n_modes = n_modes
        self.z_dim = z_dim
        self.eq1_width = eq1_width
        self.eq1_depth = eq1_depth
        self.eq1_predictor = eq1_predictor
        self.beta = beta
        self.eq1_epochs = eq1_epochs
        self.eq1_window = eq1_window
        self.partition_input = partition_input
        self.residual_window = residual_window
        self.repartition_rounds = repartition_rounds
        self.history = history
        self.primitive_width = primitive_width
        self.primitive_depth = primitive_depth
        self.primitive_epochs = primitive_epochs
        self.refine_rounds = refine_rounds
        self.refine_epochs = refine_epochs
        self.refine_assign = refine_assign
        self.min_steps = min_steps
        self.max_steps = max_steps
        self.batch_size = batch_size
        self.lr = lr
        self.eps = eps
        self.eps_quantile = eps_quantile
        self.prune_max_len = prune_max_len
        self.predicate_features = predicate_features
        self.tree_max_depth = tree_max_depth
        self.tree_min_samples_leaf = tree_min_samples_leaf
        self.counterfactual_weight = counterfactual_weight
        self.auto_candidates = auto_candidates
        self.seed = seed

    # -- fitting ---------------------------------------------------------------------------

    def _steps(self, epochs: float, n_rows: int, n_modes: int) -> int:
        """Adam steps for ``epochs`` passes over ``n_rows`` rows at ``batch_size * n_modes`` a step."""
        steps = int(np.ceil(epochs * n_rows / (self.batch_size * n_modes)))
        return int(np.clip(steps, self.min_steps, self.max_steps))

    def _structure(self, dataset: ModeDataset, off: Transitions, x: np.ndarray, y: np.ndarray, y_id: np.ndarray,
                   enc: np.ndarray, pairs: np.ndarray, seed: int, lap: Callable[[str], None]) -> Structure:
        """Stages 1-3 from one seed: Eq. 1 (or the residual features), k-means, primitives with
        hard-EM refinement."""
        # 1. Eq. 1: z of transition t - 1 labels transition t; or a residual feature per transition
        eq1 = None
        if self.partition_input == "residual":
            z = residual_features(x, y, self.standardiser_.error_dims, off.starts, int(self.residual_window),
                                  self.primitive_width, self.primitive_depth,
                                  self._steps(self.primitive_epochs, len(off), 1), self.batch_size, self.lr, seed)
        else:
            eq1 = train_mode_inference(enc, x, y_id, pairs, z_dim=self.z_dim, width=self.eq1_width,
                                       depth=self.eq1_depth, beta=self.beta, predictor=self.eq1_predictor,
                                       steps=self._steps(self.eq1_epochs, len(pairs), 1),
                                       batch_size=self.batch_size, lr=self.lr, seed=seed)
            z = soft_modes(eq1.model, enc)[pairs]
        lap("mode_inference")

        # 2. k-means
        auto_scores = None
        if self.n_modes == "auto":
            k, auto_scores = choose_n_modes(z, self.auto_candidates, seed)
        else:
            k = self._resolved_n_modes(dataset)
        cluster, _ = kmeans_modes(z, k, seed)
        if eq1 is None:
            labels = cluster.astype(np.int64)
        else:
            labels = np.zeros(len(off), dtype=np.int64)
            labels[pairs + 1] = cluster
            firsts = off.starts[:-1]
            labels[firsts] = labels[np.minimum(firsts + 1, off.starts[1:] - 1)]
        kmeans_labels = labels.copy()
        lap("partition")

        # 3. primitives (afresh after each repartition round), then hard-EM refinement
        dims = self.standardiser_.error_dims

        def fresh(labels: np.ndarray) -> tuple[StackedMLP, np.ndarray]:
            net = train_primitives(x, y, labels, k, self.primitive_width, self.primitive_depth,
                                   self._steps(self.primitive_epochs, len(off), k), self.batch_size, self.lr, seed)
            return net, transition_errors(net, x, y, dims=dims)

        net, errors = fresh(labels)
        for _ in range(self.repartition_rounds):
            labels, _ = kmeans_modes(repartition_features(errors, off.starts, int(self.residual_window)), k, seed)
            net, errors = fresh(labels)
        for r in range(self.refine_rounds):
            labels = self._assign(errors, labels, k, off, y_id.shape[1])
            net = train_primitives(x, y, labels, k, steps=self._steps(self.refine_epochs, len(off), k),
                                   batch_size=self.batch_size, lr=self.lr, seed=seed + 1 + r, net=net)
            errors = transition_errors(net, x, y, dims=dims)
        if self.refine_rounds:
            labels = self._assign(errors, labels, k, off, y_id.shape[1])
        present = np.bincount(labels, minlength=k) > 0
        errors = mask_errors(errors, present)  # a primitive without data never wins
        lap("primitives")
        return Structure(eq1, k, auto_scores, kmeans_labels, labels, net, errors)

    def _assign(self, errors: np.ndarray, labels: np.ndarray, k: int, off: Transitions, n_dims: int) -> np.ndarray:
        """A hard-EM round's new labels from the primitives' errors, by ``refine_assign``."""
        present = np.bincount(labels, minlength=k) > 0
        if self.refine_assign == "error":
            return label_by_primitives(errors, present)
        variances = state_variances(errors, labels, k)
        if self.refine_assign == "likelihood":
            return label_by_primitives(errors / variances + np.log(variances), present)
        states, rate = list(np.flatnonzero(present)), self._switch_rate(off.split(labels))
        return np.concatenate([decode_viterbi(e, states, variances, rate, n_dims, self.viterbi_temperature)
                               for e in off.split(errors)])

    def _chain_score(self, run: Structure, off: Transitions, n_dims: int) -> float:
        """A restart's refined labels' negative log-likelihood per transition under the sticky chain
        the Viterbi decoder reads (``restart_select="likelihood"``)."""
        labels = off.split(run.labels)
        return chain_nll(off.split(run.errors), labels, int(run.present.sum()),
                         state_variances(run.errors, run.labels, run.k), self._switch_rate(labels), n_dims,
                         self.viterbi_temperature)

    def _switch_rate(self, labels: list[np.ndarray]) -> float:
        """The sticky chain's switch probability: ``switch_rate`` if given, else the labels' own."""
        return float(self.switch_rate) if self.switch_rate is not None else switch_rate(labels)

    def _synthesis_base(self, dataset: ModeDataset) -> list[Episode]:
        """The unlabelled episodes stage 5 reads by ``synthesis_data`` (offline ones first)."""
        return (list(dataset.offline) if self.synthesis_data == "all" else []) + list(dataset.active)

    def synthesise(self, episodes: Sequence[Episode], features: str | None = None) -> Synthesis:
        """Stage 5 on ``episodes`` (unlabelled): best-primitive labels, pruned with the fitted eps,
        become the FSM's states and the targets of its predicate trees, read on ``features`` (one
        of ``FEATURE_SETS``; None: ``predicate_features``). The labels do not depend on
        ``features``, so the FSM's states do not either."""
        features = self.predicate_features if features is None else features
        tr = Transitions.of(episodes)
        model = PrimitiveModel(self.primitives_, self.standardiser_)
        obs, act, nxt = (torch.as_tensor(a, dtype=torch.float32) for a in (tr.obs, tr.act, tr.nxt))
        errors = transition_errors(self.primitives_, self.standardiser_.inputs(tr.obs, tr.act),
                                   self.standardiser_.target(tr.obs, tr.nxt), dims=self.standardiser_.error_dims)
        labels = active_labels(tr.split(mask_errors(errors, self.present_)), self.eps_, self.present_,
                               self.prune_max_len)
        feats = predicate_features(model, features, obs, act, nxt).numpy()
        trees = fit_predicates(tr.split(feats), labels, self.tree_max_depth, self.tree_min_samples_leaf,
                               self.counterfactual_weight, self.seed)
        fsm = FSM(self.primitives_, self.standardiser_, sorted(trees), trees, features)
        return Synthesis(fsm, labels, len(tr))

    def fit(self, dataset: ModeDataset) -> SWMPO:
        with single_threaded():
            return self._fit(embed_dataset(dataset, int(self.history)))

    def _fit(self, dataset: ModeDataset) -> SWMPO:
        if self.decode not in DECODERS:
            raise ValueError(f"decode must be one of {DECODERS}, got {self.decode!r}")
        times: dict[str, float] = {}
        clock = time.perf_counter()

        def lap(stage: str) -> None:  # restarts add up per stage
            nonlocal clock
            now = time.perf_counter()
            times[stage] = round(times.get(stage, 0.0) + now - clock, 3)
            clock = now

        off = Transitions.of(dataset.offline)
        raw_dim, h = off.obs.shape[1] // int(self.history), int(self.history)
        std = Standardiser.fit(off.obs, off.act, off.nxt, embedded_input_dims(self.obs_dims, raw_dim, h),
                               embedded_error_dims(self.error_dims, raw_dim, h))
        self.standardiser_ = std
        x, y = std.inputs(off.obs, off.act), std.target(off.obs, off.nxt)
        y_id = std.error_part(y)  # what identifies the mode (Eq. 1's input and target)
        enc = window_mean(encoder_inputs(std.obs_inputs(off.obs), std.act.transform(off.act), y_id), off.starts,
                          int(self.eq1_window))
        pairs = off.consecutive_pairs()

        # Stages 1-3 from n_restarts seeds; the restart of lowest score (restart_select) is kept.
        runs = [self._structure(dataset, off, x, y, y_id, enc, pairs, self.seed + 7919 * r, lap)
                for r in range(max(int(self.n_restarts), 1))]
        restart_errors = [run.mean_best_error for run in runs]
        restart_scores = restart_errors if self.restart_select == "error" else \
            [self._chain_score(run, off, y_id.shape[1]) for run in runs]
        kept = int(np.argmin(restart_scores))
        best = runs[kept]
        k, labels, errors, present = best.k, best.labels, best.errors, best.present

        # 4. pruning
        emat = error_matrix(errors, labels, k)
        eps = float(self.eps) if self.eps is not None else default_eps(errors[:, present], self.eps_quantile)
        pruned = np.concatenate([prune_labels(lab, err, eps, self.prune_max_len)
                                 for lab, err in zip(off.split(labels), off.split(errors), strict=True)])
        lap("pruning")

        # 5. synthesis on the synthesis_data episodes (the offline ones if there are none)
        self.n_modes_, self.eps_, self.present_ = k, eps, present
        self.primitives_ = best.net
        base = self._synthesis_base(dataset)
        synthesis = self.synthesise(base or list(dataset.offline))
        self.fsm_ = synthesis.fsm
        lap("synthesis")

        self.stage_labels_ = {"offline": {"kmeans": best.kmeans_labels, "refined": labels, "pruned": pruned},
                              "active": {}}
        n_off = len(base) - len(dataset.active)  # the base's offline episodes come first
        if n_off:
            self.stage_labels_["offline"]["synthesis"] = np.concatenate(synthesis.labels[:n_off])
        if synthesis.labels[n_off:]:
            self.stage_labels_["active"]["synthesis"] = np.concatenate(synthesis.labels[n_off:])
        # What the decoders read (``decoding`` module).
        self.state_variances_ = state_variances(errors, pruned, k)
        self.switch_rate_ = self._switch_rate(synthesis.labels)
        self.fit_times_ = times
        self.error_matrix_ = emat
        eq1 = best.eq1
        self.info_ = {
            "n_modes": k,
            "auto_silhouette": best.auto_scores,
            "restart_errors": restart_errors,
            "restart_scores": restart_scores,
            "restart_kept": kept,
            "eps": eps,
            "eps_source": "given" if self.eps is not None else
            f"sqrt(q{self.eps_quantile:g}(runner-up / best primitive error)) - 1",
            "n_offline_transitions": len(off),
            "train_steps": {"eq1": self._steps(self.eq1_epochs, len(pairs), 1) if eq1 is not None else 0,
                            "primitives": self._steps(self.primitive_epochs, len(off), k),
                            "refine_per_round": self._steps(self.refine_epochs, len(off), k)},
            "n_active_episodes": len(dataset.active),
            "n_active_transitions": sum(len(ep) for ep in dataset.active),
            "n_synthesis_transitions": synthesis.n_transitions,
            "eq1": {"initial_mse": eq1.initial_mse, "final_mse": eq1.final_mse, "prior_mse": eq1.prior_mse}
            if eq1 is not None else None,
            "kmeans_sizes": np.bincount(best.kmeans_labels, minlength=k).tolist(),
            "mode_sizes": np.bincount(pruned, minlength=k).tolist(),
            "kmeans_agreement_with_final": float(np.mean(best.kmeans_labels == pruned)),
            "primitive_errors": [None if np.isnan(v) else float(v) for v in np.diag(emat)],
            "error_matrix": [[None if np.isnan(v) else float(v) for v in row] for row in emat],
            "synthesis_mode_sizes": np.bincount(np.concatenate(synthesis.labels), minlength=k).tolist(),
            "state_variances": self.state_variances_.tolist(),
            "switch_rate": self.switch_rate_,
        }
        return self

    # -- prediction ------------------------------------------------------------------------

    def predict_modes(self, episode: Episode) -> np.ndarray:
        obs, act, nxt = embed_episode(episode, int(self.history)).transitions()
        if len(act) == 0:
            return np.zeros(0, dtype=np.int64)
        with single_threaded():
            if self.decode == "track":
                return self.fsm_.track(obs, act, nxt)
            with torch.no_grad():
                err = self.fsm_.errors(*(torch.as_tensor(np.asarray(v), dtype=torch.float32)
                                         for v in (obs, act, nxt))).double().numpy()
        if self.decode == "segment":
            return decode_segment(err, self.fsm_.states, self.eps_, self.prune_max_len)
        return decode_viterbi(err, self.fsm_.states, self.state_variances_, self.switch_rate_,
                              self.fsm_.model.n_error_dims, self.viterbi_temperature)

    def stage_labels(self) -> dict[str, dict[str, np.ndarray]]:
        return self.stage_labels_

    # -- control (the MBPO loop's hooks) --------------------------------------------------------

    def _init_world_model(self, dataset: ModeDataset, env: Any) -> FSMWorldModel:
        """The FSM of the modes stages, fitted on the offline data only, its predicates synthesised
        on ``control_predicate_features`` (what a rollout has; ``control`` module doc) from the
        same episodes as the modes task's FSM."""
        if int(self.history) > 1:
            raise ValueError("swmpo history > 1 is for the modes task: the FSM world model steps on the "
                             "env's own observation")
        self.fit(dataset)
        self.synthesis_base_ = self._synthesis_base(dataset)
        if self.fsm_.features != self.control_predicate_features:
            with single_threaded():
                self.fsm_ = self.synthesise(self.synthesis_base_ or list(dataset.offline),
                                            self.control_predicate_features).fsm
        self.resyntheses_: list[dict[str, Any]] = []
        return FSMWorldModel(self.fsm_)

    def _update_world_model(self, episodes: list[Episode], n_steps: int) -> None:
        """Re-synthesise the predicates on schedule; the primitives stay as fitted offline."""
        last = self.resyntheses_[-1]["step"] if self.resyntheses_ else 0
        if not self.resynthesis_every or n_steps - last < self.resynthesis_every:
            return
        usable = [ep for ep in episodes if len(ep) >= 2]
        with single_threaded():
            synthesis = self.synthesise(self.synthesis_base_ + usable, self.control_predicate_features)
        self.fsm_ = self.wm_.fsm = synthesis.fsm
        self.resyntheses_.append({"step": n_steps, "n_transitions": synthesis.n_transitions,
                                  "n_states": len(synthesis.fsm.states),
                                  "n_tree_nodes": synthesis.fsm.n_tree_nodes()})

    def data_access(self) -> list[str]:
        """Control: the primitives are fitted on the offline dataset and the FSM synthesised from
        the active budget (plus the run's own real episodes)."""
        return ["offline dataset", "active budget"]

    def run_info(self) -> dict[str, Any]:
        fsm_json = self.fsm_.to_json()
        info = {
            **self.info_,
            "fsm_size": {k: fsm_json[k] for k in ("n_states", "n_transitions", "n_tree_nodes")},
            "fit_times_s": dict(self.fit_times_),
            "fsm": fsm_json,
        }
        if hasattr(self, "sac_updates_"):  # a control run
            info.update({**ModelBasedSAC.run_info(self), "resyntheses": self.resyntheses_})
        return info

    @staticmethod
    def describe_run(info: dict[str, Any]) -> str:
        """Text for ``bench show``: the FSM, its size, eps, primitive errors and stage times."""
        lines = []
        if "fsm" in info:
            lines.append(format_fsm(info["fsm"]))
        for key in ("eps", "primitive_errors", "fit_times_s"):
            if key in info:
                lines.append(f"{key}: {info[key]}")
        return "\n".join(lines)

    # -- persistence -----------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write the fitted model to one file (``torch.save`` of tensors and plain containers)."""
        net = self.fsm_.primitives
        torch.save({
            "params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.get_params().items()},
            "primitives_shape": [net.n_modes, net.n_in, net.n_out, net.width, net.depth],
            "primitives": net.state_dict(),
            "standardiser": self.fsm_.standardiser.to_dict(),
            "fsm": self.fsm_.to_json(),
            "info": self.info_,
            "fit_times": self.fit_times_,
            "error_matrix": self.error_matrix_.tolist(),
            "eps": self.eps_,
            "present": self.present_.tolist(),
        }, path)

    @classmethod
    def load(cls, path: str | Path) -> SWMPO:
        blob = torch.load(path, weights_only=True)
        params = dict(blob["params"])
        params["auto_candidates"] = tuple(params["auto_candidates"])
        model = cls(**params)
        net = StackedMLP(*blob["primitives_shape"])
        net.load_state_dict(blob["primitives"])
        net.eval()
        model.fsm_ = FSM.from_json(blob["fsm"], net, Standardiser.from_dict(blob["standardiser"]))
        model.n_modes_ = int(blob["primitives_shape"][0])
        model.eps_ = float(blob["eps"])
        model.primitives_, model.standardiser_ = net, model.fsm_.standardiser
        model.present_ = np.asarray(blob["present"], dtype=bool)
        model.info_ = blob["info"]
        model.state_variances_ = np.asarray(model.info_["state_variances"], dtype=np.float64)
        model.switch_rate_ = float(model.info_["switch_rate"])
        model.fit_times_ = blob["fit_times"]
        model.error_matrix_ = np.asarray(blob["error_matrix"], dtype=np.float64)
        return model
