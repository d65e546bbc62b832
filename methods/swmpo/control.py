"""SWMPO's ``control`` task: the MBPO loop of ``methods.model_based`` with the FSM as world model.

The paper's claim made measurable: the world model is the FSM fitted by the ``modes`` stages on
the offline data only (primitives are never trained online); rollouts advance the FSM state
with its predicates. Every ``resynthesis_every`` real steps the predicates (and the FSM's state
set) are synthesised again (``SWMPO.synthesise``) from the growing active-env data: the
protocol's unlabelled active budget plus every real episode of the run so far.

Inside a rollout the predicates read only what a rollout has, (o, a, predicted o'): the world
model's FSM is synthesised on ``SWMPO.control_predicate_features`` (``"transition"``, the raw
``[o, a, o']``), whatever ``predicate_features`` the modes task decodes real episodes with, so
it can take in imagination every transition it takes when tracking real data (``fsm`` module
doc: an FSM on ``"transition+errors"`` cannot switch on an error predicate in a rollout).

A rollout branched after a real transition (o, a, o') starts in the state the FSM enters from
that transition: the state whose primitive best explains it, advanced by its predicate tree
(``FSM.track`` starts an episode the same way; afterwards it follows its own state).

``FSMControl`` holds the MBPO loop's hooks (``_init_world_model``, ``_update_world_model``) and
``data_access``; ``SWMPO`` inherits them. ``FSMWorldModel`` is the world model they build.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from bench.episode import Episode, ModeDataset
from bench.threads import single_threaded
from methods.model_based import LOOP_DEFAULTS, ModelBasedSAC
from methods.sac import SAC_DEFAULTS
from methods.swmpo.fsm import FSM, ROLLOUT_FEATURES
from methods.swmpo.pipeline import SYNTHESIS_DATA
from methods.swmpo.synthesis import Synthesis, synthesise

# The hyperparameters only the control task reads.
CONTROL_PARAMS = ("resynthesis_every", "control_predicate_features", *LOOP_DEFAULTS, *SAC_DEFAULTS)


class FSMWorldModel:
    """``methods.base.WorldModel`` over an FSM; the state is a (B,) long tensor of FSM states.

    An FSM whose features are not in ``ROLLOUT_FEATURES`` still steps, with a warning: its
    predicates on primitive errors never fire in a rollout (``fsm`` module doc).
    """

    def __init__(self, fsm: FSM):
        if fsm.features not in ROLLOUT_FEATURES:
            warnings.warn(f"an FSM on {fsm.features!r} predicate features as a world model: a rollout has no real "
                          f"next observation, so its predicates on primitive errors never fire (synthesise it on "
                          f"one of {ROLLOUT_FEATURES})", stacklevel=2)
        self.fsm = fsm

    @torch.no_grad()
    def initial_state(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> torch.Tensor:
        o, a, n = (torch.as_tensor(np.asarray(v), dtype=torch.float32) for v in (obs, action, next_obs))
        states = torch.as_tensor(self.fsm.states, dtype=torch.long)
        current = states[self.fsm.errors(o, a, n)[:, states].argmin(dim=1)]
        return self.fsm.next_state(current, self.fsm.predicate_features(o, a, n))

    def step(self, state: Any, obs: np.ndarray, action: np.ndarray,
             rng: np.random.Generator | None = None) -> tuple[np.ndarray, torch.Tensor]:
        nxt, state = self.fsm.step(torch.as_tensor(state, dtype=torch.long),
                                   torch.as_tensor(np.asarray(obs), dtype=torch.float32),
                                   torch.as_tensor(np.asarray(action), dtype=torch.float32))
        return nxt.numpy(), state


class FSMControl(ModelBasedSAC):
    """The MBPO loop with SWMPO's FSM as world model: the hooks ``SWMPO`` inherits.

    It reads ``SWMPO``'s ``fit``, its fitted primitives (``primitives_``, ``standardiser_``,
    ``present_``, ``eps_``, ``fsm_``) and its synthesis hyperparameters.
    """

    def synthesise(self, episodes: Sequence[Episode], features: str | None = None) -> Synthesis:
        """The FSM synthesised afresh on ``episodes`` (unlabelled) with the fitted primitives and eps,
        its predicates read on ``features`` (None: ``predicate_features``; the states do not
        depend on it)."""
        features = self.predicate_features if features is None else features
        return synthesise(self.primitives_, self.standardiser_, self.present_, self.eps_, episodes, features, self)

    def _init_world_model(self, dataset: ModeDataset, env: Any) -> FSMWorldModel:
        """The FSM of the modes stages, fitted on the offline data only, its predicates synthesised
        on ``control_predicate_features`` (what a rollout has; module doc) from the same episodes as
        the modes task's FSM."""
        if int(self.history) > 1:
            raise ValueError("swmpo history > 1 is for the modes task: the FSM world model steps on the "
                             "env's own observation")
        self.fit(dataset)
        self.synthesis_base_ = SYNTHESIS_DATA[self.synthesis_data](dataset)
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

    def control_info(self) -> dict[str, Any]:
        """The MBPO loop's ``run_info`` and the re-syntheses."""
        return {**ModelBasedSAC.run_info(self), "resyntheses": self.resyntheses_}
