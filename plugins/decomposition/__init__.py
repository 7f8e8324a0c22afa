"""Built-in decompositions."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.decomposition.bcd import BCD
    from covplan_plugins.decomposition.msa_ear_clip import MSAEarClip
    from covplan_plugins.decomposition.rooms import Rooms
    from covplan_plugins.decomposition.whole import Whole

    registry.add("decomposition", Whole)
    registry.add("decomposition", BCD)
    registry.add("decomposition", MSAEarClip)
    registry.add("decomposition", Rooms)
