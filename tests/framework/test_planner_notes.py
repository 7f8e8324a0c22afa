"""The planner says what it leaves out: cells too narrow for a sweep line."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon, box

from covplan.interfaces import Decomposer, PlanContext
from covplan.metrics import swath
from covplan.planner import plan_area


class RoomAndLedge(Decomposer):
    """A 10 x 10 room and the 0.2 m ledge along its top wall, as two cells."""

    name = "room_and_ledge"

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        return [box(0, 0, 10, 10), box(0, 10, 10, 10.2)]


def _plan(registry, area: Polygon, decomposer: Decomposer, walls: str = "spurs"):
    pattern = registry.get("pattern", "boustrophedon").cls
    return plan_area(
        area,
        np.array([0.5, 0.5]),
        decomposer=decomposer,
        pattern=pattern(pattern.Params(walls=walls)),
        stitcher=registry.get("stitching", "in_order").cls(),
        transit=registry.get("transit", "visibility").cls(),
        spacing=0.5,
        width=0.5,
        clearance=0.17,
    )


def test_a_cell_too_narrow_for_the_robot_is_named_in_the_notes(registry):
    """No line of a robot of radius 0.17 fits in the ledge: the plan (lines and spurs, no pass
    along the walls) sweeps the room and says so."""
    plan = _plan(registry, box(0, 0, 10, 10.2), RoomAndLedge())
    notes = [n for n in plan.notes if "no sweep line" in n]
    assert len(notes) == 1 and "2 m2" in notes[0] and "(5.00, 10.10)" in notes[0], plan.notes
    assert len(plan.cells) == 1


def test_a_perimeter_pass_sweeps_the_ledge_and_leaves_no_note(registry):
    """The pass along the top wall, half a swath below it, sweeps the 0.2 m ledge: nothing is left."""
    plan = _plan(registry, box(0, 0, 10, 10.2), RoomAndLedge(), walls="perimeter")
    assert not [n for n in plan.notes if "no sweep line" in n]
    assert plan.unswept  # the ledge has no line of its own...
    ledge = box(0, 10, 10, 10.2)
    assert swath(plan.path, 0.5).intersection(ledge).area >= 0.97 * ledge.area  # ...and is swept


def test_no_note_when_every_cell_is_swept(registry):
    plan = _plan(registry, box(0, 0, 10, 6), registry.get("decomposition", "bcd").cls())
    assert not [n for n in plan.notes if "no sweep line" in n]
