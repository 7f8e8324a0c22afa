"""Test-only plugins for the ablation tests, and the registry factory that workers call.

``make_registry`` is module-level so a process pool (or Ray) can build the same registry in each
worker. Stand-ins for robot/slam/controller are added only while the real ones are missing.
"""

from __future__ import annotations

import time

from covplan.interfaces import Controller, Decomposer, Options, PlanContext, Robot, Slam
from covplan.plugins import build_registry, get_plugin_manager
from covplan.registry import Registry
from shapely.geometry import Polygon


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
    """The installed plugins plus the test plugins above."""
    registry = build_registry(get_plugin_manager())
    for kind, cls in (("robot", StubRobot), ("slam", StubSlam), ("controller", StubController)):
        if cls.name not in registry.names(kind):
            registry.add(kind, cls)
    registry.add("decomposition", Boom)
    registry.add("decomposition", Sleepy)
    return registry
