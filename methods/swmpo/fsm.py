"""The FSM world model: states are modes, each with a neural primitive and predicate tree.

``FSM.step(state, obs, action) -> (next_obs, next_state)`` is batched in torch over many
parallel rollouts: the primitive of each row's current state predicts ``next_obs``
(``StackedMLP.forward_grouped``), then the predicate tree of the current state, read on the
predicate features of the transition just made, picks the next state ("stay" is one of its
classes). ``FSM.track`` runs the same trees along a real episode.

Predicate features (``features`` of the FSM, chosen at synthesis):
    ``"transition"``: raw ``[o_t, a_t, o_{t+1}]``; thresholds read in the env's units.
    ``"transition+errors"``: the same plus ``logratio[m] = log(1e-6 + e_m) - min_k log(1e-6 + e_k)``
        with e_m the standardised squared error of primitive m on the transition just made (0
        for the best primitive; a threshold on one feature then reads "primitive m explains the
        last step within a factor exp(thr) of the best"). Along a real episode these say which
        primitive explains the last step, as the active labelling does (the modes task's
        default: ``track`` and the decoders read real transitions).

Inside an imagined rollout (``step``) a transition is (o, a, o') with o' the current state's own
prediction: there is no real next observation to score the other primitives on. A rollout has
all of the ``"transition"`` features (``ROLLOUT_FEATURES``), so an FSM synthesised on them can take
in imagination every transition it takes on real data. ``"transition+errors"`` it has not:
``step`` reads the current state's log ratio as 0 and every other's as +inf (the primitive that
made the prediction explains it exactly, no other is scored), so a predicate that needs another
primitive to fit better never fires and only the observation thresholds can switch state. On
PointMass (quick profile's data, seeds 0-4, ``tests/test_swmpo_imagination.py``) 1,000 imagined
30-step rollouts of such an FSM took none of the 4-5 state changes tracking takes on the active
episodes in four seeds and 2 of 6 in the fifth; synthesised on ``"transition"``, every one of them.
SWMPO's control task therefore synthesises its world model on ``control_predicate_features``
(``"transition"``) whatever the modes task's ``predicate_features``; ``step`` on a
``"transition+errors"`` FSM stays for timing it (``benchmarks/swmpo_perf.py``), and
``control.FSMWorldModel`` warns when given one. What remains: a ``"transition"`` predicate that
recognises the next mode by dynamics in o' (a speed the current mode cannot reach) fires on real
data a step after the crossing but not in a rollout, whose o' the current state's primitive
predicts (PointMass seed 2: of 112 land-to-water drives that tracking switches at the boundary,
76 switch in imagination; seeds 0, 1, 4: 50 of 51, 46 of 47, 27 of 30).

Trees are evaluated without Python loops over nodes: every internal node of every state's tree
is tested at once, ``s = 1 / 0`` for ``x[f] <= thr`` true / false, and with ``A`` the +1 (left)
/ -1 (right) turns of each leaf's path, ``s @ A`` reaches the path's number of left turns exactly
at the leaf reached; a product with each leaf's target gives every tree's verdict, and a gather
picks the current state's. scikit-learn compares float32 features with float64
thresholds; each threshold is replaced by the largest float32 not above it, which gives the same
comparisons in float32, so the compiled trees agree with ``DecisionTreeClassifier.predict``.

``to_json()`` gives states, transitions with each predicate as readable threshold rules, and the
raw trees (from which ``FSM.from_json`` rebuilds the model exactly); ``render`` draws that JSON
and ``trees`` holds the tree dicts' helpers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from methods.swmpo.features import Standardiser
from methods.swmpo.primitives import StackedMLP
from methods.swmpo.render import to_dot
from methods.swmpo.trees import FEATURE_SETS, feature_names, float32_at_most, leaf_paths, path_rule, rule_text

# The predicate feature sets an imagined transition (o, a, predicted o') has in full (module doc).
ROLLOUT_FEATURES = ("transition",)


class PrimitiveModel:
    """The stacked primitives with the standardisation they were trained with, in torch float32:
    what both the FSM and the fit's predicate features need."""

    def __init__(self, primitives: StackedMLP, standardiser: Standardiser):
        self.primitives = primitives
        dims = standardiser.input_dims
        self.obs_dim = primitives.n_out
        self.act_dim = primitives.n_in - (self.obs_dim if dims is None else len(dims))
        f32 = torch.float32
        # The primitives' observation inputs: the standardiser's input_dims (None: all).
        self._input_dims = None if dims is None else torch.as_tensor(dims, dtype=torch.long)
        keep = slice(None) if dims is None else list(dims)
        self._mu_o = torch.as_tensor(standardiser.obs.mean[keep], dtype=f32)
        self._sd_o = torch.as_tensor(standardiser.obs.std[keep], dtype=f32)
        self._mu_a = torch.as_tensor(standardiser.act.mean, dtype=f32)
        self._sd_a = torch.as_tensor(standardiser.act.std, dtype=f32)
        self.mu_d = torch.as_tensor(standardiser.delta.mean, dtype=f32)
        self.sd_d = torch.as_tensor(standardiser.delta.std, dtype=f32)
        err = standardiser.error_dims
        self._error_dims = None if err is None else torch.as_tensor(err, dtype=torch.long)
        self.n_error_dims = self.obs_dim if err is None else len(err)

    def inputs(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(B, obs_dim), (B, act_dim) -> (B, n_in) standardised primitive input."""
        if self._input_dims is not None:
            obs = obs.index_select(1, self._input_dims)
        return torch.cat([(obs - self._mu_o) / self._sd_o, (action - self._mu_a) / self._sd_a], dim=-1)

    @torch.no_grad()
    def predict(self, obs: torch.Tensor, action: torch.Tensor, mode: torch.Tensor, layers: list) -> torch.Tensor:
        """(B, obs_dim) next observations, row i from primitive ``mode[i]``."""
        delta = self.primitives.forward_grouped(self.inputs(obs, action), mode, layers)
        return obs + delta * self.sd_d + self.mu_d

    @torch.no_grad()
    def errors(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """(B, M) standardised squared error (mean over the error dims) of every primitive on real
        transitions."""
        target = (next_obs - obs - self.mu_d) / self.sd_d
        sq = (self.primitives.forward_all(self.inputs(obs, action)) - target) ** 2
        if self._error_dims is not None:
            sq = sq.index_select(-1, self._error_dims)
        return sq.mean(dim=-1).T


@torch.no_grad()
def predicate_features(model: PrimitiveModel, features: str, obs: torch.Tensor, action: torch.Tensor,
                       next_obs: torch.Tensor) -> torch.Tensor:
    """(B, n_features) float32 features the predicates read on real transitions (module doc)."""
    parts = [obs, action, next_obs]
    if features == "transition+errors":
        logerr = torch.log(model.errors(obs, action, next_obs) + 1e-6)
        parts.append(logerr - logerr.min(dim=1, keepdim=True).values)
    return torch.cat(parts, dim=-1).float()


class FSM:
    """Neurosymbolic FSM: per-state primitives (a ``StackedMLP`` over all modes) and predicate trees.

    Args:
        primitives: the stacked per-mode forward models (state id = mode index).
        standardiser: the scalers the primitives were trained with.
        states: the FSM's state ids (modes present in the active variant), ascending.
        trees: state id -> tree dict (``tree_to_dict`` / ``constant_tree``).
        features: one of ``FEATURE_SETS``.
        state_names: optional display names per state id.
    """

    def __init__(self, primitives: StackedMLP, standardiser: Standardiser, states: list[int],
                 trees: dict[int, dict[str, Any]], features: str = "transition",
                 state_names: dict[int, str] | None = None):
        if features not in FEATURE_SETS:
            raise ValueError(f"features must be one of {FEATURE_SETS}, got {features!r}")
        self.primitives = primitives
        self.standardiser = standardiser
        self.states = sorted(int(s) for s in states)
        self.trees = {int(s): trees[s] for s in self.states}
        self.features = features
        self.state_names = state_names or {s: f"mode {s}" for s in self.states}
        self.model = PrimitiveModel(primitives, standardiser)
        self.obs_dim = self.model.obs_dim
        self.act_dim = self.model.act_dim
        self.names = feature_names(self.obs_dim, self.act_dim, features, primitives.n_modes)
        self._layers = primitives.per_mode_layers()  # views, made once: step runs many times
        self._compile()

    def _compile(self) -> None:
        """Stack every state's tree into node tests and leaf path-sign matrices."""
        feats, thrs, leaf_state, leaf_next, rows = [], [], [], [], []
        for s in self.states:
            tree = self.trees[s]
            offset = len(feats)
            internal = [n for n in range(len(tree["left"])) if tree["left"][n] != -1]
            index = {n: offset + i for i, n in enumerate(internal)}
            feats += [tree["feature"][n] for n in internal]
            thrs += [tree["threshold"][n] for n in internal]
            for leaf, path in leaf_paths(tree):
                leaf_state.append(s)
                leaf_next.append(tree["next_state"][leaf])
                rows.append([(index[n], 1.0 if left else -1.0) for n, left in path])
        signs = torch.zeros(len(feats), len(rows))
        for i, row in enumerate(rows):
            for j, v in row:
                signs[j, i] = v
        n_left = torch.tensor([float(sum(v > 0 for _, v in r)) for r in rows])
        # target[leaf, column of the leaf's state] = the state the leaf goes to: every state's
        # tree reaches exactly one leaf, so reached @ target holds each tree's verdict.
        column = {s: i for i, s in enumerate(self.states)}
        target = torch.zeros(len(rows), len(self.states))
        for i, (s, nxt) in enumerate(zip(leaf_state, leaf_next, strict=True)):
            target[i, column[s]] = float(nxt)
        state_column = torch.zeros(max(self.states) + 1, dtype=torch.long)
        state_column[self.states] = torch.arange(len(self.states))
        self._node_feature = torch.as_tensor(feats, dtype=torch.long)
        self._node_threshold = torch.as_tensor([float32_at_most(t) for t in thrs], dtype=torch.float32)
        self._leaf_signs = signs
        self._leaf_left_turns = n_left
        self._leaf_target = target
        self._state_column = state_column
        # Error features of an imagined transition (module doc; no rollout of the control task
        # reads them): 0 for the state whose primitive made it, +inf (no threshold is reached)
        # for every other primitive, so no predicate on them fires.
        imagined = torch.full((max(self.states) + 1, self.primitives.n_modes), float("inf"))
        for s in self.states:
            imagined[s, s] = 0.0
        self._imagined_logratio = imagined

    # -- the model -------------------------------------------------------------------------

    def inputs(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(B, obs_dim), (B, act_dim) -> (B, n_in) standardised primitive input."""
        return self.model.inputs(obs, action)

    def predicate_features(self, obs: torch.Tensor, action: torch.Tensor,
                           next_obs: torch.Tensor) -> torch.Tensor:
        """(B, n_features) float32 features the predicates read (see module doc)."""
        return predicate_features(self.model, self.features, obs, action, next_obs)

    @torch.no_grad()
    def next_state(self, state: torch.Tensor, feats: torch.Tensor) -> torch.Tensor:
        """(B,) long current states (each one of ``states``), (B, n_features) -> (B,) long next states."""
        tests = (feats.index_select(1, self._node_feature) <= self._node_threshold).float()
        # tests @ signs = satisfied left turns - violated right turns on each leaf's path; it
        # equals the path's number of left turns only at the leaf reached. No argmax and no
        # per-row bias: both cost more than the rest of the trees together.
        reached = (tests @ self._leaf_signs == self._leaf_left_turns).float()
        verdicts = reached @ self._leaf_target  # (B, n_states): every state's tree's next state
        return verdicts.gather(1, self._state_column.index_select(0, state).unsqueeze(1)).squeeze(1).long()

    @torch.no_grad()
    def step(self, state: torch.Tensor, obs: torch.Tensor,
             action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One batched model step: the current state's primitive predicts, its tree reads
        (o, a, predicted o').

        With ``"transition+errors"`` features a predicate on the error features never fires here
        (module doc): roll out an FSM synthesised on ``ROLLOUT_FEATURES`` instead.

        Args:
            state: (B,) long current FSM states.
            obs: (B, obs_dim) float32 observations.
            action: (B, act_dim) float32 actions.
        Returns:
            next_obs (B, obs_dim) float32 and next_state (B,) long.
        """
        next_obs = self.model.predict(obs, action, state, self._layers)
        parts = [obs, action, next_obs]
        if self.features == "transition+errors":
            parts.append(self._imagined_logratio.index_select(0, state))
        return next_obs, self.next_state(state, torch.cat(parts, dim=-1))

    def errors(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """(B, M) standardised squared error of every primitive on real transitions."""
        return self.model.errors(obs, action, next_obs)

    @torch.no_grad()
    def track(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Run the FSM along one real episode (T transitions) and return the (T,) active states.

        The initial state is the FSM state whose primitive best explains the first transition;
        afterwards the state only changes through the predicates, read on the real transitions.
        """
        o, a, n = (torch.as_tensor(np.asarray(v), dtype=torch.float32) for v in (obs, action, next_obs))
        if len(a) == 0:
            return np.zeros(0, dtype=np.int64)
        feats = self.predicate_features(o, a, n)
        states = torch.as_tensor(self.states, dtype=torch.long)
        first = self.errors(o[:1], a[:1], n[:1])[0, states]
        # Next state from every state at every step at once, then a cheap walk along time.
        table = torch.stack([self.next_state(torch.full((len(a),), s, dtype=torch.long), feats)
                             for s in self.states], dim=1).numpy()
        col = {s: i for i, s in enumerate(self.states)}
        out = np.empty(len(a), dtype=np.int64)
        s = int(states[int(torch.argmin(first))])
        for t in range(len(a)):
            out[t] = s
            s = int(table[t, col[s]])
        return out

    # -- export ----------------------------------------------------------------------------

    def n_tree_nodes(self) -> int:
        return int(sum(len(t["left"]) for t in self.trees.values()))

    def to_json(self) -> dict[str, Any]:
        """States, transitions with readable predicates, and the raw trees (JSON-serialisable)."""
        transitions = []
        for s in self.states:
            tree = self.trees[s]
            by_target: dict[int, list[list[dict[str, Any]]]] = {}
            for leaf, path in leaf_paths(tree):
                target = tree["next_state"][leaf]
                if target != s:
                    by_target.setdefault(target, []).append(path_rule(tree, path, self.names))
            for target, rules in sorted(by_target.items()):
                transitions.append({"source": s, "target": int(target), "rules": rules,
                                    "text": rule_text(rules)})
        return {
            "states": self.states,
            "state_names": {str(s): self.state_names[s] for s in self.states},
            "initial": "the state whose primitive best explains the first transition",
            "features": self.features,
            "feature_names": self.names,
            "transitions": transitions,
            "trees": {str(s): self.trees[s] for s in self.states},
            "n_states": len(self.states),
            "n_transitions": len(transitions),
            "n_tree_nodes": self.n_tree_nodes(),
        }

    @classmethod
    def from_json(cls, fsm_json: dict[str, Any], primitives: StackedMLP, standardiser: Standardiser) -> FSM:
        return cls(primitives, standardiser, fsm_json["states"],
                   {int(k): v for k, v in fsm_json["trees"].items()}, fsm_json["features"],
                   {int(k): v for k, v in fsm_json["state_names"].items()})

    def to_dot(self) -> str:
        return to_dot(self.to_json())
