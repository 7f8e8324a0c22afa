"""Area preparation (issue 3): orientation, rejections that say what and where, repair,
topology-preserving Douglas-Peucker, start points anywhere, occupancy-map areas."""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
import shapely
import shapely.affinity
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon

import covplan
from covplan.area import PreparedArea, prepare_area, simplify, validate_polygon
from covplan.errors import GeometryError, MissionError
from covplan.mission import AreaSpec, load_mission
from covplan.planner import prepare

REPO = Path(__file__).resolve().parents[2]
TOL = 1e-6

SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
# edges 0-1 and 2-3 cross at (2, 1.5); each lobe is a triangle of base 3 and height 2
BOWTIE = [(0.0, 0.0), (4.0, 3.0), (4.0, 0.0), (0.0, 3.0)]
BOWTIE_LOBE = 0.5 * 3.0 * 2.0


def _prepare(**area) -> PreparedArea:
    return prepare_area(AreaSpec(**area), Path.cwd())


def _reject(**area) -> str:
    with pytest.raises(GeometryError) as info:
        _prepare(**area)
    return str(info.value)


def _vertices(ring) -> set[tuple[float, float]]:
    return {(round(x, 9), round(y, 9)) for x, y in np.asarray(ring.coords)[:-1]}


def _named_vertex(msg: str) -> tuple[int, Point]:
    """The 'vertex k (x, y)' a message names."""
    m = re.search(r"vertex (\d+) \(([-0-9.e+]+), ([-0-9.e+]+)\)", msg)
    assert m, f"no vertex named in: {msg}"
    return int(m.group(1)), Point(float(m.group(2)), float(m.group(3)))


def _named_point(msg: str, after: str) -> Point:
    m = re.search(after + r" \(([-0-9.e+]+), ([-0-9.e+]+)\)", msg)
    assert m, f"no point after '{after}' in: {msg}"
    return Point(float(m.group(1)), float(m.group(2)))


# ----- orientation ------------------------------------------------------------------------


def test_cw_boundary_and_ccw_hole_are_normalised_and_keep_their_area():
    outer = SQUARE[::-1]  # clockwise
    hole = [(2.0, 2.0), (5.0, 2.0), (5.0, 4.0), (2.0, 4.0)]  # counter-clockwise
    assert not Polygon(outer).exterior.is_ccw and Polygon(hole).exterior.is_ccw
    poly = _prepare(polygon=outer, holes=[hole]).polygon
    assert poly.is_valid
    assert poly.exterior.is_ccw
    assert len(poly.interiors) == 1 and not poly.interiors[0].is_ccw
    assert poly.area == pytest.approx(10.0 * 10.0 - 3.0 * 2.0, rel=1e-12)
    assert _vertices(poly.exterior) == _vertices(Polygon(outer).exterior)
    assert _vertices(poly.interiors[0]) == _vertices(Polygon(hole).exterior)


# ----- rejections: what is wrong and where ----------------------------------------------------


def test_bowtie_names_the_crossing_edges_and_the_point():
    msg = _reject(polygon=BOWTIE)
    assert "not a simple polygon" in msg and "Self-intersection" in msg
    assert "edge 0-1" in msg and "edge 2-3" in msg
    assert "edge 1-2" not in msg and "edge 3-0" not in msg
    assert "2 1.5" in msg  # the crossing point GEOS reports
    assert "area.repair" in msg  # says how to get past it


def test_dragged_vertex_crossing_names_one_of_the_real_crossings():
    # vertex 3 dragged below the bottom edge: edges 2-3 and 3-4 both cross edge 0-1
    ring = [(0, 0), (8, 0), (8, 6), (4, -2), (0, 6)]
    msg = _reject(polygon=ring)
    assert "edge 0-1" in msg and ("edge 2-3" in msg or "edge 3-4" in msg)
    m = re.search(r"Self-intersection\[([-0-9.e+]+) ([-0-9.e+]+)\]", msg)
    assert m, msg
    cross = Point(float(m.group(1)), float(m.group(2)))
    assert Polygon(ring).exterior.distance(cross) < 1e-9 and abs(cross.y) < 1e-9  # on edge 0-1
    k, v = _named_vertex(msg.split("nearest vertex:")[1])
    assert (v.x, v.y) == ring[k]
    assert v.distance(cross) == pytest.approx(min(Point(q).distance(cross) for q in ring))


@pytest.mark.parametrize(
    "ring, ends",
    [
        ([(0, 0), (5, 0), (10, 0)], ((0, 0), (10, 0))),
        ([(0, 10), (5, 5), (10, 0), (5, 5)], ((0, 10), (10, 0))),
        ([(1, 1), (1, 1), (1, 1)], ((1, 1), (1, 1))),
    ],
    ids=["collinear", "back-and-forth", "repeated"],
)
def test_zero_area_boundary_is_named_as_such(ring, ends):
    msg = _reject(polygon=ring)
    assert "the boundary has zero area" in msg
    assert "cross" not in msg  # not reported as crossing edges that are not there
    for x, y in ends:
        assert f"({x:g}, {y:g})" in msg


def test_zero_area_hole_is_named():
    msg = _reject(polygon=SQUARE, holes=[[(2, 2), (4, 2), (6, 2)]])
    assert "hole 0 has zero area" in msg and "(2, 2)" in msg and "(6, 2)" in msg


def test_hole_outside_names_the_hole_and_a_vertex_outside():
    hole = [(20, 20), (22, 20), (22, 22), (20, 22)]
    msg = _reject(polygon=SQUARE, holes=[hole])
    assert "hole 0 is outside the boundary" in msg
    k, v = _named_vertex(msg)
    assert (v.x, v.y) == hole[k] and not Polygon(SQUARE).covers(v)


def test_hole_crossing_the_boundary_names_a_vertex_outside():
    inside = [(2, 2), (3, 2), (3, 3), (2, 3)]
    crossing = [(8, 4), (12, 4), (12, 6), (8, 6)]
    msg = _reject(polygon=SQUARE, holes=[inside, crossing])
    assert "hole 1 is not entirely inside the boundary" in msg
    k, v = _named_vertex(msg)
    assert (v.x, v.y) == crossing[k] and not Polygon(SQUARE).covers(v)


def test_hole_crossing_a_notch_names_where_it_leaves():
    # a U: the notch x 4..6 comes down from the top to y = 4; the hole's vertices all lie in the
    # arms, its middle spans the notch
    u = [(0, 0), (10, 0), (10, 10), (6, 10), (6, 4), (4, 4), (4, 10), (0, 10)]
    hole = [(3, 6), (7, 6), (7, 7), (3, 7)]
    msg = _reject(polygon=u, holes=[hole])
    assert "hole 0 is not entirely inside the boundary" in msg
    q = _named_point(msg, "around")
    assert Polygon(hole).covers(q) and not Polygon(u).contains(q)


def test_overlapping_holes_name_both_and_where():
    a = [(2, 2), (5, 2), (5, 5), (2, 5)]
    apart = [(7, 7), (8, 7), (8, 8), (7, 8)]
    b = [(4, 4), (7, 4), (7, 6), (4, 6)]
    msg = _reject(polygon=SQUARE, holes=[a, apart, b])
    assert "holes 0 and 2 overlap" in msg
    q = _named_point(msg, "around")
    assert Polygon(a).covers(q) and Polygon(b).covers(q)


def test_validate_accepts_a_valid_polygon_with_holes():
    validate_polygon(Polygon(SQUARE, [[(2, 2), (3, 2), (3, 3), (2, 3)], [(5, 5), (6, 5), (6, 6)]]))


MISSION = """\
name: bad-area
area:
  simplify_tolerance: 0.1
  polygon: {polygon}
  holes: {holes}
robot: {{coverage_width: 0.5}}
"""


def _mission_error(tmp_path: Path, registry, polygon, holes=()) -> tuple[MissionError, Path]:
    path = tmp_path / "m.yaml"
    path.write_text(textwrap.dedent(MISSION.format(polygon=[list(p) for p in polygon],
                                                   holes=[[list(p) for p in h] for h in holes])))
    m = load_mission(path, registry)  # the schema accepts it: the geometry is what is wrong
    with pytest.raises(MissionError) as info:
        covplan.plan(m, registry)
    err = info.value
    assert err.file == str(path.resolve())
    return err, path


def test_mission_file_with_a_bowtie_reports_file_line_and_field(tmp_path, registry):
    err, path = _mission_error(tmp_path, registry, BOWTIE)
    assert err.line == 4 and err.field == "area.polygon"
    assert "edge 0-1" in err.message and "edge 2-3" in err.message
    assert f"{path.resolve()}:4" in str(err) and "area.polygon" in str(err)


def test_mission_file_with_a_degenerate_polygon_reports_file_line_and_field(tmp_path, registry):
    err, _ = _mission_error(tmp_path, registry, [(0, 0), (5, 0), (10, 0)])
    assert err.line == 4 and err.field == "area.polygon" and "zero area" in err.message


def test_mission_file_with_a_hole_outside_reports_the_area_and_the_hole(tmp_path, registry):
    err, _ = _mission_error(tmp_path, registry, SQUARE, [[(20, 20), (22, 20), (22, 22)]])
    # the hole's problem is located at its own entry, with the hole named
    assert err.line == 5 and err.field == "area.holes[0]"
    assert "hole 0 is outside the boundary" in err.message and "(20, 20)" in err.message


# ----- repair -----------------------------------------------------------------------------


def _area_change(note: str) -> tuple[float, float]:
    m = re.search(r"area ([0-9.]+) -> ([0-9.]+) m\^2", note)
    assert m, f"no area change in: {note}"
    return float(m.group(1)), float(m.group(2))


def test_repair_fixes_a_bowtie_and_says_what_changed():
    prepared = _prepare(polygon=BOWTIE, repair=True)
    poly = prepared.polygon
    assert poly.is_valid and poly.exterior.is_ccw
    assert poly.area == pytest.approx(BOWTIE_LOBE, rel=1e-9)  # one lobe is kept
    lobes = [Polygon([(0, 0), (2, 1.5), (0, 3)]), Polygon([(4, 0), (4, 3), (2, 1.5)])]
    assert any(poly.symmetric_difference(lobe).area < 1e-9 for lobe in lobes)
    note = next(n for n in prepared.notes if n.startswith("repaired"))
    assert "Self-intersection" in note
    before, after = _area_change(note)
    assert before == pytest.approx(2 * BOWTIE_LOBE, abs=1e-3)  # both lobes of the input
    assert after == pytest.approx(BOWTIE_LOBE, abs=1e-3)
    assert "2 pieces" in note and "kept the largest" in note


def test_repair_merges_overlapping_holes_and_reports_the_area():
    a = [(2, 2), (5, 2), (5, 5), (2, 5)]
    b = [(4, 4), (7, 4), (7, 7), (4, 7)]
    prepared = _prepare(polygon=SQUARE, holes=[a, b], repair=True)
    union = 9.0 + 9.0 - 1.0
    assert prepared.polygon.is_valid and len(prepared.polygon.interiors) == 1
    assert prepared.polygon.area == pytest.approx(100.0 - union, rel=1e-9)
    before, after = _area_change(prepared.notes[0])
    assert before == pytest.approx(100.0, abs=1e-3) and after == pytest.approx(100.0 - union, abs=1e-3)
    assert "2 -> 1 holes" in prepared.notes[0]


def test_repair_note_reaches_the_plan_and_without_repair_the_bowtie_is_rejected(registry):
    mission = {"name": "bowtie", "area": {"polygon": BOWTIE}, "start": [0.5, 1.5], "robot": {"coverage_width": 0.5}}
    with pytest.raises(MissionError) as info:
        covplan.plan(mission, registry)
    assert info.value.field == "area.polygon" and "Self-intersection" in info.value.message
    mission["area"] = {"polygon": BOWTIE, "repair": True}
    plan = covplan.plan(mission, registry)
    assert any(n.startswith("repaired") and "Self-intersection" in n for n in plan.notes)
    assert plan.area.is_valid and plan.area.area == pytest.approx(BOWTIE_LOBE, rel=1e-9)


def test_repair_of_nothing_left_is_still_an_error():
    with pytest.raises(GeometryError, match="nothing of the area"):
        _prepare(polygon=[(0, 0), (5, 0), (10, 0)], repair=True)


# ----- Douglas-Peucker ----------------------------------------------------------------------


def test_default_tolerance_drops_a_5cm_bump_and_keeps_a_20cm_one():
    assert AreaSpec(polygon=SQUARE).simplify_tolerance == pytest.approx(0.10)
    ring = [(0, 0), (5, 0.05), (10, 0), (10, 10), (5, 9.8), (0, 10)]
    prepared = _prepare(polygon=ring)
    verts = _vertices(prepared.polygon.exterior)
    assert (5.0, 0.05) not in verts
    assert (5.0, 9.8) in verts
    assert verts == {(0, 0), (10, 0), (10, 10), (5, 9.8), (0, 10)}
    assert any("Douglas-Peucker" in n and "6 -> 5" in n for n in prepared.notes)


def test_inside_simplification_drops_a_bump_into_the_wall_and_keeps_a_dent_into_the_area():
    # (5, -0.05) bulges into the wall below: dropping it loses a sliver of area; (5, 9.95) dents
    # into the area, and a chord dropping it would add area (a route could run into that wall)
    ring = [(0, 0), (5, -0.05), (10, 0), (10, 10), (5, 9.95), (0, 10)]
    prepared = _prepare(polygon=ring, simplify="inside")
    verts = _vertices(prepared.polygon.exterior)
    assert verts == {(0, 0), (10, 0), (10, 10), (5, 9.95), (0, 10)}
    assert any("Douglas-Peucker" in n and "6 -> 5" in n for n in prepared.notes)
    assert prepared.polygon.difference(Polygon(ring)).area == 0.0
    # plain Douglas-Peucker drops the dent too
    assert (5.0, 9.95) not in _vertices(_prepare(polygon=ring).polygon.exterior)


def test_a_dent_under_the_inside_allowance_goes():
    # a dent of 1 cm (under INSIDE_SHARE of the 0.1 m tolerance) may be bridged: a route kept
    # its clearance plus that depth off the chord keeps its clearance off the dent
    ring = [(0, 0), (10, 0), (10, 10), (5, 9.99), (0, 10)]
    prepared = _prepare(polygon=ring, simplify="inside")
    assert _vertices(prepared.polygon.exterior) == {(0, 0), (10, 0), (10, 10), (0, 10)}


def test_simplification_keeps_a_hole_5cm_from_the_boundary_off_it():
    # the bottom wall dents outward to y = -0.08 at x = 5 (under the tolerance) and a hole's tip
    # sits 0.03 below y = 0, about 0.05 m from the dent: dropping the dent would cut the hole
    outer = [(0, 0), (4, 0), (5, -0.08), (6, 0), (10, 0), (10, 10), (0, 10)]
    hole = [(4.6, 0.5), (5.0, -0.03), (5.4, 0.5)]
    raw = Polygon(outer, [hole])
    assert raw.is_valid and 0.04 < raw.exterior.distance(Polygon(hole)) < 0.06
    naive = shapely.simplify(raw, 0.1, preserve_topology=False)
    assert not (naive.is_valid and len(naive.interiors) == 1
                and Polygon(naive.exterior).contains(Polygon(naive.interiors[0])))
    for poly in (simplify(raw, 0.1), _prepare(polygon=outer, holes=[hole]).polygon):
        assert poly.is_valid and len(poly.interiors) == 1
        h = Polygon(poly.interiors[0])
        assert Polygon(poly.exterior).contains(h)
        assert poly.exterior.distance(h) > 0.0
        assert not poly.exterior.intersects(poly.interiors[0])
        assert poly.exterior.is_ccw and not poly.interiors[0].is_ccw


def _noisy_circle(rng: np.random.Generator, radius: float, n: int) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = radius + rng.uniform(-0.04, 0.04, n)  # noise under the tolerance
    return np.c_[r * np.cos(t), r * np.sin(t)]


def test_simplification_keeps_every_input_vertex_within_the_tolerance():
    # Douglas-Peucker's bound, also at each ring's first vertex (GEOS >= 3.12 drops it there
    # without re-checking its neighbours: 0.16 m off at 0.10 m on this ring, unless undone)
    rng = np.random.default_rng(3)
    outer, hole = _noisy_circle(rng, 10.0, 400), _noisy_circle(rng, 3.0, 150)
    raw = Polygon(outer, [hole])
    for tol in (0.1, 0.05):
        poly = simplify(raw, tol)
        assert poly.is_valid and len(poly.interiors) == 1
        assert len(poly.exterior.coords) < len(outer) // 2 and len(poly.interiors[0].coords) < len(hole)
        for ring, simplified in ((outer, poly.exterior), (hole, poly.interiors[0])):
            assert float(shapely.distance(simplified, shapely.points(ring)).max()) <= tol + 1e-12
        # and only input vertices: Douglas-Peucker never moves one
        assert _vertices(poly.exterior) <= {(round(x, 9), round(y, 9)) for x, y in outer}


def _staircase_room(rng: np.random.Generator) -> Polygon:
    """A pixel map's room: a rotated rectangle with a hole, rasterised at 5 cm and traced (walls
    as staircases, a cell of noise here and there)."""
    from covplan.grid import mask_to_polygons

    res, n = 0.05, 120
    yy, xx = np.mgrid[0:n, 0:n] * res
    c, s_ = math.cos(rng.uniform(0, math.pi / 2)), math.sin(rng.uniform(0, math.pi / 2))
    u, v = (xx - 3) * c + (yy - 3) * s_, -(xx - 3) * s_ + (yy - 3) * c
    free = (np.abs(u) < rng.uniform(1.5, 2.5)) & (np.abs(v) < rng.uniform(1.0, 2.0))
    free &= np.hypot(u - 0.5, v) > rng.uniform(0.2, 0.5)
    free ^= rng.random(free.shape) < 0.01
    geom = mask_to_polygons(free, (0.0, 0.0), res)
    return max(shapely.get_parts(geom), key=lambda g: g.area)


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 2**31 - 1), tol=st.sampled_from([0.05, 0.1, 0.2]))
def test_simplify_inside_adds_no_more_than_its_allowance_and_keeps_the_bound(seed, tol):
    from covplan.area import INSIDE_SHARE, simplified_excess_depth, simplify_inside

    rng = np.random.default_rng(seed)
    raw = covplan.area.normalise(_staircase_room(rng) if rng.random() < 0.7
                                 else Polygon(_noisy_circle(rng, 6.0, 300), [_noisy_circle(rng, 2.0, 90)]))
    out = simplify_inside(raw, tol)
    assert out.is_valid and not out.is_empty
    assert simplified_excess_depth(raw, out) <= INSIDE_SHARE * tol + 1e-9
    assert out.area <= raw.area * (1 + 1e-12)
    # the one-sided bound: every vertex of the raw area lies within the tolerance of the result
    dropped = shapely.points(shapely.get_coordinates(raw.boundary))
    assert float(shapely.distance(out.boundary, dropped).max()) <= tol + 1e-9
    assert shapely.get_num_coordinates(out) < shapely.get_num_coordinates(raw)


def test_zero_tolerance_keeps_every_vertex():
    ring = [(0, 0), (5, 0.001), (10, 0), (10, 10), (5, 9.9999), (0, 10), (0.002, 5)]
    hole = [(2, 2), (3, 2.0005), (4, 2), (4, 4), (2, 4)]
    prepared = _prepare(polygon=ring, holes=[hole], simplify_tolerance=0)
    assert _vertices(prepared.polygon.exterior) == _vertices(Polygon(ring).exterior)
    assert _vertices(prepared.polygon.interiors[0]) == _vertices(Polygon(hole).exterior)
    assert not any("Douglas-Peucker" in n for n in prepared.notes)


# ----- start points -------------------------------------------------------------------------

HOLE = [(3.0, 3.0), (5.0, 3.0), (5.0, 5.0), (3.0, 5.0)]


def _plan(start, registry):
    mission = {"name": "start", "area": {"polygon": SQUARE, "holes": [HOLE]}, "start": list(start),
               "robot": {"coverage_width": 1.0}}
    return covplan.plan(mission, registry)


def _inside(area: Polygon, pts: np.ndarray) -> bool:
    return bool(area.buffer(TOL).covers(LineString(pts)))


@pytest.mark.parametrize("start", [(-3.0, 5.0), (15.0, -4.0)], ids=["west", "south-east"])
def test_outside_start_transits_to_the_area_first(start, registry):
    plan = _plan(start, registry)
    path = plan.path
    np.testing.assert_allclose(path[0], start)
    first = plan.segments[0]
    assert first.kind == "transit"
    np.testing.assert_allclose(first.points[0], start)
    assert plan.area.distance(Point(first.points[-1])) <= TOL  # it reaches the area
    # after that first transit the route stays in the area
    rest = path[len(first.points) - 1:]
    np.testing.assert_allclose(rest[0], first.points[-1])
    assert _inside(plan.area, rest)
    assert not _inside(plan.area, path)  # the start really is outside


def test_inside_start_begins_there_and_never_leaves(registry):
    start = (7.5, 7.5)
    plan = _plan(start, registry)
    assert plan.area.exterior.distance(Point(start)) > 1.0  # away from walls and the hole
    np.testing.assert_allclose(plan.path[0], start)
    assert plan.segments[0].kind == "transit"  # to where the first cell is entered
    assert _inside(plan.area, plan.path)


@pytest.mark.parametrize("start", [(0.0, 5.0), (10.0, 10.0), (4.0, 3.0)], ids=["wall", "corner", "hole-edge"])
def test_boundary_start_plans_inside(start, registry):
    plan = _plan(start, registry)
    assert plan.area.boundary.distance(Point(start)) <= TOL
    np.testing.assert_allclose(plan.path[0], start)
    assert _inside(plan.area, plan.path)


def test_start_on_an_obstacle_steps_off_its_nearest_side(registry):
    """A start inside a hole (the robot put down on an obstacle's footprint) steps straight to
    the hole's nearest side, not to the outer wall across the room."""
    start = (4.2, 3.6)  # 0.6 m inside the hole's bottom side, 0.8 m from its right one
    plan = _plan(start, registry)
    first = plan.segments[0]
    assert first.kind == "transit" and len(first.points) == 2
    np.testing.assert_allclose(first.points[0], start)
    assert np.hypot(*(first.points[1] - first.points[0])) < 0.6 + 0.5 + 1e-6  # out of the hole and its margin
    assert _inside(plan.area, plan.path[1:])


# ----- occupancy maps -----------------------------------------------------------------------


def test_example_map_mission_plans_with_its_holes(registry):
    from covplan.grid import FREE, OccupancyGrid

    path = REPO / "missions" / "map_two_rooms.yaml"
    plan = covplan.plan(path, registry)
    area = plan.area
    assert area.is_valid and len(area.interiors) >= 2  # the table and the pillar
    grid = OccupancyGrid.load_ros(REPO / "missions" / "maps" / "two_rooms.yaml")
    states = grid.states()
    for ring in area.interiors:  # each hole is an obstacle in the map
        ix, iy = grid.world_to_cell(np.array(Polygon(ring).representative_point().coords))[0]
        assert states[iy, ix] != FREE
    start = load_mission(path, registry).start
    np.testing.assert_allclose(plan.path[0], start)
    assert _inside(area, plan.path)


def test_example_map_start_in_the_other_room_picks_its_free_space(registry):
    path = REPO / "missions" / "map_two_rooms.yaml"
    data = yaml.safe_load(path.read_text())
    first = prepare(load_mission(path, registry)).polygon
    data["area"]["file"] = str(path.parent / data["area"]["file"])
    # the other room: beyond the wall at x = 5.4-5.6 m (the mission starts at x = 1), clear of the pillar
    data["start"] = [7.0, 5.5]
    plan = covplan.plan(data, registry)
    assert plan.area.covers(Point(data["start"]))
    np.testing.assert_allclose(plan.path[0], data["start"])
    assert _inside(plan.area, plan.path)
    # the rooms are joined by a door: either start gives the same free space
    assert plan.area.symmetric_difference(first).area <= 1e-9 * first.area


def _two_room_map(tmp_path: Path) -> Path:
    """A map of two disconnected rooms: a big one (x 0.25-2.25, y 0.25-2.75 m) and a small one
    (x 3.0-4.75, y 0.5-2.0 m), 5 cm cells, walls everywhere else."""
    from covplan.grid import OccupancyGrid

    lo = np.full((60, 100), 5.0)  # occupied
    lo[5:55, 5:45] = -5.0
    lo[10:40, 60:95] = -5.0
    return OccupancyGrid(lo, 0.05, (0.0, 0.0)).save_ros(tmp_path / "two.yaml")


@pytest.mark.parametrize(
    "start, box",
    [((1.0, 1.5), (0.25, 0.25, 2.25, 2.75)), ((3.9, 1.2), (3.0, 0.5, 4.75, 2.0)),
     ((2.6, 0.1), (0.25, 0.25, 2.25, 2.75))],
    ids=["big-room", "small-room", "on-a-wall-largest"],
)
def test_map_start_picks_its_component_else_the_largest(tmp_path, registry, start, box):
    m = load_mission({"name": "m", "area": {"file": str(_two_room_map(tmp_path))}, "start": list(start)},
                     registry)
    poly = prepare(m).polygon
    x0, y0, x1, y1 = box
    assert shapely.box(x0, y0, x1, y1).buffer(TOL).covers(poly)
    assert poly.area > 0.8 * (x1 - x0) * (y1 - y0)  # the room, rounded by the cleaning


# ----- map_server YAMLs: origin yaw, mode, negate, thresholds ----------------------------------


def _write_map(tmp_path: Path, pixels: np.ndarray, name: str = "m", image: str = "png", **meta) -> Path:
    """A map_server map from ``pixels`` (top row first; 2-D gray or (h, w, 4) RGBA, uint8)."""
    from PIL import Image

    img = tmp_path / f"{name}.{image}"
    Image.fromarray(np.asarray(pixels, np.uint8)).save(img)
    doc = {"image": img.name, "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196, **meta}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _room_pixels() -> np.ndarray:
    """An L-shaped free room (254) in walls (0), 40 x 60 px of 0.1 m, unknown (205) in a corner."""
    px = np.zeros((40, 60), np.uint8)
    px[5:35, 5:55] = 254
    px[5:20, 35:55] = 0  # the L's notch (top right)
    px[36:40, 0:10] = 205
    return px


def _map_area(path: Path, start=None, **area) -> PreparedArea:
    return prepare_area(AreaSpec(file=str(path), **area), path.parent, start)


def test_map_origin_yaw_is_honoured_in_the_world_frame(tmp_path, registry):
    """A rotated map plans in its own axes (walls on the pixel grid, the same plan as unrotated) and
    writes every output rotated into the world frame; the start is given in the world frame."""
    from covplan.outputs import caller_frame_collections

    yaw, origin = math.pi / 6, (2.0, 3.0)
    flat = _write_map(tmp_path, _room_pixels(), "flat", origin=[*origin, 0.0])
    turned = _write_map(tmp_path, _room_pixels(), "turned", origin=[*origin, yaw])
    c, s = math.cos(yaw), math.sin(yaw)

    def to_world(p):
        d = np.asarray(p, float) - origin
        return np.column_stack((c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1])) + origin

    start_flat = np.array([[2.8, 3.8]])  # inside the room, map axes
    plans = []
    for path, start in ((flat, start_flat[0]), (turned, to_world(start_flat)[0])):
        m = load_mission({"name": "m", "area": {"file": str(path)}, "start": start.tolist()}, registry)
        plans.append(covplan.plan(m, registry))
    flat_plan, turned_plan = plans
    assert turned_plan.frame.yaw == yaw
    np.testing.assert_allclose(turned_plan.path, flat_plan.path, atol=1e-12)  # planned in the map's own axes
    assert turned_plan.area.equals_exact(flat_plan.area, 0.0)
    route = _path_of(caller_frame_collections(turned_plan)["path.geojson"])
    np.testing.assert_allclose(route, to_world(flat_plan.path), atol=1e-9)
    np.testing.assert_allclose(route[0], to_world(start_flat)[0], atol=1e-9)
    cells = caller_frame_collections(turned_plan)["cells.geojson"]["features"]
    world = shapely.union_all([shapely.geometry.shape(f["geometry"]) for f in cells])
    expected = shapely.affinity.rotate(flat_plan.area, yaw, origin=origin, use_radians=True)
    assert world.symmetric_difference(expected).area < 1e-9
    # the L's notch is at the top right of the image: in the world it is turned by 30 degrees
    notch = to_world(np.array([[4.5 + origin[0], 2.75 + origin[1]]]))[0]
    assert not world.contains(Point(notch))


def _path_of(doc: dict) -> np.ndarray:
    f = next(f for f in doc["features"] if f["properties"]["role"] == "path")
    return np.asarray(f["geometry"]["coordinates"], float)


def test_plain_grid_refuses_a_yaw_naming_the_file_and_field(tmp_path):
    from covplan.grid import OccupancyGrid

    path = _write_map(tmp_path, _room_pixels(), origin=[0.0, 0.0, 0.5])
    with pytest.raises(MissionError) as info:
        OccupancyGrid.load_ros(path)
    e = info.value
    assert e.file == str(path) and e.field == "origin" and "yaw" in e.message
    assert path.read_text().splitlines()[e.line - 1].startswith("origin:")


def test_negate_reads_the_inverted_image_alike(tmp_path):
    a = _map_area(_write_map(tmp_path, _room_pixels(), "a"))
    b = _map_area(_write_map(tmp_path, 255 - _room_pixels(), "b", negate=1))
    assert a.polygon.area > 10 and a.polygon.symmetric_difference(b.polygon).area == 0


def test_thresholds_decide_what_is_free(tmp_path):
    px = _room_pixels()
    px[5:35, 5:20] = 128  # occupancy 0.498: unknown by default, free under free_thresh 0.6
    default = _map_area(_write_map(tmp_path, px, "d"))
    loose = _map_area(_write_map(tmp_path, px, "l", free_thresh=0.6, occupied_thresh=0.9))
    assert loose.polygon.area > default.polygon.area + 0.9 * 1.5 * 3.0
    assert loose.polygon.area == pytest.approx(_map_area(_write_map(tmp_path, _room_pixels(), "r")).polygon.area,
                                               rel=1e-9)


def test_scale_mode_reads_transparent_pixels_as_unknown(tmp_path):
    rgba = np.dstack([_room_pixels()] * 3 + [np.full((40, 60), 255, np.uint8)])
    rgba[5:35, 5:20, 3] = 0  # white but transparent
    trinary = _map_area(_write_map(tmp_path, rgba, "t"))
    scale = _map_area(_write_map(tmp_path, rgba, "s", mode="scale"))
    # trinary reads the colour (free), scale the transparency (unknown: an obstacle by default)
    assert trinary.polygon.area - scale.polygon.area > 0.9 * 1.5 * 3.0
    assert not scale.polygon.contains(Point(1.0, 2.0)) and trinary.polygon.contains(Point(1.0, 2.0))


def test_raw_mode_reads_occupancy_percent(tmp_path):
    """raw: the pixel value is the occupancy (0 free, 100 occupied, 255 unknown), as map_saver
    writes it; read as trinary the same image has the room as walls and the unknown corner free."""
    px = _room_pixels()
    raw = np.where(px == 254, 0, np.where(px == 0, 100, 255)).astype(np.uint8)
    a = _map_area(_write_map(tmp_path, raw, "raw", image="pgm", mode="raw"))
    b = _map_area(_write_map(tmp_path, _room_pixels(), "tri"))
    assert a.polygon.symmetric_difference(b.polygon).area == 0
    misread = _map_area(_write_map(tmp_path, raw, "as_trinary", image="pgm"))
    assert misread.polygon.intersection(b.polygon).area == 0


@pytest.mark.parametrize(
    ("meta", "field", "words"),
    [({"mode": "probability"}, "mode", "unknown map mode"),
     ({"mode": "raw", "negate": 1}, "negate", "Nav2"),
     ({"free_thresh": 0.7}, "free_thresh", "below"),
     ({"origin": [0.0, "x", 0.0]}, "origin", "[x, y, yaw]"),
     ({"resolution": 0}, "resolution", "positive")],
    ids=["mode", "raw-negate", "thresholds", "origin", "resolution"],
)
def test_map_yaml_problems_name_the_file_line_and_field(tmp_path, registry, meta, field, words):
    path = _write_map(tmp_path, _room_pixels(), **meta)
    mission = tmp_path / "mission.yaml"
    mission.write_text(f"name: m\narea:\n  file: {path.name}\n")
    with pytest.raises(MissionError) as info:
        covplan.plan(load_mission(mission, registry), registry)
    e = info.value
    assert e.file == str(path) and e.field == field and words in e.message
    assert path.read_text().splitlines()[e.line - 1].startswith(f"{field}:")
