"""A generic registry of frozen specs keyed by short ids (gymnasium/dm_control style).

Entry points are ``"module:attr"`` strings so registering imports nothing heavy and specs stay
picklable for process pools and Ray. Each spec remembers its origin: ``"modebench"`` for the
suite's own, a plugin's distribution name for those it registered (``bench.plugins``). A registry
may also resolve an unregistered ``"module:attr"`` id on demand (``resolve``: a one-off class),
without listing it.
"""

from __future__ import annotations

import contextlib
import difflib
import importlib
from collections.abc import Callable, Iterator
from typing import Any, Generic, Protocol, TypeVar


class _HasId(Protocol):
    id: str


T = TypeVar("T", bound=_HasId)


class UnknownIdError(KeyError):
    """Raised for an id that is not registered; the message suggests the closest ids."""

    def __str__(self) -> str:  # KeyError quotes its message; we want a plain sentence.
        return str(self.args[0])


class DuplicateIdError(ValueError):
    """Raised when an id is registered twice."""


def load_entry_point(entry_point: str) -> Any:
    """Import ``"package.module:attr"`` and return the attribute."""
    module_name, _, attr = entry_point.partition(":")
    if not attr:
        raise ValueError(f"entry point {entry_point!r} is not of the form 'module:attr'")
    return getattr(importlib.import_module(module_name), attr)


BUILTIN = "modebench"  # the origin of the suite's own specs


class Registry(Generic[T]):
    """Id -> spec mapping. ``kind`` names the registry in error messages ("env", "method").

    ``resolve``: builds the spec of an unregistered ``"module:attr"`` id (or raises
    UnknownIdError); such specs are cached apart, so ``ids``, ``list`` and ``in`` show only
    registered ones.
    """

    def __init__(self, kind: str, resolve: Callable[[str], T] | None = None) -> None:
        self.kind = kind
        self._specs: dict[str, T] = {}
        self._origins: dict[str, str] = {}
        self._origin = BUILTIN
        self._resolve = resolve
        self._resolved: dict[str, T] = {}

    def register(self, spec: T) -> T:
        if spec.id in self._specs:
            raise DuplicateIdError(f"{self.kind} id {spec.id!r} is already registered")
        self._specs[spec.id] = spec
        self._origins[spec.id] = self._origin
        return spec

    @contextlib.contextmanager
    def origin(self, name: str) -> Iterator[None]:
        """Specs registered in the block come from ``name``; if the block raises, they are
        unregistered again, so a plugin that fails half-way leaves nothing behind."""
        before, previous = set(self._specs), self._origin
        self._origin = name
        try:
            yield
        except BaseException:
            for spec_id in set(self._specs) - before:
                del self._specs[spec_id], self._origins[spec_id]
            raise
        finally:
            self._origin = previous

    def origin_of(self, spec_id: str) -> str:
        """Where a spec came from: ``"modebench"``, a plugin's distribution, or ``"module:attr"``
        for a one-off class resolved by its path."""
        self.spec(spec_id)
        return self._origins.get(spec_id, "module:attr")

    def spec(self, spec_id: str) -> T:
        if spec_id in self._specs:
            return self._specs[spec_id]
        if spec_id in self._resolved:
            return self._resolved[spec_id]
        if self._resolve is not None and ":" in spec_id:
            self._resolved[spec_id] = self._resolve(spec_id)
            return self._resolved[spec_id]
        raise UnknownIdError(self._unknown_message(spec_id))

    def _unknown_message(self, spec_id: str) -> str:
        close = difflib.get_close_matches(spec_id, self._specs, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        return f"unknown {self.kind} {spec_id!r}{hint} (known: {', '.join(self.ids())})"

    def make(self, spec_id: str, **kwargs: Any) -> Any:
        """Instantiate the spec's entry point with the spec's defaults overridden by kwargs."""
        spec = self.spec(spec_id)
        factory = load_entry_point(spec.entry_point)  # type: ignore[attr-defined]
        return factory(**kwargs)

    def ids(self) -> list[str]:
        return sorted(self._specs)

    def list(self) -> list[T]:
        return [self._specs[i] for i in self.ids()]

    def __contains__(self, spec_id: object) -> bool:
        return spec_id in self._specs

    def __iter__(self) -> Iterator[T]:
        return iter(self.list())

    def __len__(self) -> int:
        return len(self._specs)
