"""The registry of named plugin classes, filled through the ``covplan_register`` hook."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from covplan.errors import PluginError
from covplan.interfaces import KINDS, Plugin


@dataclass(frozen=True)
class Entry:
    kind: str
    name: str
    cls: type[Plugin]
    distribution: str

    @property
    def description(self) -> str:
        doc = self.cls.description or (self.cls.__doc__ or "").strip().splitlines()[0:1]
        return doc if isinstance(doc, str) else (doc[0] if doc else "")


class Registry:
    """Plugin classes by kind and name. Two plugins with one name are an error naming both."""

    def __init__(self) -> None:
        self._entries: dict[tuple[str, str], Entry] = {}
        self._current_distribution = "unknown"
        #: the pluggy manager that filled this registry (its lifecycle hooks fire for runs using it)
        self.plugin_manager: Any = None

    @contextlib.contextmanager
    def from_distribution(self, distribution: str) -> Iterator[Registry]:
        """Record ``distribution`` as the source of every plugin added inside the block."""
        previous, self._current_distribution = self._current_distribution, distribution
        try:
            yield self
        finally:
            self._current_distribution = previous

    def add(self, kind: str, cls: type[Plugin]) -> None:
        """Register ``cls`` under ``kind`` (one of :data:`covplan.interfaces.KINDS`)."""
        if kind not in KINDS:
            raise PluginError(f"unknown plugin kind '{kind}' (known: {', '.join(KINDS)})")
        base = KINDS[kind]
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise PluginError(f"{cls!r} registered as a {kind} plugin is not a {base.__name__}")
        name = getattr(cls, "name", None)
        if not name:
            raise PluginError(f"{cls.__qualname__} has no 'name'")
        key = (kind, name)
        if key in self._entries:
            other = self._entries[key]
            raise PluginError(
                f"two {kind} plugins are named '{name}': {other.cls.__module__}.{other.cls.__qualname__} "
                f"from distribution '{other.distribution}' and {cls.__module__}.{cls.__qualname__} "
                f"from distribution '{self._current_distribution}'"
            )
        self._entries[key] = Entry(kind, name, cls, self._current_distribution)

    def get(self, kind: str, name: str) -> Entry:
        try:
            return self._entries[(kind, name)]
        except KeyError:
            known = ", ".join(self.names(kind)) or "none"
            raise PluginError(f"no {kind} plugin named '{name}' is installed (installed: {known})") from None

    def names(self, kind: str) -> list[str]:
        return sorted(n for k, n in self._entries if k == kind)

    def entries(self) -> list[Entry]:
        return sorted(self._entries.values(), key=lambda e: (list(KINDS).index(e.kind), e.name))
