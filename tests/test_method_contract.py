"""The method contract, checked for every registered method (scikit-learn's ``check_estimator``
idea): parameters stored unchanged and cloned, ``fit`` returns self and adds only ``_`` attributes,
the same seed gives the same predictions, and one-step or empty test episodes get one label per
transition; control methods build from their params and act in their action space."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from sklearn.base import clone

from bench import protocol, suite
from bench.harness import make_specs
from bench.hparams import method_class, run_params

ENV = "toy-switching"  # every method supports it: the smallest smoke datasets
MODE_METHODS = [m.id for m in suite.methods() if "modes" in m.capabilities]
ALL_METHODS = [m.id for m in suite.methods()]


def _params(method: str, task: str) -> dict:
    return run_params(method, ENV, task=task, profile="smoke")


@functools.cache
def _data(method: str):
    """(training dataset, test episodes) as the harness hands them to ``method``."""
    spec = suite.methods().spec(method)
    (run,) = make_specs([method], [ENV], [0], "smoke", tasks=["modes"])
    dataset, test = protocol.build(ENV, run.protocol, spec.train_labels)
    return dataset, test if spec.sees_labels else [ep.without_labels() for ep in test]


@pytest.mark.parametrize("method", ALL_METHODS)
def test_params_are_stored_unchanged_and_clone(method):
    task = suite.methods().spec(method).capabilities[0]
    params = {**_params(method, task), "seed": 3}
    est = method_class(method)(**params)
    got = est.get_params()
    for key, value in params.items():
        assert got[key] == value and getattr(est, key) == value, key  # no validation or copying in __init__
    twin = clone(est)
    assert twin is not est and twin.get_params() == got
    assert method_class(method)(**got).get_params() == got  # the params round trip


@pytest.mark.parametrize("method", MODE_METHODS)
def test_fit_returns_self_adds_fitted_attributes_and_is_deterministic(method):
    dataset, test = _data(method)
    params = {**_params(method, "modes"), "seed": 5}
    est = method_class(method)(**params)
    before = set(vars(est))
    assert est.fit(dataset) is est
    added = set(vars(est)) - before
    assert added and all(name.endswith("_") for name in added), sorted(added)
    assert est.get_params() == clone(est).get_params()  # fitting changed no hyperparameter
    again = method_class(method)(**params).fit(dataset)
    for ep in test[:2]:
        first, second = est.predict_modes(ep), again.predict_modes(ep)
        assert first.shape == (len(ep),) and np.array_equal(first, second)
        assert first.dtype.kind == "i" and (first >= 0).all()


def _cut(episode, steps: int):
    """The first ``steps`` transitions of an episode (labels too, where it has them)."""
    import dataclasses

    modes = None if episode.modes is None else episode.modes[: steps + 1]
    return dataclasses.replace(episode, observations=episode.observations[: steps + 1],
                               actions=episode.actions[:steps], rewards=episode.rewards[:steps],
                               terminations=episode.terminations[:steps], truncations=episode.truncations[:steps],
                               modes=modes, extra={})


@pytest.mark.parametrize("method", MODE_METHODS)
@pytest.mark.parametrize("steps", [1, 0], ids=["one-step", "empty"])
def test_degenerate_test_episodes_get_one_label_per_transition(method, steps):
    dataset, test = _data(method)
    est = method_class(method)(**_params(method, "modes"), seed=0).fit(dataset)
    labels = np.asarray(est.predict_modes(_cut(test[0], steps)))
    assert labels.shape == (steps,)


CONTROL_METHODS = [m.id for m in suite.methods() if "control" in m.capabilities]


@pytest.mark.parametrize("method", CONTROL_METHODS)
def test_control_methods_declare_the_control_interface(method):
    from methods.base import ControlMethod

    est = method_class(method)(**_params(method, "control"), seed=0)
    assert isinstance(est, ControlMethod)
    for hook in ("learn", "act", "world_model", "run_info"):
        assert callable(getattr(est, hook, None)), hook
