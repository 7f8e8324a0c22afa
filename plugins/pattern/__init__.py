"""Built-in sweep patterns."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.pattern.boustrophedon import Boustrophedon

    registry.add("pattern", Boustrophedon)
