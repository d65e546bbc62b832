"""The supervised ceiling: trained on labelled offline data only, well above the random floor."""

from __future__ import annotations

import numpy as np
import pytest

from bench import protocol
from bench.episode import Episode, ModeDataset
from bench.harness import make_specs, run_one
from methods.supervised import SupervisedModes


def test_only_train_label_methods_get_offline_labels():
    spec = make_specs(["supervised"], ["pointmass"], [0], "smoke")[0]
    labelled, test = protocol.build("pointmass", spec.protocol, offline_labels=True)
    plain, _ = protocol.build("pointmass", spec.protocol)
    assert all(ep.modes is not None for ep in labelled.offline)
    assert all(ep.modes is None for ep in [*plain.offline, *plain.active, *labelled.active])


def test_supervised_beats_random_on_pointmass():
    scores = {}
    for method in ("supervised", "random"):
        recs = [run_one(s) for s in make_specs([method], ["pointmass"], [0, 1], "smoke")]
        assert all(r.status == "ok" for r in recs), [r.error for r in recs]
        scores[method] = float(np.mean([r.metrics["levenshtein_accuracy"] for r in recs]))
    assert scores["supervised"] > scores["random"] + 0.2, scores


def _ambiguous_episodes(seed: int, n: int, steps: int = 400) -> list[Episode]:
    """1-d drift +-0.5 a step under unit noise, mode held 40-80 steps: single transitions are
    ambiguous (Bayes accuracy ~0.69), the sequence is not."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        modes = np.concatenate([np.full(int(rng.integers(40, 80)), i % 2) for i in range(20)])[: steps + 1]
        drift = np.where(modes[:-1] == 1, 0.5, -0.5) + rng.standard_normal(steps)
        obs = np.concatenate([[0.0], np.cumsum(drift)])[:, None]
        out.append(Episode.from_arrays(obs, np.zeros((steps, 1)), np.zeros(steps), np.zeros(steps, bool),
                                       np.zeros(steps, bool), modes, variant="v"))
    return out


def test_viterbi_decode_reads_the_sequence_where_single_transitions_are_ambiguous():
    data = ModeDataset(offline=_ambiguous_episodes(0, 6), active=[], n_modes=2)
    test = _ambiguous_episodes(1, 3)
    acc = {}
    for decode in ("independent", "viterbi"):
        model = SupervisedModes(classifier="qda", decode=decode).fit(data)
        acc[decode] = np.mean(np.concatenate([model.predict_modes(ep.without_labels()) == ep.transition_modes
                                              for ep in test]))
    assert acc["independent"] < 0.8 < 0.95 < acc["viterbi"], acc
    assert 0.01 < model.run_info()["switch_rate"] < 0.03  # one switch per 40-80 steps


def test_unknown_decode_is_a_clear_error():
    with pytest.raises(ValueError, match="decode must be one of"):
        SupervisedModes(decode="smooth").fit(ModeDataset(offline=_ambiguous_episodes(0, 1), active=[], n_modes=2))
