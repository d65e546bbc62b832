"""The ``swmpo`` suite method: the estimator ``SWMPO``.

``fit(dataset)`` runs the paper's structure learning (``pipeline.learn``: features, soft modes,
k-means, primitives, hard-EM refinement, restart selection, pruning, FSM synthesis) and keeps what
prediction needs. ``predict_modes(episode)`` labels a whole recorded episode with the fitted FSM, by
``decode`` (``decoding`` module: ``"viterbi"`` by default, ``"segment"``, or ``"track"``, the causal
run). For ``control`` the MBPO loop runs with the FSM as world model (``control.FSMControl``).
Fitting and prediction run torch and BLAS on one thread; with a fixed ``seed`` the predictions are
reproducible. What was measured when each hyperparameter was set is in ``NOTES.md``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.episode import Episode, ModeDataset
from bench.threads import single_threaded
from methods.base import ModeMethod
from methods.model_based import LOOP_DEFAULTS, ModelBasedSAC
from methods.sac import SAC_DEFAULTS
from methods.swmpo.control import CONTROL_PARAMS, FSMControl
from methods.swmpo.decoding import DECODERS, decode_segment, decode_viterbi
from methods.swmpo.features import Standardiser
from methods.swmpo.fsm import FSM, ROLLOUT_FEATURES
from methods.swmpo.history import embed_episode
from methods.swmpo.pipeline import PARTITION_INPUTS, REFINE_ASSIGN, RESTART_SELECT, SYNTHESIS_DATA, learn
from methods.swmpo.primitives import StackedMLP
from methods.swmpo.render import format_fsm
from methods.swmpo.summary import fit_info, primitive_error_matrix, stage_labels

# The fitted attributes of plain data, which ``save`` writes and ``load`` reads back (arrays as
# tensors); the models ``primitives_``, ``standardiser_`` and ``fsm_`` go in their own formats.
FITTED = ("n_modes_", "eps_", "present_", "state_variances_", "switch_rate_", "error_matrix_", "fit_times_",
          "info_", "stage_labels_")


class SWMPO(ModeMethod, FSMControl):
    """Structured world model: soft modes, k-means, neural primitives, pruning, FSM synthesis;
    for ``control``, the MBPO loop with the FSM as world model (``control`` module).

    A hyperparameter marked [beyond the paper] has the paper's algorithm at its default
    (``paper_values``); its other values are this suite's choices. ``NOTES.md`` gives the
    measurements behind each choice and value.

    Args:
        n_modes: number of modes k; None: the dataset's true count; ``"auto"``: the k in
            ``auto_candidates`` of best silhouette on z.
        z_dim: soft-mode dimensions.
        eq1_width, eq1_depth: hidden width / layers of the Eq. 1 encoder and predictor.
        eq1_predictor: ``"linear"`` (z-conditioned affine) or ``"mlp"`` (``mode_inference`` module doc).
        beta: weight of the KL regulariser on z (standardised-MSE units).
        eq1_epochs: Eq. 1 budget in passes over the offline transition pairs.
        eq1_window: [beyond the paper] the encoder reads the mean of its input rows over this many
            transitions ending at t - 1 (1: the paper's one transition; ``mode_inference`` module).
        partition_input: [beyond the paper] what k-means clusters: ``"eq1"`` (the paper's z) or
            ``"residual"`` (a monolithic forward model's windowed residuals; ``residual`` module).
        history: [beyond the paper] observations each transition reads (1: the paper's o_t); h > 1 adds
            the h - 1 latest differences (``history`` module; modes task only).
        residual_window: transitions in the centred window of ``partition_input="residual"`` and
            of ``repartition_rounds``.
        repartition_rounds: [beyond the paper] re-partitions by k-means on the primitives' windowed log
            errors, each followed by fresh primitives, before the hard-EM rounds (``residual`` module).
        primitive_width, primitive_depth: hidden width / layers of each primitive.
        primitive_epochs: budget of the primitives on the k-means partition, in passes over the
            offline transitions (each step draws ``batch_size`` rows per mode).
        refine_rounds, refine_epochs: hard-EM rounds after that, and the budget of each
            (``refinement`` module).
        refine_assign: [beyond the paper] how each round (and the final offline labelling) assigns
            transitions to primitives: ``"error"`` (the paper's best primitive), ``"likelihood"`` or
            ``"viterbi"`` (``refinement`` module).
        min_steps, max_steps: every training budget is ``epochs * N / rows per step`` Adam
            steps clipped to [min_steps, max_steps] (``budget`` module).
        batch_size, lr: minibatch size (per mode for primitives) and Adam learning rate.
        eps: pruning tolerance; None: ``pruning.default_eps`` of the primitives' offline errors.
        eps_quantile: the quantile ``pruning.default_eps`` uses.
        prune_max_len: only segments this short are pruned; None: any length.
        predicate_features: ``"transition"`` or ``"transition+errors"`` (``fsm`` module doc): what the
            modes task's FSM reads; the control task's world model reads ``control_predicate_features``.
        tree_max_depth, tree_min_samples_leaf: CART limits of the predicate trees.
        counterfactual_weight: weight of other states' transitions in a state's tree
            (``synthesis`` module doc; 0 is the paper's in-state rows only).
        auto_candidates: the k tried by ``n_modes="auto"``.
        obs_dims: observation dims the networks read (None: all); they predict every dim's change.
        error_dims: [beyond the paper] observation dims whose predicted change identifies the mode (None:
            all, the paper's; ``"dynamics"``: the env's ``dynamics_dims``): Eq. 1's input and target and
            the errors that label, prune, select restarts, decode and feed the predicates.
        decode: how ``predict_modes`` labels a whole episode: ``"viterbi"``, ``"segment"`` or
            ``"track"`` (``decoding`` module doc).
        viterbi_temperature: weight of the emission log-likelihoods of the sticky chain (the decoder,
            the viterbi refinement and ``restart_select="likelihood"``).
        n_restarts: soft modes, partition and primitives run from this many seeds (``seed + 7919 r``);
            one is kept by ``restart_select`` (``restarts`` module).
        switch_rate: [beyond the paper] the per-step switch probability of the sticky chain (a prior on
            how long modes last); None: estimated from the labels it reads (``decoding.StickyChain``).
        restart_select: [beyond the paper] which restart is kept: ``"error"`` (the paper's: lowest mean
            best-primitive error) or ``"likelihood"`` (``restarts`` module).
        synthesis_data: [beyond the paper] the episodes the FSM is synthesised from: ``"active"`` (the
            paper's) or ``"all"`` (offline and active; ``synthesis`` module). Control re-syntheses add to it.
        resynthesis_every: control only: real steps between re-syntheses of the FSM's predicates
            from the growing active data (0: never; ``control`` module doc).
        control_predicate_features: control only: the predicate features of the world model's FSM;
            only ``"transition"`` (``fsm.ROLLOUT_FEATURES``: what a rollout has).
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
        "synthesis_data": set(SYNTHESIS_DATA),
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
        ModelBasedSAC.__init__(
            self, model_update_every=model_update_every, rollout_batch_size=rollout_batch_size,
            rollout_horizon=rollout_horizon, model_buffer_size=model_buffer_size, real_ratio=real_ratio,
            sac_learning_rate=sac_learning_rate, sac_batch_size=sac_batch_size, sac_gamma=sac_gamma, sac_tau=sac_tau,
            sac_net_width=sac_net_width, sac_learning_starts=sac_learning_starts, sac_ent_coef=sac_ent_coef,
            gradient_steps=gradient_steps, sac_trainer=sac_trainer, seed=seed)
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

    def _validate(self) -> None:
        if self.decode not in DECODERS:
            raise ValueError(f"decode must be one of {DECODERS}, got {self.decode!r}")

    def fit(self, dataset: ModeDataset) -> SWMPO:
        self._validate()
        with single_threaded():
            learnt = learn(self, dataset)
        best = learnt.best.primitives
        self.n_modes_, self.present_, self.eps_ = learnt.best.partition.k, best.present, learnt.pruned.eps
        self.primitives_, self.standardiser_, self.fsm_ = best.net, learnt.data.std, learnt.synthesis.fsm
        self.state_variances_, self.switch_rate_ = learnt.state_variances, learnt.switch_rate  # the decoders'
        self.error_matrix_, self.fit_times_ = primitive_error_matrix(learnt), learnt.times
        self.info_, self.stage_labels_ = fit_info(learnt, self, self.error_matrix_), stage_labels(learnt)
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

    def run_info(self) -> dict[str, Any]:
        fsm_json = self.fsm_.to_json()
        info = {
            **self.info_,
            "fsm_size": {k: fsm_json[k] for k in ("n_states", "n_transitions", "n_tree_nodes")},
            "fit_times_s": dict(self.fit_times_),
            "fsm": fsm_json,
        }
        if hasattr(self, "sac_updates_"):  # a control run
            info.update(self.control_info())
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
        net = self.primitives_
        torch.save({
            "params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.get_params().items()},
            "fitted": {name: _to_tensors(getattr(self, name)) for name in FITTED},
            "primitives_shape": [net.n_modes, net.n_in, net.n_out, net.width, net.depth],
            "primitives": net.state_dict(),
            "standardiser": self.standardiser_.to_dict(),
            "fsm": self.fsm_.to_json(),
        }, path)

    @classmethod
    def load(cls, path: str | Path) -> SWMPO:
        blob = torch.load(path, weights_only=True)
        params = dict(blob["params"])
        params["auto_candidates"] = tuple(params["auto_candidates"])
        model = cls(**params)
        for name in FITTED:
            setattr(model, name, _to_arrays(blob["fitted"][name]))
        net = StackedMLP(*blob["primitives_shape"])
        net.load_state_dict(blob["primitives"])
        net.eval()
        model.primitives_, model.standardiser_ = net, Standardiser.from_dict(blob["standardiser"])
        model.fsm_ = FSM.from_json(blob["fsm"], net, model.standardiser_)
        return model


def _to_tensors(value: Any) -> Any:
    """numpy arrays (also inside dicts) as tensors, which keep dtype and NaNs through ``torch.load``
    with ``weights_only``."""
    if isinstance(value, np.ndarray):
        return torch.tensor(value)
    if isinstance(value, dict):
        return {k: _to_tensors(v) for k, v in value.items()}
    return value


def _to_arrays(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {k: _to_arrays(v) for k, v in value.items()}
    return value
