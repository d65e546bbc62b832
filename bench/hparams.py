"""Resolving a method's hyperparameters: signature defaults < the method's YAML ``default`` entry
< its env entry < a named preset < the YAML's ``smoke`` entry (smoke profile only) < ``--set
key=value`` overrides (rl-baselines3-zoo style).

The YAML (``MethodSpec.hparams_file``) holds only what differs from the code's defaults. Besides
env ids it has these sections:

- ``presets``: name -> hyperparameters, named configurations beyond the default (what a README
  would otherwise spell as ``--set`` chains); ``bench run --preset NAME`` applies one. A preset's
  ``base: OTHER`` starts it from another preset's values (its own values win), so a preset that
  extends another states only what it changes; ``presets`` returns them expanded.
- ``best``: env id -> the preset that is the env's best known configuration (``--preset best``);
  an env without one runs its default there.
- ``smoke``: budgets for the smoke profile, applied over the env entry and any preset, so smoke
  runs (the test suite's) stay small by construction whatever a tuning wrote for ``quick``.
- ``search_space``: what ``bench tune`` may search (``bench.tune``). A
method with several tasks lists the hyperparameters only one task reads in its class's
``task_params``; a run of another task neither records them nor rejects them.

Two values are resolved per env when a run is built (``run_params``): ``n_modes: null`` is the
env's mode count and ``obs_dims`` / ``error_dims: dynamics`` the env's ``dynamics_dims`` (the observation dims
whose change carries the dynamics; all dims where an env names none).

A hyperparameter added to a method after records of it existed is listed, with the value that
reproduces the earlier runs, in its spec's ``added_params``; ``canonical`` drops it at that
value, so a run id, a resumed matrix and a leaderboard configuration treat a run recorded with
it and one recorded before it as the same configuration.

Ranges and choices are declared next to the hyperparameters, in the spirit of scikit-learn's
``_parameter_constraints``: a method class's ``param_constraints`` maps a name to one constraint
or a tuple of alternatives, and a value is valid when any alternative accepts it. An alternative
is an interval in mathematical notation (``"[1, inf)"``, ``"(0, 1]"``; for numbers, bools
excluded), a set of allowed values (``{"viterbi", "filter"}``), or ``None``. ``resolve`` checks
every resolved value, so a bad one fails before any run.
"""

from __future__ import annotations

import copy
import functools
import inspect
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bench import suite
from bench.registry import load_entry_point

HARNESS_OWNED = ("seed",)  # set per run by the harness, never by the user
# YAML keys that are not env ids
SECTIONS = ("default", "presets", "best", "smoke", "search_space", "search_space_by_env")
BEST = "best"  # --preset best: each env's own best known preset
BASE = "base"  # a preset's key naming the preset it extends
DYNAMICS = "dynamics"
DIMS_PARAMS = ("obs_dims", "error_dims")  # observation-dim lists that may read "dynamics"


class HParamError(ValueError):
    """An unknown hyperparameter, a value of the wrong type or outside its declared constraints, or a
    malformed override."""


def signature_defaults(cls: type) -> dict[str, Any]:
    params = inspect.signature(cls.__init__).parameters
    return {n: p.default for n, p in params.items() if n != "self" and p.kind is p.POSITIONAL_OR_KEYWORD}


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["k=v", ...]`` -> {k: YAML-parsed v}."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise HParamError(f"--set expects key=value, got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise HParamError(f"--set {key}: cannot parse value {value!r}") from None
    return out


def split_overrides(overrides: dict[str, Any], method_ids: list[str]) -> dict[str, dict[str, Any]]:
    """``{"k": v, "hmm.k2": w}`` -> per-method overrides; a bare key applies to every method.

    A method-prefixed key beats the same bare key whatever their order on the command line.
    """
    per: dict[str, dict[str, Any]] = {m: {} for m in method_ids}
    # The last dot: a method given by its class path ("pkg.module:Class.k") has dots of its own.
    for key, value in overrides.items():
        target, dot, _ = key.rpartition(".")
        if dot and target not in per:
            raise HParamError(f"--set {key}: method {target!r} is not in this run")
        if not dot:
            for m in method_ids:
                per[m][key] = value
    for key, value in overrides.items():
        target, dot, name = key.rpartition(".")
        if dot:
            per[target][name] = value
    return per


def _coerce(method: str, key: str, value: Any, default: Any) -> Any:
    if default is None or default is inspect.Parameter.empty or value is None:
        return value
    expected = type(default)
    if expected is bool:
        if isinstance(value, bool):
            return value
    elif expected is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif expected is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(value, expected):
        return value
    raise HParamError(
        f"{method}: {key} must be {expected.__name__}, got {type(value).__name__} {value!r}"
    )


_INTERVAL = re.compile(r"^([\[(])\s*(\S+?)\s*,\s*(\S+?)\s*([\])])$")


def _in_interval(interval: str, value: Any) -> bool:
    match = _INTERVAL.match(interval)
    if match is None:
        raise ValueError(f"malformed interval {interval!r}; write e.g. '[1, inf)'")
    left, low, high, right = match.groups()
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        return False
    low_ok = value >= float(low) if left == "[" else value > float(low)
    return low_ok and (value <= float(high) if right == "]" else value < float(high))


def _accepts(alternative: Any, value: Any) -> bool:
    if alternative is None:
        return value is None
    if isinstance(alternative, str):
        return _in_interval(alternative, value)
    return isinstance(value, (str, int, float)) and not isinstance(value, bool) and value in alternative


def _describe(alternative: Any) -> str:
    if alternative is None:
        return "None"
    if isinstance(alternative, str):
        return f"in {alternative}"
    return "one of " + ", ".join(repr(v) for v in sorted(alternative, key=str))


def check_constraints(method_id: str, cls: type, params: dict[str, Any], sources: dict[str, str]) -> None:
    """Raise HParamError on the first value that no alternative of its constraint accepts."""
    for key, constraint in getattr(cls, "param_constraints", {}).items():
        if key not in params:
            continue  # another task's hyperparameter
        alternatives = constraint if isinstance(constraint, tuple) else (constraint,)
        if not any(_accepts(a, params[key]) for a in alternatives):
            allowed = " or ".join(_describe(a) for a in alternatives)
            raise HParamError(f"{method_id}: {key} must be {allowed}, got {params[key]!r} "
                              f"({sources.get(key, 'code default')})")


def method_class(method_id: str) -> type:
    return load_entry_point(suite.methods().spec(method_id).entry_point)


@functools.lru_cache(maxsize=64)
def _parse(text: str) -> dict[str, Any]:
    return yaml.safe_load(text) or {}


def _table(method_id: str) -> tuple[str, dict[str, Any]]:
    path = suite.methods().spec(method_id).hparams_file
    if path is None or not Path(path).exists():
        return f"{method_id} hyperparameters", {}
    # Keyed by the file's text, so an edited YAML is read again; a board resolves thousands of
    # records and parsing dominated it. A copy, as callers may change what they get.
    return Path(path).name, copy.deepcopy(_parse(Path(path).read_text()))


def presets(method_id: str) -> dict[str, dict[str, Any]]:
    """The method's named presets (its YAML's ``presets`` section), each with its ``base`` chain
    expanded (module doc); an unknown base or a cycle is an HParamError."""
    declared = _table(method_id)[1].get("presets") or {}

    def expand(name: str, chain: tuple[str, ...]) -> dict[str, Any]:
        if name in chain:
            raise HParamError(f"{method_id}: preset {name!r} extends itself ({' -> '.join(chain + (name,))})")
        if name not in declared:
            raise HParamError(f"{method_id}: preset {chain[-1]!r} extends unknown preset {name!r}")
        own = dict(declared[name] or {})
        base = own.pop(BASE, None)
        return {**expand(str(base), chain + (name,)), **own} if base is not None else own

    return {name: expand(name, ()) for name in declared}


def best_preset(method_id: str, env_id: str) -> str:
    """The preset named as the env's best known configuration, or ``""`` (the default is)."""
    return str((_table(method_id)[1].get(BEST) or {}).get(env_id) or "")


def preset_name(method_id: str, env_id: str, preset: str | None) -> str:
    """The concrete preset a run uses: ``best`` -> the env's own (``""`` where it has none);
    an unknown name is an HParamError."""
    if not preset:
        return ""
    name = best_preset(method_id, env_id) if preset == BEST else preset
    if name and name not in presets(method_id):
        known = ", ".join(sorted(presets(method_id))) or "none"
        raise HParamError(f"{method_id}: unknown preset {name!r}; its presets: {known}")
    return name


def split_presets(items: list[str], method_ids: list[str]) -> dict[str, str]:
    """``--preset NAME`` / ``--preset METHOD.NAME`` values -> the preset each method runs (``""``:
    none). A bare name applies to every method that declares it (``best`` to every method); it is
    an error when no method of the run declares it."""
    per = {m: "" for m in method_ids}
    for item in items:
        target, dot, name = item.rpartition(".") if "." in item else ("", "", item)
        if dot:
            if target not in per:
                raise HParamError(f"--preset {item}: method {target!r} is not in this run")
            per[target] = name
            continue
        users = [m for m in method_ids if name == BEST or name in presets(m)]
        if not users:
            raise HParamError(f"--preset {name}: no method of this run declares it")
        for m in users:
            per[m] = name
    return per


def resolve(method_id: str, env_id: str, overrides: dict[str, Any] | None = None,
            task: str = "modes", preset: str = "", profile: str | None = None) -> dict[str, Any]:
    """The full keyword arguments (except harness-owned ones) the method is built with for
    ``task``; ``preset``: a concrete name (``preset_name``), ``profile``: the run's (its YAML
    entry, ``smoke`` only, is a layer)."""
    cls = method_class(method_id)
    defaults = signature_defaults(cls)
    other_tasks = {p for t, names in getattr(cls, "task_params", {}).items() if t != task for p in names}
    name, table = _table(method_id)
    preset_layer = presets(method_id)[preset] if preset else {}
    profile_layer = (table.get("smoke") or {}) if profile == "smoke" else {}
    layers = [table.get("default") or {}, table.get(env_id) or {}, preset_layer, profile_layer, overrides or {}]
    labels = (f"{name} default", f"{name} {env_id}", f"{name} preset {preset}", f"{name} smoke", "--set")
    resolved = {k: v for k, v in defaults.items() if k not in HARNESS_OWNED and k not in other_tasks}
    sources: dict[str, str] = {}
    for source, layer in zip(labels, layers):
        for key, value in layer.items():
            if key in HARNESS_OWNED:
                raise HParamError(f"{method_id}: {key} is set by the harness ({source})")
            if key not in defaults:
                raise HParamError(
                    f"{method_id}: unknown hyperparameter {key!r} ({source}); known: {', '.join(sorted(defaults))}"
                )
            if key in other_tasks:
                continue
            resolved[key] = _coerce(method_id, key, value, defaults[key])
            sources[key] = source
    missing = [k for k, v in resolved.items() if v is inspect.Parameter.empty]
    if missing:
        raise HParamError(f"{method_id}: no value for {', '.join(missing)}")
    check_constraints(method_id, cls, resolved, sources)
    return resolved


@functools.cache
def _obs_size(env_id: str) -> int:
    """The observation size, read off the env's active variant (only to check explicit dims)."""
    from bench.rollout import make_env

    env = make_env(env_id, suite.envs().spec(env_id).active_variant[0])
    try:
        agents = getattr(env, "possible_agents", None)
        space = env.observation_space(agents[0]) if agents else env.observation_space
        return int(np.prod(space.shape))
    finally:
        env.close()


def env_dynamics_dims(env_id: str) -> tuple[int, ...] | None:
    """The env's ``dynamics_dims`` (its spec's), or None where it names none."""
    return suite.envs().spec(env_id).dynamics_dims


def _env_dims(method_id: str, env_id: str, key: str, value: Any) -> list[int] | None:
    """An ``obs_dims`` / ``error_dims`` value as the env's dims: ``dynamics`` -> its
    ``dynamics_dims``; refused where the env names none or a dim is outside its observation."""
    if value is None:
        return None
    if value == DYNAMICS:
        dynamics = env_dynamics_dims(env_id)
        if dynamics is None:
            raise HParamError(f"{method_id}: {key}=dynamics, but env {env_id!r} names no dynamics_dims")
        return list(dynamics)
    if not isinstance(value, (list, tuple)) or not value or \
            not all(isinstance(d, int) and not isinstance(d, bool) for d in value):
        raise HParamError(f"{method_id}: {key} must be a non-empty list of observation dims or "
                          f"{DYNAMICS!r}, got {value!r}")
    size = _obs_size(env_id)
    bad = [d for d in value if not 0 <= d < size]
    if bad:
        raise HParamError(f"{method_id}: {key} dim {bad[0]} does not exist in env {env_id!r} "
                          f"(observation dims 0..{size - 1})")
    return list(value)


def run_params(method_id: str, env_id: str, overrides: dict[str, Any] | None = None,
               task: str = "modes", preset: str = "", profile: str | None = None) -> dict[str, Any]:
    """The hyperparameters a run records: resolved, with the env's values filled in (module doc)."""
    params = resolve(method_id, env_id, overrides, task, preset, profile)
    if "n_modes" in params and params["n_modes"] is None:
        params["n_modes"] = suite.envs().spec(env_id).n_modes
    for key in DIMS_PARAMS:
        if key in params:
            params[key] = _env_dims(method_id, env_id, key, params[key])
    return canonical(method_id, params)


def canonical(method_id: str, params: dict[str, Any]) -> dict[str, Any]:
    """``params`` without the method's ``added_params`` that hold the value the runs before them
    had (module doc); unchanged for a method no longer registered."""
    methods = suite.methods()
    added = methods.spec(method_id).added_params if method_id in methods else {}
    return {k: v for k, v in params.items() if k not in added or as_recorded(v) != as_recorded(added[k])}


def as_recorded(value: Any) -> Any:
    return json.loads(json.dumps(value))  # as a record stores it: tuples are lists


def settings(method_id: str, env_id: str, params: dict[str, Any], task: str = "modes",
             profile: str | None = None) -> str:
    """The hyperparameters that differ from the current defaults for (method, env, task), as
    ``k=v;...``; ``default`` when none differ; ``?`` when the defaults cannot be resolved (a
    method since removed, or a hyperparameter it no longer has). Stored in the record when it
    is made (``RunSpec.settings``); the boards read it from the records (``leaderboard.settings_labels``)."""
    try:
        defaults = as_recorded(run_params(method_id, env_id, task=task, profile=profile))
        known = signature_defaults(method_class(method_id))
    except (KeyError, ValueError):
        return "?"
    if set(params) - set(known):
        return "?"

    def text(v: Any) -> str:
        return v if isinstance(v, str) else json.dumps(v, separators=(",", ":"))

    # A hyperparameter the record lacks but the method has added since ran at its earlier value
    # (``canonical`` drops it there): a run recorded with sac_trainer=sb3 is not the stacked default.
    added = {k: v for k, v in suite.methods().spec(method_id).added_params.items() if k in defaults}
    params = as_recorded({**added, **params})
    diff = [f"{k}={text(v)}" for k, v in sorted(params.items()) if defaults.get(k, object()) != v]
    return ";".join(diff) or "default"
