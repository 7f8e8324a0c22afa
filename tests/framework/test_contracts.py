"""Every registered plugin of every kind passes covplan.testing's contract checks.

The checks are the ones a third-party plugin's own suite calls; here they run over
``registry.entries()``, so a built-in that breaks its interface fails by name.
"""

from __future__ import annotations

import pytest
from shapely.geometry import Polygon, box

from covplan import testing
from covplan.interfaces import Controller, PlanContext
from covplan.plugins import default_registry

REGISTRY = default_registry()
ENTRIES = REGISTRY.entries()
IDS = [f"{e.kind}:{e.name}" for e in ENTRIES]

#: an L-shaped room with a pillar, the area every offline check plans on
ROOM = Polygon([(0, 0), (8, 0), (8, 6), (4, 6), (4, 3), (0, 3)], [[(1, 1), (2, 1), (2, 2), (1, 2)]])


def _context() -> PlanContext:
    pattern = REGISTRY.get("pattern", "boustrophedon").cls()
    return PlanContext(start=ROOM.exterior.coords[0], spacing=0.5, coverage_width=0.5, seed=0,
                       pattern=pattern)


@pytest.mark.parametrize("entry", ENTRIES, ids=IDS)
def test_plugin_class_contract(entry):
    testing.check_plugin_class(entry.cls)


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.kind == "decomposition"],
                         ids=[i for e, i in zip(ENTRIES, IDS, strict=True) if e.kind == "decomposition"])
def test_decomposition_contract(entry):
    # the paper's decompositions promise convex cells by default; others only a partition
    convex = entry.cls.Params().model_dump().get("cells", "convex") == "convex" and entry.name != "whole"
    testing.check_decomposition(entry.cls(), ROOM, _context(), convex=convex)


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.kind == "pattern"],
                         ids=[i for e, i in zip(ENTRIES, IDS, strict=True) if e.kind == "pattern"])
def test_pattern_contract(entry):
    testing.check_pattern(entry.cls(), box(0, 0, 6, 4), spacing=0.5, width=0.5)


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.kind == "transit"],
                         ids=[i for e, i in zip(ENTRIES, IDS, strict=True) if e.kind == "transit"])
def test_transit_contract(entry):
    pairs = [((0.5, 0.5), (7.5, 5.5)), ((0.5, 2.5), (3.0, 0.5)), ((1.5, 0.5), (1.5, 2.5))]
    if entry.name == "straight":  # no obstacle avoidance by design: only segments inside
        pairs = [((0.5, 0.5), (3.5, 0.5)), ((5.0, 1.0), (7.0, 5.0))]
    testing.check_transit(entry.cls(), ROOM, pairs)


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.kind == "stitching"],
                         ids=[i for e, i in zip(ENTRIES, IDS, strict=True) if e.kind == "stitching"])
def test_stitching_contract(entry):
    pats, start, area = testing.pillar_room(9, seed=3)
    transit = REGISTRY.get("transit", "visibility").cls()
    transit.prepare(area, 0)
    testing.check_stitching(entry.cls(), pats, start, transit)


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.kind == "slam"],
                         ids=[i for e, i in zip(ENTRIES, IDS, strict=True) if e.kind == "slam"])
def test_slam_contract(entry):
    testing.check_slam(entry.cls(), seed=1)


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.kind == "controller"],
                         ids=[i for e, i in zip(ENTRIES, IDS, strict=True) if e.kind == "controller"])
def test_controller_contract(entry):
    testing.check_controller(entry.cls())


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.kind == "robot"],
                         ids=[i for e, i in zip(ENTRIES, IDS, strict=True) if e.kind == "robot"])
def test_robot_contract(entry):
    world = box(-3, -2, 3, 2)
    if entry.name == "create2":
        emulator = pytest.importorskip("covplan_plugins.robots.create2.emulator")
        with emulator.Create2Emulator() as emu:
            params = entry.cls.Params(port=emu.port, command_delay=0.005)
            testing.check_robot(entry.cls(params), None)
        return
    testing.check_robot(entry.cls(), world)


# ----- the checks themselves catch what they claim to ------------------------------------


class _Lost(Controller):
    """A controller that turns on the spot forever."""

    name = "lost"
    description = "never arrives"

    def reset(self, path):
        self.path = path

    def command(self, pose):
        return 0.0, 1.0

    @property
    def done(self):
        return False


def test_a_controller_that_never_arrives_fails_its_contract():
    with pytest.raises(AssertionError, match="not done"):
        testing.check_controller(_Lost(), max_steps=200)


def test_an_undocumented_option_fails_the_class_contract():
    from pydantic import Field

    from covplan.interfaces import Options

    class Bare(Options):
        speed: float = Field(0.3)

    cls = type("Undocumented", (_Lost,), {"name": "undocumented", "Params": Bare})
    with pytest.raises(AssertionError, match="without a description"):
        testing.check_plugin_class(cls)


def test_a_slam_that_ignores_odometry_fails_its_contract():
    entry = REGISTRY.get("slam", "odometry")

    class Frozen(entry.cls):
        name = "frozen"

        def predict(self, odometry):
            pass

        def correct(self, scan):
            pass

    with pytest.raises(AssertionError, match="off"):
        testing.check_slam(Frozen(), seed=1)
