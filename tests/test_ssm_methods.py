"""The ssm baselines (slds, rslds, arhmm): the import shim, the missing-ssm error, label
alignment, subsampling, and mode recovery on toy-switching against the random baseline."""

from __future__ import annotations

import importlib
import json
import sys

import numpy as np
import pytest

from bench.episode import ModeDataset
from bench.metrics import score_episodes
from bench.rollout import rollout
from methods import _ssm
from methods.reference import RandomModes

pytest.importorskip("autograd")
try:
    _ssm.import_ssm()
except _ssm.SSMNotInstalledError:
    pytest.skip("ssm is not installed (optional extra): make ssm", allow_module_level=True)

from methods.ssm_models import ARHMMModes, RSLDSModes, SLDSModes, select_episodes  # noqa: E402

ENV = "toy-switching"


@pytest.fixture(scope="module")
def toy():
    """A small toy-switching protocol: 2 x 6 offline episodes, 2 active, 4 test episodes."""
    offline = [e.without_labels() for e in rollout(ENV, "layout-0", 6, 150, 0) + rollout(ENV, "layout-1", 6, 150, 1000)]
    active = [e.without_labels() for e in rollout(ENV, "active-100", 2, 150, 50_000)]
    test = rollout(ENV, "active-100", 4, 150, 70_000)
    return ModeDataset(offline=offline, active=active, n_modes=2, env_id=ENV), test


def _score(method, test) -> dict[str, float]:
    preds = [method.predict_modes(ep.without_labels()) for ep in test]
    for ep, p in zip(test, preds, strict=True):
        assert p.shape == (len(ep),) and p.dtype == np.int64
    return score_episodes([ep.transition_modes for ep in test], preds)


@pytest.fixture(scope="module")
def random_score(toy):
    dataset, test = toy
    return _score(RandomModes(seed=0).fit(dataset), test)["levenshtein_accuracy"]


def test_alias_resolves_logsumexp():
    _ssm.install_autograd_alias()
    import autograd.scipy.special as special

    misc = importlib.import_module("autograd.scipy.misc")
    assert misc.logsumexp is special.logsumexp
    assert importlib.import_module("ssm.primitives").logsumexp is special.logsumexp


def test_missing_ssm_names_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "ssm", None)  # makes ``import ssm`` fail as if absent
    with pytest.raises(_ssm.SSMNotInstalledError, match="pip install --no-build-isolation ssm"):
        _ssm.import_ssm()
    with pytest.raises(ImportError, match="make ssm"):
        ARHMMModes(n_restarts=1, num_em_iters=1).fit(ModeDataset([], [], 2))


def test_other_import_errors_are_not_masked(monkeypatch):
    real = importlib.import_module

    def broken(name, *args, **kwargs):
        if name == "ssm":
            raise ModuleNotFoundError("No module named 'scipy_thing'", name="scipy_thing")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(_ssm.importlib, "import_module", broken)
    with pytest.raises(ModuleNotFoundError) as info:
        _ssm.import_ssm()
    assert not isinstance(info.value, _ssm.SSMNotInstalledError)


def test_subsampling_takes_whole_episodes_round_robin(toy):
    dataset, _ = toy
    chosen, info = select_episodes(dataset, max_train_steps=2 * 150 + 5 * 150 + 10)
    assert info["active_episodes"] == 2 and info["offline_episodes"] == 5
    assert info["per_variant"] == {"layout-0": {"episodes": 3, "steps": 450}, "layout-1": {"episodes": 2, "steps": 300}}
    assert info["subsampled"] and sum(len(e) for e in chosen) <= 2 * 150 + 5 * 150 + 10
    everything, info = select_episodes(dataset, None)
    assert len(everything) == 14 and not info["subsampled"]


def test_arhmm_recovers_toy_switching(toy, random_score):
    dataset, test = toy
    method = ARHMMModes(n_restarts=2, num_em_iters=30, seed=0).fit(dataset)
    scores = _score(method, test)
    assert scores["accuracy"] >= 0.98, scores
    assert scores["levenshtein_accuracy"] >= 0.98 > random_score + 0.3
    info = json.loads(json.dumps(method.run_info()))
    assert info["fit_time_s"] > 0 and np.isfinite(info["log_probability"])
    assert info["log_probability"] == max(info["restart_scores"])
    assert info["data_used"]["offline_steps"] + info["data_used"]["active_steps"] == 14 * 150


def test_labels_are_aligned_to_transitions(toy):
    """Shifting the predictions by one step must cost accuracy: z_{t+1} labels transition t."""
    dataset, test = toy
    method = ARHMMModes(n_restarts=1, num_em_iters=30, seed=0).fit(dataset)
    preds = [method.predict_modes(ep) for ep in test]
    true = [ep.transition_modes for ep in test]
    aligned = score_episodes(true, preds)["accuracy"]
    early = score_episodes([t[1:] for t in true], [p[:-1] for p in preds])["accuracy"]
    late = score_episodes([t[:-1] for t in true], [p[1:] for p in preds])["accuracy"]
    assert aligned > max(early, late)


@pytest.mark.parametrize("cls", [SLDSModes, RSLDSModes], ids=["slds", "rslds"])
def test_slds_beats_random(cls, toy, random_score):
    dataset, test = toy
    method = cls(n_restarts=2, num_iters=8, init_em_iters=15, posterior_iters=5, seed=0).fit(dataset)
    scores = _score(method, test)
    assert scores["levenshtein_accuracy"] > random_score + 0.2, scores
    info = method.run_info()
    assert info["elbo"] == max(info["restart_scores"]) and info["iterations"] == [8, 8]


def test_max_fit_seconds_stops_early(toy):
    dataset, _ = toy
    method = SLDSModes(n_restarts=3, num_iters=50, init_em_iters=5, max_fit_seconds=0.01, seed=0).fit(dataset)
    info = method.run_info()
    assert info["stopped_early"] and len(info["restart_scores"]) == 1 and info["iterations"][0] < 50


def test_fit_is_deterministic_and_leaves_global_rng(toy):
    dataset, test = toy
    state = np.random.get_state()[1].copy()
    a = ARHMMModes(n_restarts=1, num_em_iters=5, seed=3).fit(dataset)
    assert np.array_equal(np.random.get_state()[1], state)
    b = ARHMMModes(n_restarts=1, num_em_iters=5, seed=3).fit(dataset)
    assert a.run_info()["log_probability"] == b.run_info()["log_probability"]
    assert np.array_equal(a.predict_modes(test[0]), b.predict_modes(test[0]))


def test_frozen_emissions_stay_identity(toy):
    dataset, _ = toy
    small = ModeDataset(offline=dataset.offline[:2], active=[], n_modes=2, env_id=ENV)
    frozen = SLDSModes(n_restarts=1, num_iters=2, init_em_iters=2, learn_emissions=False).fit(small).model_
    np.testing.assert_array_equal(frozen.emissions.Cs[0], np.eye(2))
    learned = SLDSModes(n_restarts=1, num_iters=2, init_em_iters=2).fit(small).model_
    assert not np.allclose(learned.emissions.Cs[0], np.eye(2))


def test_emission_start_is_identity_pca_or_padded():
    from methods.ssm_models import _emission_start

    rng = np.random.default_rng(0)
    y = rng.standard_normal((500, 3)) * np.array([3.0, 1.0, 0.1])  # variance mostly along dim 0
    np.testing.assert_array_equal(_emission_start([y], 3, 3), np.eye(3))
    np.testing.assert_array_equal(_emission_start([y], 3, 5), np.hstack([np.eye(3), np.zeros((3, 2))]))
    c = _emission_start([y[:200], y[200:]], 3, 1)
    assert c.shape == (3, 1) and abs(abs(c[0, 0]) - 1.0) < 0.01  # the leading principal direction


@pytest.mark.parametrize("d", [1, 3])
def test_slds_latent_dim_sets_the_latent_size(toy, d):
    dataset, test = toy
    small = ModeDataset(offline=dataset.offline[:2], active=[], n_modes=2, env_id=ENV)
    method = SLDSModes(latent_dim=d, n_restarts=1, num_iters=2, init_em_iters=2, posterior_iters=2).fit(small)
    assert method.model_.D == d and method.model_.emissions.Cs.shape == (1, 2, d)
    assert method.predict_modes(test[0]).shape == (len(test[0]),)


def test_arhmm_lags_set_the_autoregression_order(toy):
    dataset, test = toy
    method = ARHMMModes(lags=2, n_restarts=1, num_em_iters=3).fit(dataset)
    assert method.model_.observations.lags == 2
    assert method.predict_modes(test[0]).shape == (len(test[0]),)


def _recurrent_problem(kappa: float = 0.0, l2: float = 0.0):
    """ssm RecurrentTransitions at random parameters with random expected transition counts."""
    import ssm

    rng = np.random.default_rng(0)
    k, d, m, lengths = 3, 4, 2, (40, 70)
    trans = ssm.transitions.RecurrentTransitions(k, d, M=m, kappa=kappa)
    trans.l2_penalty = l2
    trans.log_Ps, trans.Ws, trans.Rs = rng.normal(size=(k, k)), rng.normal(size=(k, m)), rng.normal(size=(k, d))
    datas = [rng.normal(size=(n, d)) for n in lengths]
    inputs = [rng.normal(size=(n, m)) for n in lengths]
    joints = [rng.random(size=(n - 1, k, k)) for n in lengths]
    expectations = [(None, j / j.sum((1, 2), keepdims=True), None) for j in joints]
    return trans, expectations, datas, inputs


@pytest.mark.parametrize(("kappa", "l2"), [(0.0, 0.0), (5.0, 0.3)])
def test_recurrent_gradient_matches_autograd_of_ssm_objective(kappa, l2):
    import copy

    import autograd.numpy as anp
    from autograd import grad

    from methods import _ssm_recurrent

    trans, expectations, datas, inputs = _recurrent_problem(kappa, l2)
    n_steps = sum(len(d) for d in datas)

    def ssm_objective(params):  # ssm's Transitions.m_step objective, written out
        t = copy.deepcopy(trans)
        t.params = params
        total = t.log_prior()
        for data, u, (_, joint, _) in zip(datas, inputs, expectations, strict=True):
            total = total + anp.sum(joint * t.log_transition_matrices(data, u, None, None))
        return -total / n_steps

    value, grads = _ssm_recurrent.objective_and_gradient(trans, *_ssm_recurrent._stack(expectations, datas, inputs),
                                                         n_steps)
    assert value == pytest.approx(ssm_objective(trans.params), rel=1e-12)
    for ours, theirs in zip(grads, grad(ssm_objective)(trans.params), strict=True):
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-13)


def test_recurrent_m_step_reaches_ssm_optimum_and_is_wired_into_rslds(toy):
    import copy

    from methods import _ssm_recurrent

    trans, expectations, datas, inputs = _recurrent_problem(kappa=2.0)
    ours, theirs = copy.deepcopy(trans), copy.deepcopy(trans)
    _ssm_recurrent.fast_recurrent(type("Model", (), {"transitions": ours})())
    nones = [None] * len(datas)
    ours.m_step(expectations, datas, inputs, nones, nones)
    theirs.m_step(expectations, datas, inputs, nones, nones)
    for a, b in zip(ours.params, theirs.params, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)
    assert not np.allclose(ours.Rs, trans.Rs)  # it moved

    dataset, _ = toy
    model = RSLDSModes(n_restarts=1, num_iters=2, init_em_iters=2, seed=0).fit(dataset).model_
    assert type(model.transitions).__name__ == "FastRecurrentTransitions"
    import pickle

    assert type(pickle.loads(pickle.dumps(model)).transitions) is type(model.transitions)
    plain = SLDSModes(n_restarts=1, num_iters=2, init_em_iters=2, seed=0).fit(dataset).model_
    assert type(plain.transitions).__name__ == "StationaryTransitions"
