"""The test tiers' smoke designs: which (env, method) pairs the fast tier runs.

``make test`` (the fast tier) runs a covering design: every env with the references and one
learning method, every method on at least one env it supports; ``make test-all`` adds the rest
of the product (``pytest.mark.matrix``). Pairs come from the registries, so a new env or method
joins both tiers without an edit here.
"""

from __future__ import annotations

import pytest


def covering(envs: list[str], methods: list[str], always: tuple[str, ...] = ()) -> set[tuple[str, str]]:
    """(env, method) pairs: every env with each of ``always`` and one other method, the others
    dealt round-robin over the envs in order, so every method meets at least one env when there
    are at least as many envs as methods (otherwise the last envs take two)."""
    others = [m for m in methods if m not in always]
    pairs = {(e, m) for e in envs for m in always if m in methods}
    for i, env in enumerate(envs):
        pairs.add((env, others[i % len(others)]))
    for j, method in enumerate(others[len(envs):]):  # more methods than envs
        pairs.add((envs[j % len(envs)], method))
    return pairs


def product(envs: list[str], methods: list[str], fast: set[tuple[str, str]]) -> list:
    """Every (env, method) as pytest params: the covering ones unmarked, the rest ``matrix``."""
    return [pytest.param(e, m, id=f"{e}-{m}", marks=() if (e, m) in fast else pytest.mark.matrix)
            for e in envs for m in methods]
