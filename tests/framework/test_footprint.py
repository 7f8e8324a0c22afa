"""The route keeps the robot's footprint (radius and margin) inside the area as given: generated
occupancy-grid floors (jagged walls, furniture specks under ``min_hole_area``) planned with the
default mission, the route measured against the map's exact free cells, as the simulator's world
is. Plus the margin's rule and the map's specks as the planner reads them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import covplan
from covplan.area import prepare_area
from covplan.area_update import exact_free_space
from covplan.grid import OccupancyGrid
from covplan.mission import AreaSpec

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
from plan_families import office_floor, write_floor_map  # noqa: E402

RES = 0.05
#: how much nearer than its clearance the route may come: the polygonal offsets' chords round a
#: corner (0.5 % of it) and the fit's millimetre
TOL = 3e-3


def _floor_pixels(rng: np.random.Generator) -> np.ndarray:
    """Two rooms joined by a door, walls jagged by a cell here and there, a few one- and
    four-cell specks (table legs) in the open: 254 free, 0 occupied, top row first."""
    h, w = 100, 140
    px = np.zeros((h, w), np.uint8)
    px[8:92, 8:68] = 254
    px[8:92, 72:132] = 254
    door = int(rng.integers(30, 60))
    px[door:door + 18, 68:72] = 254
    for _ in range(int(rng.integers(10, 40))):  # jags of the walls
        y, x = int(rng.integers(8, 92)), int(rng.choice([8, 67, 72, 131]))
        px[y:y + int(rng.integers(1, 4)), x] = 0
    for _ in range(int(rng.integers(3, 9))):  # specks
        y, x, s = int(rng.integers(20, 80)), int(rng.integers(16, 124)), int(rng.integers(1, 3))
        if not 64 <= x <= 76:
            px[y:y + s, x:x + s] = 0
    return px


def _least_clearance(path: np.ndarray, world) -> float:
    """The least distance of the path (sampled every centimetre) from the world's obstacles."""
    d = np.diff(path, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / 0.01)).astype(int)
    pts = np.vstack([a + (b - a) * np.linspace(0, 1, k, endpoint=False)[:, None]
                     for a, b, k in zip(path[:-1], path[1:], n, strict=True)] + [path[-1:]])
    return float(shapely.distance(world.boundary, shapely.points(pts)).min())


@settings(max_examples=6, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
def test_the_route_keeps_the_footprint_off_the_maps_walls_and_specks(tmp_path_factory, registry, seed):
    tmp = tmp_path_factory.mktemp("floor")
    path = write_floor_map(tmp, _floor_pixels(np.random.default_rng(seed)))
    start = [1.0, 1.0]
    plan = covplan.plan({"name": "floor", "area": {"file": str(path)}, "start": start}, registry)
    world = exact_free_space(OccupancyGrid.load_ros(path), near=np.array(start))
    assert len(plan.area.interiors) < len(world.interiors)  # the specks make no cells of their own
    route = plan.path[1:] if not world.buffer(-0.22).covers(shapely.Point(plan.path[0])) else plan.path
    keep = 0.17 + 0.05  # the default robot's radius and margin
    assert _least_clearance(route, world) >= keep - TOL
    m = plan.metrics
    assert m["coverage_met"] == 1.0 or any("short of the target" in n for n in plan.notes)


def test_ignoring_specks_sweeps_over_them(tmp_path, registry):
    px = np.zeros((60, 80), np.uint8)
    px[5:55, 5:75] = 254
    px[30, 40] = 0  # one cell, 0.0025 m^2
    path = write_floor_map(tmp_path, px)
    world = exact_free_space(OccupancyGrid.load_ros(path), near=np.array([1.0, 1.0]))
    speck = shapely.Polygon(world.interiors[0])
    mission = {"name": "speck", "area": {"file": str(path)}, "start": [1.0, 1.0]}
    avoided = covplan.plan(mission, registry)
    ignored = covplan.plan({**mission, "area": {"file": str(path), "specks": "ignore"}}, registry)
    route_a, route_i = shapely.linestrings(avoided.path), shapely.linestrings(ignored.path)
    assert route_a.distance(speck) >= 0.22 - TOL
    assert route_i.distance(speck) < 0.22  # a sweep line runs over or beside it


def test_a_maps_specks_are_read_as_obstacles_apart_from_the_area(tmp_path):
    px = np.zeros((60, 80), np.uint8)
    px[5:55, 5:75] = 254
    px[20, 20] = 0
    px[40:42, 60:62] = 0
    px[10:30, 50:60] = 0  # a hole of 0.05 m^2: over min_hole_area, a hole of the area
    prepared = prepare_area(AreaSpec(file=str(write_floor_map(tmp_path, px))), tmp_path)
    assert len(prepared.polygon.interiors) == 1
    parts = shapely.get_parts(prepared.specks)
    assert len(parts) == 2
    assert sorted(round(g.area / RES**2) for g in parts) == [1, 4]
    assert prepared.polygon.covers(prepared.specks)


@pytest.mark.parametrize("margin", [0.0, 0.05, 0.1])
def test_the_margin_is_kept_beyond_the_radius(registry, margin):
    room = [[0, 0], [4, 0], [4, 3], [2.5, 3], [2.5, 1.5], [0, 1.5]]
    plan = covplan.plan({"name": "m", "area": {"polygon": room}, "start": [0.5, 0.5],
                         "robot": {"coverage_width": 0.3, "radius": 0.17, "margin": margin}}, registry)
    assert _least_clearance(plan.path[1:], shapely.Polygon(room)) >= 0.17 + margin - TOL


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 2**31 - 1), inset=st.floats(1e-6, 0.1))
def test_nearest_inside_shrinks_only_round_the_point_and_finds_the_same_point(seed, inset):
    import math

    from covplan.geometry import nearest_inside

    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 2 * math.pi, 24))
    poly = shapely.Polygon(np.c_[np.cos(t), np.sin(t)] * rng.uniform(2, 6, 24)[:, None]).buffer(0)
    p = rng.uniform(-8, 8, 2)
    if not isinstance(poly, shapely.Polygon) or poly.covers(shapely.Point(p)):
        return
    inner = poly.buffer(-inset)
    _, ref = shapely.ops.nearest_points(shapely.Point(p), inner if not inner.is_empty else poly)
    np.testing.assert_allclose(nearest_inside(poly, p, inset), [ref.x, ref.y], atol=1e-7)


def test_cells_touching_only_at_a_corner_keep_the_exact_free_space_whole(tmp_path):
    # two rooms joined by one diagonal touch of free cells: one 8-connected component, whose
    # cells' polygon comes apart at the corner; the exact space must keep both rooms
    px = np.zeros((60, 100), np.uint8)
    px[5:55, 5:49] = 254
    px[5:55, 51:95] = 254
    px[30, 49] = 254
    px[31, 50] = 254  # touches (30, 49) at a corner only
    prepared = prepare_area(AreaSpec(file=str(write_floor_map(tmp_path, px)), clean_radius=0.0), tmp_path)
    assert prepared.raw_local.area == pytest.approx(prepared.polygon.area, rel=0.02)
    assert prepared.raw_local.area > 0.9 * (2 * 50 * 44 * RES**2)


def test_a_zero_area_ring_is_no_wall():
    """A degenerate hole (a ring of zero area, as a union of touching cells can leave) adds no
    depth to the simplification's excess: deep inside the area it would keep the whole route
    that far off the walls."""
    from shapely.geometry import Polygon, box

    from covplan.area import simplified_excess_depth

    ring = [(2.35, 2.55), (2.4, 2.55), (2.4, 2.5500000000000003), (2.35, 2.55)]
    raw = Polygon(box(0, 0, 5, 5).exterior.coords, [ring])
    assert raw.area == pytest.approx(25.0)
    assert simplified_excess_depth(raw, box(0, 0, 5, 5)) == 0.0
    dented = Polygon([(0, 0), (5, 0), (5, 5), (2.5, 4.9), (0, 5)])  # a 0.1 m dent Douglas-Peucker bridges
    assert simplified_excess_depth(dented, box(0, 0, 5, 5)) == pytest.approx(0.1)


@settings(max_examples=8, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
def test_office_floors_read_with_their_specks_filled_and_no_degenerate_rings(tmp_path_factory, seed):
    """Generated office floors (rooms off a corridor, desks, specks, jagged walls): the area as
    given with its specks filled has no zero-area hole, and the simplification's excess depth stays
    within its tolerance (a deeper one would raise the plan's clearance)."""
    from covplan.area import simplified_excess_depth
    from covplan.mission import load_mission
    from covplan.planner import given_free_space, prepare

    tmp = tmp_path_factory.mktemp("office")
    path = write_floor_map(tmp, office_floor(np.random.default_rng(seed)))
    prepared = prepare(load_mission({"name": "office", "area": {"file": str(path)}}))
    filled = given_free_space(prepared, avoid_specks=False)
    assert all(shapely.Polygon(h).area > 1e-9 for h in filled.interiors)
    tolerance = float(prepared.notes[0].split("(")[1].split(" m)")[0]) if "Douglas" in prepared.notes[0] else 0.1
    assert simplified_excess_depth(filled, prepared.polygon) <= tolerance + 0.05
