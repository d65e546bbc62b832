"""Resolving a method's hyperparameters: signature defaults < ``hparams/<method>.yaml`` default
entry < its env entry < ``--set key=value`` overrides (rl-baselines3-zoo style)."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import yaml

from bench.registry import load_entry_point

HPARAMS_DIR = Path(__file__).resolve().parent.parent / "methods" / "hparams"
HARNESS_OWNED = ("seed",)  # set per run by the harness, never by the user


class HParamError(ValueError):
    """An unknown hyperparameter, a value of the wrong type, or a malformed override."""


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


def resolve(method_id: str, env_id: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The full keyword arguments (except harness-owned ones) the method is built with."""
    from methods import METHODS

    cls = load_entry_point(METHODS.spec(method_id).entry_point)
    defaults = signature_defaults(cls)
    path = HPARAMS_DIR / f"{method_id}.yaml"
    table = yaml.safe_load(path.read_text()) if path.exists() else {}
    table = table or {}
    layers = [table.get("default") or {}, table.get(env_id) or {}, overrides or {}]
    resolved = {k: v for k, v in defaults.items() if k not in HARNESS_OWNED}
    for source, layer in zip((f"{path.name} default", f"{path.name} {env_id}", "--set"), layers):
        for key, value in layer.items():
            if key in HARNESS_OWNED:
                raise HParamError(f"{method_id}: {key} is set by the harness ({source})")
            if key not in defaults:
                raise HParamError(
                    f"{method_id}: unknown hyperparameter {key!r} ({source}); known: {', '.join(sorted(resolved))}"
                )
            resolved[key] = _coerce(method_id, key, value, defaults[key])
    missing = [k for k, v in resolved.items() if v is inspect.Parameter.empty]
    if missing:
        raise HParamError(f"{method_id}: no value for {', '.join(missing)}")
    return resolved
