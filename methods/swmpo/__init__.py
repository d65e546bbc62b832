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
| ``fsm`` | the FSM model: batched ``step``, tracking, JSON / DOT export, ``format_fsm`` |
| ``method`` | ``SWMPO``, the suite method (capability ``modes``) |
"""

from __future__ import annotations

from methods.swmpo.fsm import FSM, format_fsm, to_dot
from methods.swmpo.method import SWMPO

__all__ = ["FSM", "SWMPO", "format_fsm", "to_dot"]
