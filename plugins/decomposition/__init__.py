"""Built-in decompositions."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.decomposition.whole import Whole

    registry.add("decomposition", Whole)
