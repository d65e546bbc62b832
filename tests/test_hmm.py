"""hmm's decoders: Viterbi over the whole episode and causal forward filtering."""

from __future__ import annotations

import numpy as np
import pytest

from bench.episode import ModeDataset
from bench.metrics import apply_mapping, match_labels
from bench.rollout import rollout
from methods.hmm import HMMModes


@pytest.fixture(scope="module")
def toy_fit():
    offline = rollout("toy-switching", "layout-0", 6, 200, 0) + rollout("toy-switching", "layout-1", 6, 200, 1000)
    test = rollout("toy-switching", "active-100", 3, 200, 9000)
    data = ModeDataset([e.without_labels() for e in offline], [], 2, "toy-switching")
    return HMMModes(decode="filter", n_restarts=1, seed=0).fit(data), test


def test_filter_is_causal_and_ends_at_the_smoothed_posterior(toy_fit):
    model, test = toy_fit
    ep = test[0]
    x = model.scaler_.transform(model._features([ep]))
    filtered = model.predict_modes(ep)
    # The filtering posterior of the last step is the smoothing posterior of the last step.
    assert filtered[-1] == model.model_.predict_proba(x)[-1].argmax()
    # Causal: the states of a prefix do not depend on what follows it.
    np.testing.assert_array_equal(model.filter_states(x[:50]), filtered[:50])
    true = np.concatenate([e.transition_modes for e in test])
    pred = np.concatenate([model.predict_modes(e) for e in test])
    assert np.mean(apply_mapping(pred, match_labels(true, pred)) == true) >= 0.9


def test_unknown_decoder_is_rejected():
    with pytest.raises(ValueError, match="decode"):
        HMMModes(decode="smooth").fit(ModeDataset([], [], 2, "toy-switching"))


def test_an_unoccupied_state_gets_a_self_loop_and_the_model_scores():
    """hmmlearn refuses a transmat_ row of zeros (EM's unoccupied state); the repair makes it a self-loop
    and leaves every other row as it was."""
    from hmmlearn.hmm import GaussianHMM

    from methods.hmm import stay_where_empty

    model = GaussianHMM(n_components=3, covariance_type="diag")
    model.startprob_ = np.array([0.5, 0.0, 0.5])
    model.transmat_ = np.array([[0.9, 0.0, 0.1], [0.0, 0.0, 0.0], [0.2, 0.0, 0.8]])
    model.means_ = np.array([[0.0], [5.0], [-3.0]])
    model.covars_ = np.ones((3, 1))
    x = np.random.default_rng(0).standard_normal((20, 1))
    with pytest.raises(ValueError, match="transmat_ rows must sum to 1"):
        model.score(x)
    stay_where_empty(model)
    np.testing.assert_array_equal(model.transmat_, [[0.9, 0.0, 0.1], [0.0, 1.0, 0.0], [0.2, 0.0, 0.8]])
    assert np.isfinite(model.score(x))
