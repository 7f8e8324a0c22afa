"""The plugin manager: entry-point discovery, the internal command modules, the registry."""

from __future__ import annotations

import os

import pluggy

from covplan import hookspecs
from covplan.errors import PluginError
from covplan.registry import Registry

ENTRY_POINT_GROUP = "covplan"

#: core modules that contribute CLI commands through the same hooks as plugins (pytest style)
INTERNAL_PLUGINS: tuple[str, ...] = ("covplan.commands",)


def get_plugin_manager(load_entrypoints: bool = True) -> pluggy.PluginManager:
    """A fresh plugin manager with covplan's hook specs, the internal modules and, unless
    ``load_entrypoints`` is False, every plugin of the ``covplan`` entry-point group.

    ``COVPLAN_DISABLE_PLUGINS`` (comma-separated entry-point names) blocks plugins.
    """
    import importlib

    pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    for name in filter(None, os.environ.get("COVPLAN_DISABLE_PLUGINS", "").split(",")):
        pm.set_blocked(name.strip())
    for modname in INTERNAL_PLUGINS:
        pm.register(importlib.import_module(modname), name=modname)
    if load_entrypoints:
        pm.load_setuptools_entrypoints(ENTRY_POINT_GROUP)
    pm.check_pending()
    return pm


def build_registry(pm: pluggy.PluginManager) -> Registry:
    """Call ``covplan_register`` on every plugin, recording which distribution each came from."""
    registry = Registry()
    registry.plugin_manager = pm  # whose lifecycle hooks runs with this registry fire
    dists = {id(plugin): dist.project_name for plugin, dist in pm.list_plugin_distinfo()}
    for name, plugin in pm.list_name_plugin():
        impl = getattr(plugin, "covplan_register", None)
        if impl is None:
            continue
        try:
            with registry.from_distribution(dists.get(id(plugin), f"(registered as {name})")):
                impl(registry=registry)
        except PluginError:
            raise
        except Exception as exc:  # a broken third-party plugin must not look like a covplan bug
            raise PluginError(f"plugin '{name}' failed in covplan_register: {exc}") from exc
    return registry


_default: tuple[pluggy.PluginManager, Registry] | None = None


def default_registry() -> Registry:
    """The registry of the process-wide plugin manager (built on first use)."""
    global _default
    if _default is None:
        pm = get_plugin_manager()
        _default = (pm, build_registry(pm))
    return _default[1]


def default_plugin_manager() -> pluggy.PluginManager:
    default_registry()
    assert _default is not None
    return _default[0]
