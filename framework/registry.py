"""The registry of named plugin classes, filled through the ``covplan_register`` hook.

A plugin whose code needs an optional package registers all the same, naming the modules it
imports and the extra of its distribution that installs them
(``registry.add("transit", OmplTransit, requires=("ompl",), extra="ompl")``): it stays listed and
documented, and selecting it in a mission without those modules fails at validation with the
``pip install`` line to run, rather than with an ImportError in the middle of a run.
"""

from __future__ import annotations

import contextlib
import importlib.util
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
    requires: tuple[str, ...] = ()  # importable module names the plugin needs at run time
    extra: str | None = None  # the extra of ``distribution`` that installs them

    @property
    def description(self) -> str:
        doc = self.cls.description or (self.cls.__doc__ or "").strip().splitlines()[0:1]
        return doc if isinstance(doc, str) else (doc[0] if doc else "")

    def missing(self) -> list[str]:
        """The modules of :attr:`requires` that cannot be imported here (found, not imported)."""
        out = []
        for mod in self.requires:
            try:
                found = importlib.util.find_spec(mod) is not None
            except (ImportError, ValueError):  # a parent package missing, or a broken module
                found = False
            if not found:
                out.append(mod)
        return out

    @property
    def available(self) -> bool:
        return not self.missing()

    @property
    def install_hint(self) -> str:
        """The command that installs what the plugin needs."""
        if self.extra:
            return f"pip install '{self.distribution}[{self.extra}]'"
        return "pip install " + " ".join(self.missing() or self.requires)

    def check_available(self) -> None:
        """Raise :class:`PluginError` naming the missing modules and the extra to install."""
        missing = self.missing()
        if missing:
            what = "module" + ("s" if len(missing) > 1 else "") + " " + ", ".join(f"'{m}'" for m in missing)
            extra = f"the '{self.extra}' extra" if self.extra else "an optional dependency"
            raise PluginError(
                f"{self.kind} plugin '{self.name}' needs {extra}, which is not installed "
                f"(Python {what} not found): {self.install_hint}"
            )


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

    def add(self, kind: str, cls: type[Plugin], *, requires: tuple[str, ...] | list[str] = (),
            extra: str | None = None) -> None:
        """Register ``cls`` under ``kind`` (one of :data:`covplan.interfaces.KINDS`).

        :param requires: modules the plugin imports when it runs (lazily: registering must not
            import them); checked when a mission selects the plugin.
        :param extra: the extra of the registering distribution that installs ``requires``.
        """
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
        self._entries[key] = Entry(kind, name, cls, self._current_distribution, tuple(requires), extra)

    def get(self, kind: str, name: str, *, check: bool = True) -> Entry:
        """The entry of plugin ``name``. With ``check`` (the default, as a mission's validation
        and instantiation use it), a plugin whose required modules are missing is a
        :class:`PluginError` naming the extra to install; ``check=False`` only looks it up."""
        try:
            entry = self._entries[(kind, name)]
        except KeyError:
            known = ", ".join(self.names(kind)) or "none"
            raise PluginError(f"no {kind} plugin named '{name}' is installed (installed: {known})") from None
        if check:
            entry.check_available()
        return entry

    def names(self, kind: str) -> list[str]:
        return sorted(n for k, n in self._entries if k == kind)

    def entries(self) -> list[Entry]:
        return sorted(self._entries.values(), key=lambda e: (list(KINDS).index(e.kind), e.name))
