"""Built-in robots: ``simulated`` (differential drive + 2D LiDAR) and ``create2`` (iRobot Create 2)."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.robots.create2.driver import Create2Robot
    from covplan_plugins.robots.simulated import SimulatedRobot

    registry.add("robot", SimulatedRobot)
    # pyserial is imported only on connect: without it create2 is listed and a mission that
    # selects it is refused at validation, naming the extra
    registry.add("robot", Create2Robot, requires=("serial",), extra="create2")
