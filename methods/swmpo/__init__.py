"""SWMPO (Neurosymbolic World Models for Sequential Decision Making, ICML 2025): structure learning.

``pipeline.learn`` runs the stages in the paper's order; each stage is a module of small tested
functions, and a variant beyond the paper sits in its stage's module or its own, registered in
``pipeline`` beside the paper's. Lab notes (what was measured when each choice was made): ``NOTES.md``.

| module | stage |
|--------|-------|
| ``pipeline`` | the algorithm top to bottom, and the registries of stage variants |
| ``history`` | [beyond the paper] delay embedding of the observation (``history`` > 1) |
| ``features`` | standardisation; ``OfflineData``, the offline transitions as every stage reads them |
| ``budget`` | training budgets: epochs as clipped Adam steps |
| ``mode_inference`` | Eq. 1: encoder ``m(o_{t-1}, a_{t-1}, o_t) -> z``, predictor ``f(z, o_t, a_t)`` |
| ``residual`` | [beyond the paper] k-means input from a monolithic model's residuals; re-partition rounds |
| ``partition`` | k-means on z (optionally k by silhouette), a mode per offline transition |
| ``primitives`` | per-mode forward models as one stacked batched network |
| ``refinement`` | hard-EM rounds and their assignment rules (error, likelihood, viterbi) |
| ``restarts`` | restarts from several seeds and the scores that keep one (error, likelihood) |
| ``pruning`` | removal of spurious short segments with tolerance eps |
| ``synthesis`` | active-variant labelling and CART predicate trees; which episodes are read |
| ``trees`` | predicate trees as dicts: from CART, simplified, as readable rules |
| ``fsm`` | the FSM model: batched ``step``, tracking, JSON export |
| ``decoding`` | labelling a whole episode with the FSM (viterbi, segment, track); the sticky chain |
| ``summary`` | what a fit reports: ``info_`` and ``stage_labels_`` |
| ``control`` | the control task: the MBPO loop's hooks and the FSM world model |
| ``render`` | an FSM's JSON as Graphviz DOT and as text (``bench show``) |
| ``method`` | ``SWMPO``, the suite method (capabilities ``modes`` and ``control``) |
"""

from __future__ import annotations

from methods.swmpo.fsm import FSM
from methods.swmpo.method import SWMPO
from methods.swmpo.render import format_fsm, to_dot

__all__ = ["FSM", "SWMPO", "format_fsm", "to_dot"]
