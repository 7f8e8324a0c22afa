"""Built-in stitchers."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.stitching.in_order import InOrder

    registry.add("stitching", InOrder)
