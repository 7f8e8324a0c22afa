"""Gap spurs (``gap_spurs_to``): after stitching, out-and-back spurs from the route into the
largest pieces its swath left, the most area per metre first, until the coverage target. The
route keeps its start, end and every point it had; spurs stay inside the area and their swath
off the walls; a route already at the target is left alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon, box

from covplan.metrics import coverage_figures, swath
from covplan.planner import plan_area
from covplan.types import Segment
from covplan_plugins.decomposition.bcd import BCD
from covplan_plugins.pattern.boustrophedon import Boustrophedon, BoustrophedonParams
from covplan_plugins.pattern.gap_spurs import Spur, Unswept, insert_spurs

WIDTH = 2.0


def room_with_tilted_hole() -> Polygon:
    """A hole whose side leans 6 degrees off the vertical sweeps: merged monotone cells (with the
    steep cut off) leave a wedge beside it, coverage about 0.988."""
    t = math.radians(6.0)
    x0, y0 = 20.7, 10.0
    hole = [(x0 - 6, y0 + 1), (x0, y0), (x0 + 8 * math.sin(t), y0 + 8 * math.cos(t)), (x0 - 5, y0 + 7)]
    return Polygon([(0, 0), (40, 0), (40, 30), (0, 30)], [hole])


def plan(registry, area: Polygon, monkeypatch, **pattern):
    monkeypatch.setattr(BCD, "steep_cut_deg", 0.0)
    pattern.setdefault("gap_spurs_to", None)  # the plain patterns, unless a test sets a target
    return plan_area(area, np.zeros(2), decomposer=BCD(BCD.Params(cells="monotone_merged", angle_deg=90.0)),
                     pattern=Boustrophedon(BoustrophedonParams(walls="spurs", line_grid="shared", **pattern)),
                     stitcher=registry.get("stitching", "modified_tsp").cls(),
                     transit=registry.get("transit", "visibility").cls(), spacing=WIDTH, width=WIDTH)


@pytest.mark.parametrize("target", [0.995, 0.997])
def test_spurs_reach_the_target_inside_the_area(registry, monkeypatch, target):
    area = room_with_tilted_hole()
    before = plan(registry, area, monkeypatch)
    after = plan(registry, area, monkeypatch, gap_spurs_to=target)
    cov0 = coverage_figures(before.path, area, WIDTH)
    cov1 = coverage_figures(after.path, area, WIDTH)
    assert cov0["coverage_ratio"] < 0.99
    assert cov1["coverage_ratio"] >= target
    assert cov1["outside_ratio"] <= cov0["outside_ratio"] + 0.002
    assert area.buffer(1e-6).covers(LineString(after.path))
    np.testing.assert_allclose(after.path[0], before.path[0])
    np.testing.assert_allclose(after.path[-1], before.path[-1])
    # the route keeps every point it had, in order; what it gained are spurs out and back
    old = {tuple(np.round(p, 9)) for p in before.path}
    spurs = [s for s in after.segments if len(s.points) == 3 and np.allclose(s.points[0], s.points[2])]
    assert spurs
    assert old <= {tuple(np.round(p, 9)) for p in after.path}
    # what the spurs cost for what they sweep: here 1.9 m of route per square metre of the wedge
    # (sweeps: 1 / WIDTH = 0.5); a spur aimed at nothing in particular would cost far more
    extra = float(np.hypot(*np.diff(after.path, axis=0).T).sum() - np.hypot(*np.diff(before.path, axis=0).T).sum())
    gained = (cov1["coverage_ratio"] - cov0["coverage_ratio"]) * area.area
    assert 0 < extra < 3.0 * gained
    for s in spurs:  # a tip keeps half a swath from the walls: its turn-round stays inside
        assert area.exterior.distance(shapely.Point(s.points[1])) >= WIDTH / 2 - 1e-5
        assert all(shapely.Polygon(r).distance(shapely.Point(s.points[1])) >= WIDTH / 2 - 1e-5 for r in area.interiors)


def test_a_route_at_the_target_is_left_alone(registry, monkeypatch):
    area = box(0, 0, 20, 10)
    before = plan(registry, area, monkeypatch)
    after = plan(registry, area, monkeypatch, gap_spurs_to=0.99)
    assert coverage_figures(before.path, area, WIDTH)["coverage_ratio"] >= 0.99
    np.testing.assert_array_equal(after.path, before.path)


def test_insert_spurs_splits_the_segment_where_each_spur_leaves():
    segs = [Segment("sweep", np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0]]), 0),
            Segment("transit", np.array([[10.0, 5.0], [0.0, 5.0]]))]
    spurs = [Spur(1, 0.4, np.array([10.0, 2.0]), np.array([8.0, 2.0]), 1.0),   # edge 1: (10,0)-(10,5)
             Spur(0, 0.5, np.array([5.0, 0.0]), np.array([5.0, 1.0]), 1.0),    # edge 0
             Spur(2, 1.0, np.array([0.0, 5.0]), np.array([1.0, 4.0]), 1.0)]    # the transit's end
    out = insert_spurs(segs, spurs)
    assert [s.kind for s in out] == ["sweep", "turn", "sweep", "turn", "sweep", "transit", "turn"]
    path = np.vstack([out[0].points] + [s.points[1:] for s in out[1:]])
    expect = [[0, 0], [5, 0], [5, 1], [5, 0], [10, 0], [10, 2], [8, 2], [10, 2], [10, 5], [0, 5], [1, 4], [0, 5]]
    np.testing.assert_allclose(path, expect)
    assert all(s.cell == 0 for s in out[:5])


def test_unswept_gains_and_sweeping():
    area = box(0, 0, 10, 10)
    route = np.array([[0.0, 1.0], [10.0, 1.0]])
    u = Unswept(area.difference(swath(route, WIDTH)))
    assert u.area == pytest.approx(80.0)
    sw = shapely.buffer(shapely.linestrings([[5.0, 5.0], [5.0, 6.0]]), 1.0)
    g = u.gains(np.array([sw, shapely.buffer(shapely.Point(5.0, 1.0), 0.5)]))
    assert g[0] == pytest.approx(sw.area) and g[1] == pytest.approx(0.0)
    assert u.sweep(sw) == pytest.approx(sw.area)
    assert u.area == pytest.approx(80.0 - sw.area)


@pytest.mark.parametrize("n, holes", [(100, 5), (1000, 20)])
def test_the_bench_random_areas_reach_the_target_on_merged_monotone_cells(registry, n, holes):
    """The benchmark's random_100_h5 and random_1000_h20 at its width: merged monotone cells on
    the shared grid cover 0.9957 and 0.9925; the spurs take them to the target, off the walls."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
    from decomp_shapes import random_area, width_for

    area = random_area(n, holes, seed=n + holes)
    w = width_for(area)
    p = plan_area(area, np.asarray(area.exterior.coords[0]), decomposer=BCD(BCD.Params(cells="monotone_merged")),
                  pattern=Boustrophedon(BoustrophedonParams(walls="spurs", line_grid="shared", gap_spurs_to=0.996)),
                  stitcher=registry.get("stitching", "modified_tsp").cls(),
                  transit=registry.get("transit", "visibility").cls(), spacing=w, width=w)
    f = coverage_figures(p.path, area, w)
    assert f["coverage_ratio"] >= 0.996
    assert f["outside_ratio"] <= 0.005
    assert area.buffer(1e-6).covers(LineString(p.path))


def test_a_replan_spurs_only_into_the_cells_it_kept(registry, monkeypatch):
    """With ``keep_cell`` (an online re-plan leaving out what is covered) the spurs chase the kept
    cells' gaps, never the dropped cells."""
    area = room_with_tilted_hole()
    monkeypatch.setattr(BCD, "steep_cut_deg", 0.0)

    def left_half(cell: Polygon) -> bool:
        return cell.centroid.x < 20.0

    def run(**pattern):
        pattern.setdefault("gap_spurs_to", None)
        return plan_area(area, np.zeros(2), decomposer=BCD(BCD.Params(cells="monotone_merged", angle_deg=90.0)),
                         pattern=Boustrophedon(BoustrophedonParams(walls="spurs", line_grid="shared", **pattern)),
                         stitcher=registry.get("stitching", "modified_tsp").cls(),
                         transit=registry.get("transit", "visibility").cls(), spacing=WIDTH, width=WIDTH,
                         keep_cell=left_half)

    before, after = run(), run(gap_spurs_to=0.999)
    kept = shapely.union_all(after.cells)
    assert before.cells and all(c.centroid.x < 20.0 for c in after.cells)
    spurs = [s for s in after.segments if len(s.points) == 3 and np.allclose(s.points[0], s.points[2])]
    assert spurs
    for s in spurs:
        assert kept.buffer(WIDTH).covers(shapely.Point(s.points[1]))
    cov = coverage_figures(after.path, kept, WIDTH)["coverage_ratio"]
    assert cov > coverage_figures(before.path, kept, WIDTH)["coverage_ratio"]
