"""Stage 5, FSM synthesis on the active variant from a small budget of its episodes.

1. Label each active transition with the primitive of lowest prediction error, then prune
   (``pruning.prune_labels``, same eps as offline). The FSM's states are the modes present.
2. For each state i, fit one CART tree (scikit-learn ``DecisionTreeClassifier``) on the
   predicate features of the transitions t labelled i, with target the label of t + 1: "stay in
   i" or "go to j". Choice: one multi-class tree per source state instead of the paper's pairwise
   binary trees (2 m^2 in its complexity count); a multi-class tree cannot fire two conflicting
   transitions at once, and each edge i -> j is still read off as the disjunction of the paths
   to the tree's leaves labelled j (``fsm.FSM.to_json``). A state seen with a single successor
   label (or never left) gets a constant tree.

   Rows (choice, ``counterfactual_weight``): the paper's tree of state i sees only transitions
   labelled i (weight 0). Such a tree has never seen the machine in i while the system is
   elsewhere, so once a predicate misses a switch the FSM stays wrong until some rule happens to
   fire. With weight w > 0 the tree of i also sees every transition labelled j != i, with
   sample weight w, as "had the machine been in i here, the next state is label[t + 1]"; the
   trees stay state-specific (in-state rows dominate) but learn to recover. On PointMass (quick
   budget, 3 active episodes, seed 0; ``"transition+errors"`` features, min_samples_leaf 1) FSM
   tracking scored Levenshtein accuracy 0.63 at w = 0, 0.82 at 0.1, 0.93 at 0.3 and 0.92 at 1.

   Leaf size (``min_samples_leaf``, default 10 in ``SWMPO``): with leaves of single samples the
   trees also grow position rules that fit the few observed crossings and fire spuriously
   elsewhere; at 10 the FSM tracked PointMass at 0.968 mean accuracy over seeds 10-12 (0.843 at
   1) and toy-switching at 0.999 (0.997). Those seeds lie outside the 0-4 of ``bench run``.
3. The initial state is the state whose primitive best explains the first transition
   (``fsm.FSM.track``).

``synthesise`` runs 1-2 on episodes; which episodes the fit reads is ``synthesis_data``
(``active_episodes``, the paper's; ``all_episodes``, choice, not in the paper: the offline and
active episodes, so every primitive the offline data supports is a state even where the small
active budget never visits its mode).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from sklearn.tree import DecisionTreeClassifier

from bench.episode import Episode, ModeDataset, Transitions
from methods.swmpo.features import Standardiser
from methods.swmpo.fsm import FSM, PrimitiveModel, predicate_features
from methods.swmpo.primitives import StackedMLP, transition_errors
from methods.swmpo.pruning import prune_labels
from methods.swmpo.trees import constant_tree, tree_to_dict

if TYPE_CHECKING:
    from methods.swmpo.method import SWMPO

NO_DATA = 1e12  # the error of a primitive that may not be chosen: it never wins, nor sets a minimum


def mask_errors(errors: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """(T, M) errors with the columns of primitives not ``allowed`` (bool (M,)) set to ``NO_DATA``."""
    return np.where(np.asarray(allowed)[None, :], errors, NO_DATA)


def label_by_primitives(errors: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
    """(T, M) errors -> (T,) index of the best primitive, among ``allowed`` (bool (M,)) if given."""
    e = np.asarray(errors, dtype=np.float64)
    if allowed is not None:
        e = np.where(np.asarray(allowed)[None, :], e, np.inf)
    return e.argmin(axis=1).astype(np.int64)


def active_labels(errors: Sequence[np.ndarray], eps: float, allowed: np.ndarray | None = None,
                  max_len: int | None = None) -> list[np.ndarray]:
    """Per-episode pruned best-primitive labels of the active episodes ((T_e, M) errors each)."""
    return [prune_labels(label_by_primitives(e, allowed), e, eps, max_len) for e in errors]


def fit_predicates(features: Sequence[np.ndarray], labels: Sequence[np.ndarray], max_depth: int | None = 4,
                   min_samples_leaf: int = 1, counterfactual_weight: float = 0.0,
                   seed: int = 0) -> dict[int, dict]:
    """One tree per state present in ``labels``.

    Args:
        features: per-episode (T_e, F) predicate features of transition t.
        labels: per-episode (T_e,) state labels.
        max_depth, min_samples_leaf: CART limits.
        counterfactual_weight: sample weight of the transitions labelled j != i in state i's
            tree (module doc); 0 fits each tree on its own state's transitions only.
        seed: ``random_state`` of the trees (ties between equally good splits).
    Returns:
        state id -> tree dict (``fsm.tree_to_dict``).
    """
    xs = np.concatenate([f[:-1] for f in features]).astype(np.float32)
    src = np.concatenate([lab[:-1] for lab in labels])
    dst = np.concatenate([lab[1:] for lab in labels])
    trees = {}
    for s in np.unique(np.concatenate(list(labels))):
        weight = np.where(src == s, 1.0, counterfactual_weight)
        rows = weight > 0
        targets = np.unique(dst[rows])
        if len(targets) < 2:
            trees[int(s)] = constant_tree(int(targets[0]) if len(targets) else int(s))
            continue
        tree = DecisionTreeClassifier(max_depth=max_depth, min_samples_leaf=min_samples_leaf,
                                      random_state=seed)
        tree.fit(xs[rows], dst[rows], sample_weight=weight[rows])
        trees[int(s)] = tree_to_dict(tree, tree.classes_)
    return trees


@dataclass
class Synthesis:
    """Stage 5: the FSM and the pruned best-primitive labels of the episodes it was read from."""

    fsm: FSM
    labels: list[np.ndarray]
    n_transitions: int


def active_episodes(dataset: ModeDataset) -> list[Episode]:
    """``synthesis_data="active"`` (the paper's): the unlabelled active-variant budget."""
    return list(dataset.active)


def all_episodes(dataset: ModeDataset) -> list[Episode]:
    """``synthesis_data="all"``: the offline episodes, then the active ones."""
    return list(dataset.offline) + list(dataset.active)


def synthesise(primitives: StackedMLP, standardiser: Standardiser, present: np.ndarray, eps: float,
               episodes: Sequence[Episode], features: str, hp: SWMPO) -> Synthesis:
    """Steps 1-2 on ``episodes`` (unlabelled): best-primitive labels among the ``present`` ones,
    pruned with ``eps``, become the FSM's states and the targets of its predicate trees, read on
    ``features`` (one of ``FEATURE_SETS``; the labels, and so the states, do not depend on it)."""
    tr = Transitions.of(episodes)
    model = PrimitiveModel(primitives, standardiser)
    obs, act, nxt = (torch.as_tensor(a, dtype=torch.float32) for a in (tr.obs, tr.act, tr.nxt))
    errors = transition_errors(primitives, standardiser.inputs(tr.obs, tr.act), standardiser.target(tr.obs, tr.nxt),
                               dims=standardiser.error_dims)
    labels = active_labels(tr.split(mask_errors(errors, present)), eps, present, hp.prune_max_len)
    feats = predicate_features(model, features, obs, act, nxt).numpy()
    trees = fit_predicates(tr.split(feats), labels, hp.tree_max_depth, hp.tree_min_samples_leaf,
                           hp.counterfactual_weight, hp.seed)
    return Synthesis(FSM(primitives, standardiser, sorted(trees), trees, features), labels, len(tr))
