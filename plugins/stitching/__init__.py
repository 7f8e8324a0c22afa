"""Built-in stitchers."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.stitching.classic_tsp import ClassicTsp
    from covplan_plugins.stitching.in_order import InOrder
    from covplan_plugins.stitching.modified_tsp import ModifiedTsp
    from covplan_plugins.stitching.optimal import Optimal
    from covplan_plugins.stitching.room_order import RoomOrder

    registry.add("stitching", InOrder)
    registry.add("stitching", ClassicTsp)
    registry.add("stitching", ModifiedTsp)
    registry.add("stitching", Optimal)
    registry.add("stitching", RoomOrder)
