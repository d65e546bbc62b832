"""The supervised ceiling: trained on labelled offline data only, well above the random floor."""

from __future__ import annotations

import numpy as np

from bench import protocol
from bench.harness import make_specs, run_one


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
