"""Built-in robots: ``simulated`` (differential drive + 2D LiDAR), ``replay`` (a recorded robot from a
ROS bag) and ``create2`` (iRobot Create 2)."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    from covplan_plugins.robots.simulated import SimulatedRobot

    registry.add("robot", SimulatedRobot)
    from covplan_plugins.robots.replay import ReplayRobot

    registry.add("robot", ReplayRobot)
    try:
        from covplan_plugins.robots.create2.driver import Create2Robot
    except ImportError:  # pyserial missing: the simulator still works
        return
    registry.add("robot", Create2Robot)
