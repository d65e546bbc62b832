"""The suite's two registries, loaded on first use so ``import bench`` stays cheap.

Every part of ``bench`` reaches the env and method registries through :func:`envs` and
:func:`methods`; only this module names the ``envs`` and ``methods`` packages. Loading a registry
also loads the installed plugins of its entry-point group (``bench.plugins``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from bench import plugins

if TYPE_CHECKING:
    from bench.registry import Registry
    from bench.specs import EnvSpec, MethodSpec

_ENVS: Registry[EnvSpec] | None = None
_METHODS: Registry[MethodSpec] | None = None


def envs() -> Registry[EnvSpec]:
    global _ENVS
    if _ENVS is None:
        from envs import ENVS

        _ENVS = ENVS  # set first: a plugin that reads the registry while it loads sees the built-ins
        plugins.load(ENVS, plugins.ENV_GROUP)
    return _ENVS


def methods() -> Registry[MethodSpec]:
    global _METHODS
    if _METHODS is None:
        from methods import METHODS

        _METHODS = METHODS
        plugins.load(METHODS, plugins.METHOD_GROUP)
    return _METHODS
