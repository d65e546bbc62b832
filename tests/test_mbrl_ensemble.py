"""MBRL's probabilistic ensemble (methods/mbrl.py) on a tiny linear system
o' = o + 0.1 A o + 0.1 B a + noise: hold-out training with early stopping and best-snapshot
restore, elites, soft log-variance bounds, and rollout steps that run one elite per row."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch

from bench.episode import Episode
from methods.mbrl import MBRL, EnsembleDynamics
from methods.model_based import ModelBasedSAC

torch.set_num_threads(1)

OBS, ACT = 3, 2
SMALL = dict(width=32, depth=2, batch_size=128)  # seconds, not minutes


def linear_data(n: int, seed: int = 0, noise: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    sys_rng, rng = np.random.default_rng(123), np.random.default_rng(seed)
    A, B = sys_rng.normal(size=(OBS, OBS)), sys_rng.normal(size=(OBS, ACT))
    obs, act = rng.normal(size=(n, OBS)), rng.uniform(-1, 1, size=(n, ACT))
    return obs, act, obs + 0.1 * obs @ A.T + 0.1 * act @ B.T + noise * rng.normal(size=(n, OBS))


def fit(seed: int = 0, n: int = 1000, max_steps: int = 10_000, **kwargs) -> tuple[EnsembleDynamics, dict]:
    data = linear_data(n)
    wm = EnsembleDynamics(OBS, ACT, seed=seed, **{**SMALL, **kwargs})
    wm.fit_scalers(*data)
    return wm, wm.fit(*data, max_steps)


@pytest.fixture(scope="module")
def trained():
    wm, result = fit(max_epochs=300)
    return SimpleNamespace(wm=wm, fit=result, data=linear_data(1000))


def holdout(wm: EnsembleDynamics, data) -> tuple[torch.Tensor, torch.Tensor]:
    x, y = wm._data(*data)
    held = torch.as_tensor(wm.holdout_mask(len(x)))
    return x[held], y[held]


def member_predictions(wm: EnsembleDynamics, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
    """(E, B, obs_dim) each member's mean next observation."""
    x, _ = wm._data(obs, act, obs)
    with torch.no_grad():
        means = torch.stack([wm.net.member(k, x)[0] for k in range(wm.ensemble_size)])
    return obs + (means * wm.out_std + wm.out_mean).numpy()


def test_holdout_is_a_fixed_capped_fraction_that_keeps_rows_as_data_grow():
    wm = EnsembleDynamics(OBS, ACT, seed=0, max_holdout=150, **SMALL)
    small, large = wm.holdout_mask(500), wm.holdout_mask(2000)
    np.testing.assert_array_equal(small, large[:500])
    assert 0.15 < small.mean() < 0.25 and large.sum() == 150
    assert wm.holdout_mask(5).sum() >= 1 and not wm.holdout_mask(2).all()


def test_holdout_rows_are_never_trained_on():
    data = linear_data(400)
    wm = EnsembleDynamics(OBS, ACT, seed=0, **SMALL)
    wm.fit_scalers(*data)
    seen, loss = [], wm._loss
    wm._loss = lambda x, y: seen.append(x.reshape(-1, OBS + ACT)) or loss(x, y)
    wm.fit(*data, max_steps=20)
    x, _ = wm._data(*data)
    held = wm.holdout_mask(len(x))
    rows = {tuple(r) for r in torch.cat(seen).numpy().tolist()}
    assert not rows & {tuple(r) for r in x[held].numpy().tolist()}
    assert rows <= {tuple(r) for r in x[~held].numpy().tolist()}


def test_holdout_loss_decreases_over_training(trained):
    history = trained.fit["holdout_history"]
    assert history.shape == (trained.fit["epochs"] + 1, 7)
    assert (history[1:].min(axis=0) < 0.2 * history[1]).all(), history[[1, -1]]


def test_early_stopping_stops_before_the_cap_and_restores_the_best_snapshot(trained):
    wm, result = trained.wm, trained.fit
    assert wm.patience <= result["epochs"] < 300 and result["steps"] < 10_000
    restored = wm.member_mse(*holdout(wm, trained.data))
    np.testing.assert_allclose(restored, wm.holdout_mse_, rtol=1e-6)
    history = result["holdout_history"]
    assert not np.array_equal(history[-1], wm.holdout_mse_)  # the last epoch's weights were replaced
    assert np.isin(wm.holdout_mse_, history).all()  # each member's restored score is one it reached
    assert (wm.holdout_mse_ <= history.min(axis=0) * 1.0101).all()  # within the 1% improvement rule


def test_elites_are_the_members_with_the_lowest_holdout_loss(trained):
    wm = trained.wm
    scores = wm.member_mse(*holdout(wm, trained.data))
    assert len(wm.elites_) == wm.n_elites == 5
    assert set(wm.elites_.tolist()) == set(np.argsort(scores)[:5].tolist())
    assert np.all(np.diff(scores[wm.elites_]) >= 0)  # best first
    assert trained.fit["holdout_mse"] == pytest.approx(scores[wm.elites_].mean(), rel=1e-6)


def test_sampled_step_runs_one_elite_per_row(trained):
    wm, (obs, act, _) = trained.wm, linear_data(300, seed=7)
    obs, act = obs.astype(np.float32), act.astype(np.float32)
    elites, logvar_bounds = wm.elites_, (wm.net.max_logvar.detach().clone(), wm.net.min_logvar.detach().clone())
    try:
        wm.elites_ = np.array([1, 4, 6])
        with torch.no_grad():  # std ~ e^-15: a sample is its member's mean
            wm.net.max_logvar.fill_(-30.0)
            wm.net.min_logvar.fill_(-40.0)
        pred, state = wm.step(None, obs, act, np.random.default_rng(0))
        members = member_predictions(wm, obs, act)
    finally:
        wm.elites_ = elites
        with torch.no_grad():
            wm.net.max_logvar.copy_(logvar_bounds[0])
            wm.net.min_logvar.copy_(logvar_bounds[1])
    assert state is None and pred.shape == obs.shape and pred.dtype == np.float32
    gaps = np.abs(members - pred).max(axis=2)  # (E, B)
    chosen = gaps.argmin(axis=0)
    assert (gaps[chosen, np.arange(len(obs))] < 1e-5).all()
    assert set(chosen.tolist()) == {1, 4, 6}  # every elite used, never a non-elite
    assert (np.sort(gaps, axis=0)[1] > 1e-4).all()  # the members are distinguishable


def test_sampled_step_draws_from_the_members_gaussian(trained):
    wm = trained.wm
    obs, act = np.zeros((4000, OBS), np.float32), np.zeros((4000, ACT), np.float32)
    elites = wm.elites_
    try:
        wm.elites_ = np.array([2])
        pred, _ = wm.step(None, obs, act, np.random.default_rng(0))
    finally:
        wm.elites_ = elites
    x, _ = wm._data(obs[:1], act[:1], obs[:1])
    with torch.no_grad():
        mean, logvar = wm.net.member(2, x)
    mean = (mean * wm.out_std + wm.out_mean).numpy()[0]
    std = (torch.exp(0.5 * logvar) * wm.out_std).numpy()[0]
    z = (pred - mean) / std
    assert np.abs(z.mean(axis=0)).max() < 0.1 and np.abs(z.std(axis=0) - 1).max() < 0.05


def test_step_without_rng_is_the_deterministic_elite_mean(trained):
    wm, (obs, act, _) = trained.wm, linear_data(50, seed=8)
    obs, act = obs.astype(np.float32), act.astype(np.float32)
    pred, _ = wm.step(None, obs, act)
    np.testing.assert_array_equal(pred, wm.step(None, obs, act)[0])
    members = member_predictions(wm, obs, act)
    np.testing.assert_allclose(pred, members[wm.elites_].mean(axis=0), atol=1e-5)
    assert not np.allclose(pred, members.mean(axis=0), atol=1e-5)  # the non-elites are left out


def test_logvar_stays_within_the_learned_soft_bounds(trained):
    wm = trained.wm
    x, _ = wm._data(*linear_data(200, seed=9))
    net = wm.net
    # The soft upper bound overshoots max by softplus(min - max), about e^-10.
    upper = (net.max_logvar + torch.nn.functional.softplus(net.min_logvar - net.max_logvar)).detach() + 1e-6
    with torch.no_grad():
        for scale in (1.0, 1e3):  # in and far out of distribution
            _, logvar = net(scale * x.expand(wm.ensemble_size, -1, -1))
            assert (logvar >= net.min_logvar).all() and (logvar <= upper).all()
        raw = torch.linspace(-1e4, 1e4, 2 * OBS * 101).reshape(1, 101, 2 * OBS).expand(wm.ensemble_size, -1, -1)
        _, logvar = net._bound(raw, net.max_logvar, net.min_logvar)  # any head output, however wild
        assert (logvar >= net.min_logvar).all() and (logvar <= upper).all()
    # Learned bounds: both moved from their starts (0.5, -10) towards each other; without the
    # regulariser the NLL alone pushes min down.
    assert (net.max_logvar < 0.5).all() and (net.min_logvar > -10).all()
    assert (net.min_logvar < net.max_logvar - 5).all()


def test_same_seed_same_predictions():
    obs, act, _ = (v.astype(np.float32) for v in linear_data(64, seed=10))

    def predictions(seed: int) -> np.ndarray:
        wm, _ = fit(seed=seed, n=400, max_steps=60)
        return np.stack([wm.step(None, obs, act)[0], wm.step(None, obs, act, np.random.default_rng(3))[0]])

    first = predictions(0)
    np.testing.assert_array_equal(first, predictions(0))
    assert not np.allclose(first, predictions(1))


def test_update_records_holdout_epochs_and_elites(monkeypatch):
    monkeypatch.setattr(ModelBasedSAC, "run_info", lambda self: {})  # no SAC run here
    obs, act, nxt = linear_data(600)
    episodes = [Episode.from_arrays(np.concatenate([obs[i : i + 100], nxt[i + 99 : i + 100]]), act[i : i + 100],
                                    np.zeros(100), np.zeros(100, bool), np.eye(1, 100, 99, dtype=bool)[0], None)
                for i in range(0, 600, 100)]
    space = SimpleNamespace(observation_space=gym.spaces.Box(-1, 1, (OBS,)), action_space=gym.spaces.Box(-1, 1, (ACT,)))
    method = MBRL(model_width=32, model_depth=2, model_train_steps=40, seed=0)
    method.wm_ = method._init_world_model(None, space)
    method._update_world_model(episodes[:3], 300)
    method._update_world_model(episodes, 600)
    info = {k: v for k, v in method.run_info().items() if k.startswith("model_")}
    assert len(info["model_holdout_mse"]) == len(info["model_epochs"]) == len(info["model_elites"]) == 2
    assert len(info["model_new_data_mse"]) == 1 and all(s <= 40 for s in info["model_steps"])
    assert info["model_elites"][-1] == method.wm_.elites_.tolist() and len(info["model_elites"][-1]) == 5
    with pytest.raises(ValueError, match="n_elites"):
        MBRL(ensemble_size=3, n_elites=5).make_dynamics(OBS, ACT)
