"""SWMPO (Neurosymbolic World Models for Sequential Decision Making, ICML 2025): structure learning.

One module per stage, each a set of small tested functions:

| module | stage |
|--------|-------|
| ``features`` | standardisation of observations, actions and observation changes |
| ``mode_inference`` | Eq. 1: encoder ``m(o_{t-1}, a_{t-1}, o_t) -> z``, predictor ``f(z, o_t, a_t)`` |
| ``partition`` | k-means on z (optionally k by silhouette) |
| ``primitives`` | per-mode forward models as one stacked batched network |
| ``pruning`` | removal of spurious short segments with tolerance eps |
| ``synthesis`` | active-variant labelling and CART predicate trees |
| ``trees`` | predicate trees as dicts: from CART, simplified, as readable rules |
| ``fsm`` | the FSM model: batched ``step``, tracking, JSON export |
| ``render`` | an FSM's JSON as Graphviz DOT and as text (``bench show``) |
| ``method`` | ``SWMPO``, the suite method (capability ``modes``) |
"""

from __future__ import annotations

from methods.swmpo.fsm import FSM
from methods.swmpo.method import SWMPO
from methods.swmpo.render import format_fsm, to_dot

__all__ = ["FSM", "SWMPO", "format_fsm", "to_dot"]
