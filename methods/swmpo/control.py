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
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch

from methods.swmpo.fsm import FSM, ROLLOUT_FEATURES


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
