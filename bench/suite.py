"""The suite's two registries, loaded on first use so ``import bench`` stays cheap.

Every part of ``bench`` reaches the env and method registries through :func:`envs` and
:func:`methods`; only this module names the ``envs`` and ``methods`` packages.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from bench.registry import Registry
    from bench.specs import EnvSpec, MethodSpec


@functools.cache
def envs() -> Registry[EnvSpec]:
    from envs import ENVS

    return ENVS


@functools.cache
def methods() -> Registry[MethodSpec]:
    from methods import METHODS

    return METHODS
