"""Built-in controller plugins."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.controller.pure_pursuit import PurePursuit

    registry.add("controller", PurePursuit)
