from __future__ import annotations

import pytest

from bench.hparams import HParamError, parse_overrides, resolve, split_overrides


def test_yaml_then_overrides_resolve_in_order():
    params = resolve("hmm", "pointmass")
    assert params["n_iter"] == 100 and params["n_restarts"] == 3 and "seed" not in params
    params = resolve("hmm", "pointmass", {"n_iter": 7, "tol": 1})
    assert params["n_iter"] == 7 and params["tol"] == 1.0 and isinstance(params["tol"], float)


@pytest.mark.parametrize("override, message", [
    ({"n_itr": 5}, "unknown hyperparameter 'n_itr'"),
    ({"n_iter": "many"}, "n_iter must be int"),
    ({"n_iter": 2.5}, "n_iter must be int"),
    ({"include_obs": 1}, "include_obs must be bool"),
    ({"seed": 3}, "set by the harness"),
])
def test_bad_overrides_are_clear_errors(override, message):
    with pytest.raises(HParamError, match=message):
        resolve("hmm", "pointmass", override)


def test_parse_overrides_uses_yaml_scalars():
    assert parse_overrides(["a=3", "b=0.5", "c=true", "d=full"]) == {"a": 3, "b": 0.5, "c": True, "d": "full"}
    with pytest.raises(HParamError):
        parse_overrides(["novalue"])


def test_method_prefixed_override_targets_one_method():
    per = split_overrides({"hmm.n_iter": 5, "n_modes": 4}, ["hmm", "random"])
    assert per == {"hmm": {"n_iter": 5, "n_modes": 4}, "random": {"n_modes": 4}}
    with pytest.raises(HParamError):
        split_overrides({"slds.x": 1}, ["hmm"])
