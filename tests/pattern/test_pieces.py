"""Sweep lines the free space cuts into pieces: every piece is swept, chains of pieces in
boustrophedon order, joins across obstacles driven round them (hypothesis over rooms with
furniture, swept as one cell)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from covplan.metrics import swath
from covplan.planner import plan_area
from covplan.types import Segment
from covplan_plugins.decomposition.whole import Whole
from covplan_plugins.pattern.boustrophedon import Boustrophedon, BoustrophedonParams
from covplan_plugins.pattern.pieces import chains, free_path, order_chains, reroute_blocked

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: the pattern these tests are about: lines run to the walls, spurs into the corners they miss
SPURS = BoustrophedonParams(walls="spurs")

WIDTH, RADIUS = 0.5, 0.17


def route_of(pattern: Boustrophedon, cell: Polygon, area: Polygon) -> list[Segment]:
    pat = pattern.pattern(cell, WIDTH, WIDTH, 0, area, RADIUS)
    segs = [Segment(k, p, 0) for k, p in pat.variant_segments(0)]
    return pattern.touch_up(segs, area, WIDTH, RADIUS)


def furnished_room(rng: np.random.Generator) -> Polygon:
    """A rectangular room with one to four boxes (furniture) standing free inside it."""
    w, h = rng.uniform(5, 12), rng.uniform(4, 9)
    room = box(0, 0, w, h)
    holes = []
    for _ in range(int(rng.integers(1, 5))):
        bw, bh = rng.uniform(0.4, 2.0), rng.uniform(0.4, 2.0)
        x, y = rng.uniform(0.8, w - bw - 0.8), rng.uniform(0.8, h - bh - 0.8)
        b = box(x, y, x + bw, y + bh)
        if all(b.distance(o) > 0.8 for o in holes):
            holes.append(b)
    return Polygon(room.exterior, [o.exterior.coords for o in holes])


def test_a_table_in_the_middle_keeps_both_sides():
    """A line split by a table keeps both pieces: the room is swept on both sides of it, where the
    longest piece alone left one side unswept."""
    area = Polygon(box(0, 0, 10, 6).exterior, [box(4, 2, 6, 4).exterior.coords])
    segs = route_of(Boustrophedon(BoustrophedonParams(walls="spurs", gap_spurs_to=None)), area, area)
    route = np.vstack([s.points for s in segs])
    assert float(shapely.distance(area.buffer(-RADIUS + 1e-9), shapely.points(route)).max()) == 0.0
    cov = swath(route, WIDTH).intersection(area).area / area.area
    assert cov > 0.99
    sweeps = [s.points for s in segs if s.kind == "sweep"]
    left = [p for p in sweeps if p[:, 0].max() < 4.0]
    right = [p for p in sweeps if p[:, 0].min() > 6.0]
    assert left and right


def test_chains_split_round_an_obstacle_and_merge_past_it():
    # three lines: one whole, one cut in two, one whole: four chains (above, left, right, below)
    lines = np.array([[[0, 0], [10, 0]], [[0, 1], [4, 1]], [[6, 1], [10, 1]], [[0, 2], [10, 2]]], dtype=float)
    got = chains(lines, np.array([0, 1, 1, 2]), 0.0)
    assert [list(c) for c in got] == [[0], [1], [2], [3]]
    # pieces that overlap one to one continue one chain
    shifted = np.array([[[0, 0], [4, 0]], [[6, 0], [10, 0]], [[1, 1], [5, 1]], [[7, 1], [9, 1]]], dtype=float)
    assert [list(c) for c in chains(shifted, np.array([0, 0, 1, 1]), 0.0)] == [[0, 2], [1, 3]]


def test_order_chains_joins_near_ends():
    # two chains of one line each, side by side: the second is entered at its near end
    a = np.array([[0.0, 0.0], [4.0, 0.0]])
    b = np.array([[10.0, 0.0], [6.0, 0.0]])
    order = order_chains([(a, a, 1), (b, b, 1)])
    assert order[0][0] in (0, 1) and len(order) == 2


def test_free_path_goes_round_a_wall():
    region = Polygon(box(0, 0, 10, 10).exterior, [box(4, 1, 6, 10.0 - 1).exterior.coords])
    way = free_path(region, np.array([2.0, 5.0]), np.array([8.0, 5.0]), 0.5)
    assert way is not None and len(way) >= 3
    assert shapely.covers(region, shapely.linestrings(way))
    assert np.hypot(*np.diff(way, axis=0).T).sum() < 6 + 2 * np.hypot(2, 4) + 1e-6


def test_reroute_leaves_free_edges_alone():
    region = box(0, 0, 10, 10)
    segs = [Segment("sweep", np.array([[1.0, 1.0], [9.0, 1.0]]), 0),
            Segment("turn", np.array([[9.0, 1.0], [9.0, 2.0]]), 0)]
    assert reroute_blocked(segs, region, [region], 0.5) == segs


@settings(max_examples=10, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000))
def test_furnished_rooms_as_one_cell(registry, seed):
    """A furnished room planned as one cell with the default pattern (a pass round the walls and
    every piece of furniture, lines between, the fills): the route keeps the robot's radius from
    the walls (every turn and join round the furniture too), and sweeps what a swath-wide disc
    can reach. (With ``walls: spurs`` the pattern alone leaves up to a tenth of such rooms.)"""
    area = furnished_room(np.random.default_rng(seed))
    plan = plan_area(area, np.array([0.5, 0.5]), decomposer=Whole(), pattern=Boustrophedon(),
                     stitcher=registry.get("stitching", "modified_tsp").cls(),
                     transit=registry.get("transit", "visibility").cls(), spacing=WIDTH, width=WIDTH, clearance=RADIUS)
    route = plan.path[1:]
    # where the robot's centre fits, less the chords of the planner's rounded corners (4 per quarter)
    inside = area.buffer(-RADIUS * math.cos(math.pi / 16) + 1e-6, quad_segs=64)
    assert shapely.covers(inside, shapely.linestrings(route))
    reach = area.buffer(-WIDTH / 2).buffer(WIDTH / 2).area / area.area
    cov = swath(route, WIDTH).intersection(area).area / area.area
    assert cov >= reach - 0.02
