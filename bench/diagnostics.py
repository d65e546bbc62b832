"""Environment diagnostics: are the ground-truth modes identifiable, and distinct, from single
transitions? Used by the env contract tests and by ``bench diagnose``.

Both train on the offline variants and score on the held-out active variant, so a mode cannot
be recognised by where it lies on a training layout.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from bench.episode import Episode, transition_features
from bench.rollout import dynamics_dims  # noqa: F401  (an env fact; the env tests read it here)


def _xy(episodes: Sequence[Episode]) -> tuple[np.ndarray, np.ndarray]:
    return transition_features(episodes), np.concatenate([e.transition_modes for e in episodes])


def mode_classifiers(seed: int = 0) -> dict[str, object]:
    """The supervised mode classifiers on [o, a, o' - o] (unfitted): QDA and a random forest."""
    return {
        "qda": make_pipeline(StandardScaler(), QuadraticDiscriminantAnalysis(reg_param=1e-3)),
        "forest": RandomForestClassifier(n_estimators=100, min_samples_leaf=2, n_jobs=1, random_state=seed),
    }


def identifiability(offline: Sequence[Episode], active: Sequence[Episode], seed: int = 0) -> dict[str, float]:
    """Supervised mode accuracy on the active variant from [o, a, o' - o].

    The better of a random forest and QDA counts: modes that differ in linear dynamics differ in
    the class-conditional covariance of (o, a, o' - o), which QDA models exactly and axis-aligned
    forest splits approximate poorly (on pointmass a forest reached 0.80, QDA 0.99); forests suit
    nonlinear, contact-rich modes.

    Returns:
        {"accuracy", "forest", "qda", "majority_share"}.
    """
    x, y = _xy(offline)
    xt, yt = _xy(active)
    scores = {name: float(np.mean(clf.fit(x, y).predict(xt) == yt)) for name, clf in mode_classifiers(seed).items()}
    return {"accuracy": max(scores.values()), **scores, "majority_share": float(np.bincount(yt).max() / len(yt))}


def observation_identifiability(offline: Sequence[Episode], active: Sequence[Episode],
                                seed: int = 0) -> float:
    """Random-forest mode accuracy on the active variant from o_t alone, no action and no change:
    high where the modes are something the observation shows (``EnvSpec.observational_modes``)."""
    def xy(episodes: Sequence[Episode]) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate([e.observations[:-1] for e in episodes]),
                np.concatenate([e.transition_modes for e in episodes]))

    (x, y), (xt, yt) = xy(offline), xy(active)
    forest = mode_classifiers(seed)["forest"]
    return float(np.mean(forest.fit(x, y).predict(xt) == yt))


def distinctness(offline: Sequence[Episode], active: Sequence[Episode], dims: Sequence[int] | None = None,
                 seed: int = 0) -> dict[int, dict[int, float]]:
    """Per-mode forward models (forests from (o, a) to o' - o, standardised) trained on the offline
    variants; error of every model on each mode's active-variant transitions.

    Args:
        dims: observation dims whose change carries the dynamics (default: all).
    Returns:
        {true mode: {model's mode: mean squared standardised error}}.
    """
    obs_dim = offline[0].observations.shape[1]
    dims = np.arange(obs_dim) if dims is None else np.asarray(dims)
    x, y = _xy(offline)
    xt, yt = _xy(active)
    inputs, targets = x[:, :-obs_dim], x[:, -obs_dim:][:, dims]
    test_inputs, test_targets = xt[:, :-obs_dim], xt[:, -obs_dim:][:, dims]
    scale = targets.std(0) + 1e-8
    targets, test_targets = targets / scale, test_targets / scale
    if targets.shape[1] == 1:  # one dim (a 1-D env): scikit-learn wants a 1-D target
        targets, test_targets = targets[:, 0], test_targets[:, 0]
    models = {int(m): RandomForestRegressor(n_estimators=30, min_samples_leaf=3, n_jobs=1, random_state=seed)
              .fit(inputs[y == m], targets[y == m]) for m in np.unique(y)}
    out = {}
    for m in np.unique(yt):
        sel = yt == m
        out[int(m)] = {k: float(np.mean((mod.predict(test_inputs[sel]) - test_targets[sel]) ** 2))
                       for k, mod in models.items()}
    return out
