"""Test-only plugins for the ablation tests, and the registry factory that workers call.

``make_registry`` is module-level so a process pool (or Ray) can build the same registry in each
worker. It holds the four core plugins the tests use (whole, boustrophedon, in_order, straight),
added directly so that plugins other work is changing cannot break these tests, stand-ins for
robot/slam/controller (never instantiated in plan mode) and the test plugins below.
"""

from __future__ import annotations

import time

from shapely.geometry import Polygon

from covplan.interfaces import Controller, Decomposer, Options, PlanContext, Robot, Slam
from covplan.registry import Registry


class Boom(Decomposer):
    """Always fails with a plain exception (not a CovplanError)."""

    name = "boom"
    description = "test: raises RuntimeError"

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        raise RuntimeError(f"boom on seed {context.seed}")


class SleepyParams(Options):
    sleep_s: float = 0.2


class Sleepy(Decomposer):
    """The whole area, after a pause (so a study can be killed mid-way)."""

    name = "sleepy"
    description = "test: whole area after sleeping"
    Params = SleepyParams

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        time.sleep(self.params.sleep_s)
        return [area]


class StubRobot(Robot):
    name = "simulated"


class StubSlam(Slam):
    name = "odometry"


class StubController(Controller):
    name = "pure_pursuit"


def make_registry() -> Registry:
    """whole/boustrophedon/in_order/straight, stand-ins for the online kinds, and the test plugins."""
    from covplan_plugins.decomposition.whole import Whole
    from covplan_plugins.pattern.boustrophedon import Boustrophedon
    from covplan_plugins.stitching.in_order import InOrder
    from covplan_plugins.transit.straight import Straight

    registry = Registry()
    registry._current_distribution = "tests/ablate"
    for kind, cls in (
        ("decomposition", Whole), ("pattern", Boustrophedon), ("stitching", InOrder), ("transit", Straight),
        ("robot", StubRobot), ("slam", StubSlam), ("controller", StubController),
        ("decomposition", Boom), ("decomposition", Sleepy),
    ):
        registry.add(kind, cls)
    return registry
