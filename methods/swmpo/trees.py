"""Predicate trees of the SWMPO FSM as plain dicts: conversion from scikit-learn, simplification,
readable rules, and the float32 threshold rounding the compiled trees use (``fsm`` module doc).

A tree is ``{"feature", "threshold", "left", "right", "next_state"}`` lists indexed by node;
leaves have ``left == -1`` and carry the FSM state they go to.
"""

from __future__ import annotations

from typing import Any

import numpy as np

FEATURE_SETS = ("transition", "transition+errors")


def feature_names(obs_dim: int, act_dim: int, features: str, n_modes: int) -> list[str]:
    names = [f"obs[{i}]" for i in range(obs_dim)] + [f"act[{i}]" for i in range(act_dim)]
    names += [f"next_obs[{i}]" for i in range(obs_dim)]
    if features == "transition+errors":
        names += [f"logratio[{m}]" for m in range(n_modes)]
    return names


def tree_to_dict(tree: Any, state_ids: np.ndarray) -> dict[str, Any]:
    """A fitted sklearn ``DecisionTreeClassifier`` as plain lists; leaves carry the FSM state it predicts.

    Args:
        tree: the fitted classifier (its classes are FSM state ids).
        state_ids: ``tree.classes_``.
    """
    t = tree.tree_
    leaf = t.children_left == -1
    nxt = np.where(leaf, np.asarray(state_ids)[t.value[:, 0, :].argmax(axis=1)], -1)
    return simplify_tree({
        "feature": np.where(leaf, -1, t.feature).astype(int).tolist(),
        "threshold": np.where(leaf, 0.0, t.threshold).astype(float).tolist(),
        "left": t.children_left.astype(int).tolist(),
        "right": t.children_right.astype(int).tolist(),
        "next_state": nxt.astype(int).tolist(),
    })


def simplify_tree(tree: dict[str, Any]) -> dict[str, Any]:
    """Replace every split whose subtree predicts one state everywhere by a leaf.

    CART keeps splits that purify class proportions without changing the predicted class;
    for the FSM they are dead branches. Predictions are unchanged; nodes are renumbered depth
    first.
    """
    def uniform(node: int) -> int | None:  # the one state a subtree predicts, else None
        if tree["left"][node] == -1:
            return tree["next_state"][node]
        a, b = uniform(tree["left"][node]), uniform(tree["right"][node])
        return a if a is not None and a == b else None

    out: dict[str, list] = {"feature": [], "threshold": [], "left": [], "right": [], "next_state": []}

    def copy(node: int) -> int:
        idx = len(out["left"])
        for key in out:
            out[key].append(None)
        only = uniform(node)
        if tree["left"][node] == -1 or only is not None:
            out["feature"][idx], out["threshold"][idx] = -1, 0.0
            out["left"][idx] = out["right"][idx] = -1
            out["next_state"][idx] = int(only if only is not None else tree["next_state"][node])
            return idx
        out["feature"][idx], out["threshold"][idx] = tree["feature"][node], tree["threshold"][node]
        out["next_state"][idx] = -1
        out["left"][idx] = copy(tree["left"][node])
        out["right"][idx] = copy(tree["right"][node])
        return idx

    copy(0)
    return out


def constant_tree(state: int) -> dict[str, Any]:
    """A one-leaf tree: always go to ``state``."""
    return {"feature": [-1], "threshold": [0.0], "left": [-1], "right": [-1], "next_state": [int(state)]}


def float32_at_most(t: float) -> float:
    """The largest float32 <= t: for float32 x, ``x <= t`` iff ``x <= float32_at_most(t)``."""
    t32 = np.float32(t)
    if float(t32) > t:
        t32 = np.nextafter(t32, np.float32(-np.inf))
    return float(t32)


def leaf_paths(tree: dict[str, Any]) -> list[tuple[int, list[tuple[int, bool]]]]:
    """(leaf node, [(internal node, went_left)]) for every leaf, depth first."""
    out, stack = [], [(0, [])]
    while stack:
        node, path = stack.pop()
        if tree["left"][node] == -1:
            out.append((node, path))
        else:
            stack.append((tree["right"][node], [*path, (node, False)]))
            stack.append((tree["left"][node], [*path, (node, True)]))
    return sorted(out)


def path_rule(tree: dict[str, Any], path: list[tuple[int, bool]], names: list[str]) -> list[dict[str, Any]]:
    """A leaf's path as a conjunction with the tightest bound per feature and direction."""
    upper: dict[int, float] = {}
    lower: dict[int, float] = {}
    for node, went_left in path:
        f, thr = tree["feature"][node], tree["threshold"][node]
        if went_left:
            upper[f] = min(upper.get(f, np.inf), thr)
        else:
            lower[f] = max(lower.get(f, -np.inf), thr)
    conds = [{"feature": names[f], "op": ">", "threshold": v} for f, v in lower.items()]
    conds += [{"feature": names[f], "op": "<=", "threshold": v} for f, v in upper.items()]
    return sorted(conds, key=lambda c: (c["feature"], c["op"]))


def rule_text(rules: list[list[dict[str, Any]]], digits: int = 3) -> str:
    """Disjunction of conjunctions as text: ``a > 1 and b <= 2 or c > 3``; ``true`` if unconditional."""
    parts = [" and ".join(f"{c['feature']} {c['op']} {c['threshold']:.{digits}g}" for c in conj) or "true"
             for conj in rules]
    return " or ".join(parts)
