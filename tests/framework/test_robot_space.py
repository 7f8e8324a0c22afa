"""Where a passage narrower than the robot splits the space it can drive in (the area shrunk by
its radius), the plan sweeps the piece it can reach and says what it leaves out, instead of
running every transit along the walls (the robot's centre on a wall) through a gap it cannot pass."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString

import covplan

RADIUS = 0.17


def two_rooms(door: float) -> list[list[float]]:
    """Two 6 x 4 m rooms side by side, joined by a door ``door`` wide in the wall between them."""
    y0, y1 = 2.0 - door / 2, 2.0 + door / 2
    return [[0, 0], [6, 0], [6, y0], [6.2, y0], [6.2, 0], [12.2, 0], [12.2, 4], [6.2, 4], [6.2, y1],
            [6, y1], [6, 4], [0, 4]]


def plan(door: float, start=(1.0, 1.0)):
    return covplan.plan({"name": "rooms", "seed": 1, "start": list(start),
                         "area": {"polygon": two_rooms(door), "simplify_tolerance": 0.0},
                         "robot": {"plugin": "simulated", "coverage_width": 0.5, "radius": RADIUS},
                         "decomposition": {"plugin": "bcd"}, "stitching": {"plugin": "modified_tsp"},
                         "transit": {"plugin": "visibility"}, "slam": {"plugin": "odometry"}})


def transits_keep_clear(p) -> bool:
    space = p.area.buffer(-0.9 * RADIUS)
    return all(space.covers(LineString(s.points)) for s in p.segments[1:] if s.kind == "transit")


def test_a_door_narrower_than_the_robot_leaves_the_far_room_out():
    p = plan(door=0.25)  # the robot is 0.34 m wide
    assert p.path[:, 0].max() < 6.0 - RADIUS + 1e-6  # the route never enters the door
    assert any("narrower than the robot" in n and "left out" in n for n in p.notes)
    assert transits_keep_clear(p)
    assert p.area.buffer(1e-6).covers(LineString(p.path))
    assert 0.4 < p.metrics["coverage_ratio"] < 0.55  # one room of two


def test_the_robot_in_the_far_room_sweeps_that_room():
    p = plan(door=0.25, start=(11.0, 3.0))  # the piece holding more to sweep is the other room
    assert p.cells and p.path[:, 0].min() > 6.2 + RADIUS - 1e-6
    assert transits_keep_clear(p)


@pytest.mark.parametrize("door", [0.6, 1.0])
def test_a_door_the_robot_fits_through_joins_the_rooms(door):
    p = plan(door=door)
    assert any(c.centroid.x < 6.0 for c in p.cells) and any(c.centroid.x > 6.2 for c in p.cells)
    assert not any("narrower than the robot" in n for n in p.notes)
    assert transits_keep_clear(p)
    assert p.metrics["coverage_ratio"] > 0.9
    np.testing.assert_allclose(p.path[0], [1.0, 1.0])
