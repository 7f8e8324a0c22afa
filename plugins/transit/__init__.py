"""Built-in transit planners."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.transit.straight import Straight

    registry.add("transit", Straight)
