"""A generic registry of frozen specs keyed by short ids (gymnasium/dm_control style).

Entry points are ``"module:attr"`` strings so registering imports nothing heavy and specs stay
picklable for process pools and Ray.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Iterator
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


class Registry(Generic[T]):
    """Id -> spec mapping. ``kind`` names the registry in error messages ("env", "method")."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._specs: dict[str, T] = {}

    def register(self, spec: T) -> T:
        if spec.id in self._specs:
            raise DuplicateIdError(f"{self.kind} id {spec.id!r} is already registered")
        self._specs[spec.id] = spec
        return spec

    def spec(self, spec_id: str) -> T:
        try:
            return self._specs[spec_id]
        except KeyError:
            raise UnknownIdError(self._unknown_message(spec_id)) from None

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
