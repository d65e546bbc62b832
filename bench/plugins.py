"""Entry-point plugins: a package outside the suite registers envs and methods.

A distribution declares, in its own pyproject, entry points in the groups ``modebench.envs`` and
``modebench.methods``, each naming a function of no arguments that calls ``envs.register(...)``
or ``methods.register(...)``. ``bench.suite`` calls them once, when it first loads a registry, so
``import bench`` stays cheap. A plugin that raises (an import error, a duplicate id) is skipped
with one warning line naming it, and whatever it had registered is removed again.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from importlib.metadata import EntryPoint, entry_points

from bench.registry import Registry

ENV_GROUP = "modebench.envs"
METHOD_GROUP = "modebench.methods"

logger = logging.getLogger(__name__)


def origin(entry_point: EntryPoint) -> str:
    """The distribution that declares an entry point (its own name when none is known)."""
    dist = getattr(entry_point, "dist", None)
    return dist.name if dist is not None else entry_point.name


def load(registry: Registry, group: str, found: Iterable[EntryPoint] | None = None) -> list[str]:
    """Call every entry point of ``group`` (``found``: these instead of the installed ones) in a
    fixed order, registering into ``registry`` under the entry point's distribution; returns the
    names of the plugins that failed."""
    failed = []
    points = entry_points(group=group) if found is None else found
    for point in sorted(points, key=lambda p: (origin(p), p.name)):
        try:
            with registry.origin(origin(point)):
                point.load()()
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not take the suite down
            reason = (str(exc).splitlines() or [""])[0]
            logger.warning("bench: warning: skipped plugin %r (%s, from %s): %s: %s", point.name, group,
                           origin(point), type(exc).__name__, reason)
            failed.append(point.name)
    return failed
