"""An obstacle the map does not show is kept the robot radius plus the safety margin from by a
re-plan's sweeps, not that plus half a swath: the margin the reachable space keeps from it and
the re-plan's own inset from the space's edges add up to the rule, and the Douglas-Peucker of the
space does not cut into what it keeps."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.affinity import rotate
from shapely.geometry import LineString, Point, Polygon, box

from covplan.grid import OccupancyGrid
from covplan.online.replanner import simplified_space

from ._loops import begun_loop

ROOM = [[0.0, 0.0], [5.0, 0.0], [5.0, 4.0], [0.0, 4.0]]
RES = 0.05


def grid_with(obstacle: Polygon) -> OccupancyGrid:
    """The room all seen free, the cells whose centres lie in ``obstacle`` occupied."""
    origin = (-0.5, -0.5)
    lo = np.full((int(5.0 / RES), int(6.0 / RES)), -2.0)
    ys = np.arange(lo.shape[0]) * RES + origin[1] + RES / 2
    xs = np.arange(lo.shape[1]) * RES + origin[0] + RES / 2
    gx, gy = np.meshgrid(xs, ys)
    inside = shapely.contains_xy(obstacle, gx, gy)
    lo[inside] = 3.0
    return OccupancyGrid(lo, RES, origin)


def occupied_cells(grid: OccupancyGrid) -> Polygon:
    iy, ix = np.nonzero(grid.log_odds > 0)
    x0, y0 = grid.origin
    return shapely.union_all([box(x0 + i * RES, y0 + j * RES, x0 + (i + 1) * RES, y0 + (j + 1) * RES)
                              for j, i in zip(iy, ix, strict=True)])


@pytest.fixture(scope="module")
def loop(registry):
    return begun_loop(registry, "margin", {"polygon": ROOM}, [0.5, 0.5])


@settings(max_examples=4, deadline=None, derandomize=True, database=None)
@given(cx=st.floats(1.8, 3.2), cy=st.floats(1.6, 2.4), w=st.floats(0.3, 0.8), h=st.floats(0.3, 0.8),
       turn=st.floats(0.0, 90.0))
def test_a_replan_sweeps_round_an_unmapped_box_at_the_radius_and_the_safety_margin(loop, cx, cy, w, h, turn):
    parts = loop.parts
    rp = parts.replanner
    robot = loop.mission.robot
    keep = robot.radius + rp.settings.safety_margin
    assert rp.obstacle_margin + max(robot.coverage_width / 2, robot.radius + robot.margin) == pytest.approx(keep)
    obstacle = rotate(box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), turn)
    grid = grid_with(obstacle)
    cells = occupied_cells(grid)
    here = np.array([0.5, 0.5])
    reach = rp.reach(grid, here)
    assert reach.distance(obstacle) <= rp.obstacle_margin + RES  # no band wider than the margin
    segments, planned, failed = rp._plan_left(here, reach, reach)
    assert planned and not failed
    sweeps = [sg for sg in segments if sg.kind == "sweep" and len(sg.points) > 1]
    near = min(LineString(sg.points).distance(obstacle) for sg in sweeps)
    # the sweeps come round the box as near as the rule allows (a swath reaches its face) ...
    assert near <= keep + RES + 0.02
    # ... and never nearer the occupied cells than it allows (less the sagitta of the chords
    # that stand for an offset's arcs round a corner)
    assert min(LineString(sg.points).distance(cells) for sg in sweeps) >= keep - 0.02
    route = np.vstack([sg.points for sg in segments])
    assert min(Point(p).distance(obstacle) for p in route[:: max(1, len(route) // 400)]) > robot.radius


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(holes=st.lists(st.tuples(st.floats(0.8, 9.2), st.floats(0.8, 5.2), st.floats(0.1, 0.6),
                                st.sampled_from(["round", "square", "rotated"])), min_size=1, max_size=4),
       margin=st.floats(0.0, 0.1))
def test_the_simplified_space_leaves_every_hole_whole(holes, margin):
    """Douglas-Peucker would cut chords across a hole's rounded corners; the space it plans in
    never takes any part of a hole (the obstacle with its margin)."""
    room = box(0, 0, 10, 6)
    shapes = []
    for x, y, r, kind in holes:
        core = Point(x, y).buffer(r, quad_segs=8) if kind == "round" else box(x - r, y - r, x + r, y + r)
        if kind == "rotated":
            core = rotate(core, 30.0)
        shapes.append(core.buffer(margin, quad_segs=4))
    space = room.difference(shapely.union_all(shapes))
    if not isinstance(space, Polygon):
        return  # the holes cut the room apart: no one space to simplify
    simple = simplified_space(space, 0.1)
    for hole in space.interiors:
        assert simple.intersection(Polygon(hole)).area < 1e-9
    assert simple.area <= space.area + 1e-9
    assert simple.area >= space.area - 0.1 * space.length  # no more than a chord's band lost
