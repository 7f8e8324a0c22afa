"""covplan.drivable: the route kept where the footprint fits, gaps linked inside."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon, box

from covplan.drivable import SpaceLinker, drivable_route, footprint_space, inside_runs
from covplan.types import Segment


def _room_with_post() -> Polygon:
    """A 6 x 4 m room with a 0.3 m post in the middle."""
    return box(0, 0, 6, 4).difference(box(2.85, 1.85, 3.15, 2.15))


def test_footprint_space_keeps_the_piece_near_the_robot():
    # two rooms joined by a door narrower than the robot: the far room is not in its space
    free = box(0, 0, 3, 3).union(box(3, 1.4, 3.5, 1.6)).union(box(3.5, 0, 6, 3))
    space = footprint_space(free, 0.17, near=np.array([1.0, 1.0]))
    assert isinstance(space, Polygon)
    assert space.covers(Point(1.0, 1.0)) and not space.covers(Point(5.0, 1.0))


def test_inside_runs_cuts_around_an_obstacle_in_order():
    space = footprint_space(_room_with_post(), 0.17)
    runs = inside_runs(np.array([[0.5, 2.0], [5.5, 2.0]]), space)
    assert len(runs) == 2
    assert runs[0][0][0] == pytest.approx(0.5) and runs[1][-1][0] == pytest.approx(5.5)
    assert runs[0][-1][0] < 2.85 - 0.17 + 1e-6 and runs[1][0][0] > 3.15 + 0.17 - 1e-6
    for r in runs:
        assert space.buffer(1e-7).covers(LineString(r))


def test_inside_runs_keeps_an_out_and_back_spur_in_order():
    space = footprint_space(box(0, 0, 4, 4), 0.2)
    p = np.array([[1.0, 1.0], [3.0, 1.0], [1.0, 1.0], [1.0, 3.0]])
    (run,) = inside_runs(p, space)
    np.testing.assert_allclose(run, p)


def _straight(a, b):
    return np.array([a, b])


def test_drivable_route_bridges_the_gap_with_a_link():
    space = footprint_space(_room_with_post(), 0.17)
    seg = Segment("sweep", np.array([[0.5, 2.0], [5.5, 2.0]]), 0)
    calls = []

    def link(a, b):
        calls.append((a, b))
        return np.array([a, [3.0, 2.6], b])

    r = drivable_route([seg], space, link)
    kinds = [s.kind for s in r.segments]
    assert kinds == ["sweep", "transit", "sweep"]
    assert r.links == 1 and r.unlinked == 0 and len(calls) == 1
    assert r.cut_m["sweep"] == pytest.approx(0.3 + 2 * 0.17, abs=0.02)


def test_drivable_route_leaves_an_inside_route_unchanged():
    space = footprint_space(box(0, 0, 6, 4), 0.17)
    segs = [Segment("sweep", np.array([[0.5, 0.5], [5.5, 0.5]]), 0),
            Segment("turn", np.array([[5.5, 0.5], [5.5, 1.0]]), 0),
            Segment("sweep", np.array([[5.5, 1.0], [0.5, 1.0]]), 0)]
    r = drivable_route(segs, space, _straight)
    assert r.total_cut_m == 0 and r.links == 0
    assert [s.kind for s in r.segments] == ["sweep", "turn", "sweep"]
    for a, b in zip(segs, r.segments, strict=True):
        np.testing.assert_array_equal(a.points, b.points)


def test_space_linker_goes_around_the_post():
    from covplan.mission import load_mission
    from covplan.planner import instantiate
    from covplan.plugins import default_registry

    reg = default_registry()
    mission = load_mission({"name": "t", "area": {"polygon": [[0, 0], [6, 0], [6, 4], [0, 4]]}}, reg)
    free = _room_with_post()
    linker = SpaceLinker(lambda: instantiate(mission, "transit", reg), free, 0.17, 0.1)
    path = linker(np.array([2.5, 2.0]), np.array([3.5, 2.0]))
    assert path is not None
    post = box(2.85, 1.85, 3.15, 2.15)
    assert LineString(path).distance(post) >= 0.17 + 0.01 - 1e-6


polylines = st.lists(st.tuples(st.floats(-1, 7), st.floats(-1, 5)), min_size=2, max_size=8)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(polylines, st.floats(0.05, 0.4))
def test_every_run_lies_inside_and_nothing_inside_is_lost(pts, radius):
    space = footprint_space(_room_with_post(), radius)
    p = np.array(pts, float)
    runs = inside_runs(p, space)
    grown = space.buffer(1e-6)
    for r in runs:
        assert grown.covers(LineString(r) if len(r) > 1 else Point(r[0]))
    inside = shapely.intersection(LineString(p), space).length if len(p) > 1 else 0.0
    kept = sum(float(np.linalg.norm(np.diff(r, axis=0), axis=1).sum()) for r in runs)
    # an edge traversed twice counts twice in the runs, once in the intersection
    assert kept >= inside - 1e-6
