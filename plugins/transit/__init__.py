"""Built-in transit planners."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.transit.ompl_transit import OmplTransit
    from covplan_plugins.transit.straight import Straight
    from covplan_plugins.transit.visibility import Visibility

    registry.add("transit", Straight)
    registry.add("transit", Visibility)
    registry.add("transit", OmplTransit, requires=("ompl",), extra="ompl")
