"""SWMPO's ``control`` task: the MBPO loop of ``methods.model_based`` with the FSM as world model.

The paper's claim made measurable: the world model is the FSM fitted by the ``modes`` stages on
the offline data only (primitives are never trained online); rollouts advance the FSM state
with its predicates. Every ``resynthesis_every`` real steps the predicates (and the FSM's state
set) are synthesised again (``SWMPO.synthesise``) from the growing active-env data: the
protocol's unlabelled active budget plus every real episode of the run so far.

A rollout branched after a real transition (o, a, o') starts in the state the FSM enters from
that transition: the state whose primitive best explains it, advanced by its predicate tree.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from methods.swmpo.fsm import FSM


class FSMWorldModel:
    """``methods.base.WorldModel`` over an FSM; the state is a (B,) long tensor of FSM states."""

    def __init__(self, fsm: FSM):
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
