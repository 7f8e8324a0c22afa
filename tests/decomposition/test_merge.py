"""Nearly convex merging (``merge_concavity``): the gluing and depth helpers, and that the cells
still partition the area exactly, stay within the tolerance of convex, and get fewer on jagged
walls. Shapes come from ``decomp_shapes`` (the lead's fixed and seeded random areas)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from decomp_shapes import DEGENERATE_AREAS, WIDE_AREAS, random_area, real_areas
from shapely.geometry import LineString, Point, Polygon

from covplan.geometry import is_convex
from covplan.interfaces import PlanContext
from covplan.planner import plan_area
from covplan.testing import check_partition
from covplan_plugins.decomposition._polygon_utils import concavity, glue, greedy_merge


def _context(registry, area: Polygon, width: float) -> PlanContext:
    pattern = registry.get("pattern", "boustrophedon").cls()
    start = np.asarray(area.exterior.coords[0], dtype=float)
    return PlanContext(start=start, spacing=width, coverage_width=width, seed=0, pattern=pattern)


def _decompose(registry, name: str, area: Polygon, width: float, **opts) -> list[Polygon]:
    entry = registry.get("decomposition", name)
    return entry.cls(entry.cls.Params(**opts)).decompose(area, _context(registry, area, width))


def _depth(cell: Polygon) -> float:
    """An independent depth: the farthest cell vertex from the hull's boundary (shapely)."""
    ring = cell.convex_hull.exterior
    return max(ring.distance(Point(p)) for p in cell.exterior.coords)


# ----- helpers --------------------------------------------------------------------------------


def test_glue_takes_the_whole_shared_chain():
    """Two unit squares side by side whose common side carries a midpoint on both: glued along
    both pieces, the union is the 2 x 1 rectangle's cycle (the midpoint gone)."""
    pts = np.array([(0, 0), (1, 0), (1, 0.5), (1, 1), (0, 1), (2, 0), (2, 1)], dtype=float)
    left = [0, 1, 2, 3, 4]  # CCW, right side 1 -> 2 -> 3
    right = [1, 5, 6, 3, 2]  # CCW, left side 3 -> 2 -> 1
    merged = glue(left, right, 1, 2)
    assert merged is not None
    assert sorted(merged) == [0, 1, 3, 4, 5, 6]
    assert Polygon(pts[merged]).equals(Polygon([(0, 0), (2, 0), (2, 1), (0, 1)]))
    # glued from the other piece of the chain: the same polygon
    assert Polygon(pts[glue(left, right, 2, 3)]).equals(Polygon(pts[merged]))


def test_glue_joins_a_chain_of_two_edges_and_refuses_a_pinch():
    """A unit square and an L around its right and top sides: glued along the two-edge chain,
    the union is the 2 x 2 square. An L that also reaches the square's corner (0, 1) by a detour
    would enclose a triangle: its union is not a simple polygon, so no glue."""
    pts = np.array([(0, 0), (1, 0), (1, 1), (0, 1), (2, 0), (2, 2), (0, 2), (-1, 2), (-1, 1), (0.5, 1.5)])
    square = [0, 1, 2, 3]
    ell = [1, 4, 5, 6, 3, 2]
    assert Polygon(pts[ell]).is_valid and Polygon(pts[ell]).exterior.is_ccw
    merged = glue(square, ell, 1, 2)
    assert merged is not None and Polygon(pts[merged]).equals(Polygon([(0, 0), (2, 0), (2, 2), (0, 2)]))
    detour = [1, 4, 5, 7, 8, 3, 9, 2]
    assert Polygon(pts[detour]).is_valid and Polygon(pts[detour]).exterior.is_ccw
    assert glue(square, detour, 1, 2) is None


@pytest.mark.parametrize("depth", [0.0, 0.05, 0.3])
def test_concavity_is_the_notch_depth(depth):
    pts = np.array([(0, 0), (2, 0), (2, 1), (1, 1 - depth), (0, 1)], dtype=float)
    assert concavity([0, 1, 2, 3, 4], pts) == pytest.approx(depth, abs=1e-12)


def test_greedy_merge_respects_the_tolerance():
    """Four slabs under a shallow roof whose ridge sinks by 0.1: merged with 0.2, all one cell;
    with 0.05, never across the dip; with 0, as exactly convex cells."""
    xs = [0.0, 1.0, 2.0, 3.0, 4.0]
    top = [1.0, 1.0, 0.9, 1.0, 1.0]
    pts = np.array([(x, 0.0) for x in xs] + [(x, y) for x, y in zip(xs, top, strict=True)])
    n = len(xs)
    cells = [[k, k + 1, n + k + 1, n + k] for k in range(n - 1)]

    def cost(ids):  # fewer cells is always better here
        return 1.0

    assert len(greedy_merge(cells, pts, cost, max_concavity=0.2)) == 1
    some = greedy_merge(cells, pts, cost, max_concavity=0.05)
    assert len(some) == 2 and all(concavity(c, pts) <= 0.05 for c in some)
    exact = greedy_merge(cells, pts, cost)
    assert all(concavity(c, pts) <= 1e-12 for c in exact)


# ----- decompositions ---------------------------------------------------------------------------

SHAPES = {**WIDE_AREAS, **DEGENERATE_AREAS, "random_1000_0": random_area(1000, 0, 3),
          "random_1000_20": random_area(1000, 20, 4), "random_100_5": random_area(100, 5, 2)}


@pytest.mark.parametrize("name", ["bcd", "msa_ear_clip"])
@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_merged_cells_partition_and_stay_nearly_convex(registry, name, shape):
    area = SHAPES[shape]
    width = max(math.sqrt(area.area) / 40, 1e-3)
    frac = 0.05
    cells = _decompose(registry, name, area, width, merge_concavity=frac)
    check_partition(area, cells)
    for c in cells:
        assert not c.interiors and c.is_valid
        assert _depth(c) <= frac * width * (1 + 1e-9) + 1e-12


@pytest.mark.parametrize("name", ["bcd", "msa_ear_clip"])
def test_jagged_walls_give_far_fewer_cells(registry, name):
    """1000 jittered vertices: exact convexity cuts at every reflex vertex; 2 % of a swath of
    slack on convexity removes most cuts. The default stays exactly convex."""
    area = random_area(1000, 0, 3)
    width = max(0.5, math.sqrt(area.area) / 40)
    exact = _decompose(registry, name, area, width)
    merged = _decompose(registry, name, area, width, merge_concavity=0.02)
    assert all(is_convex(c) for c in exact)
    assert len(merged) < 0.5 * len(exact), (len(merged), len(exact))


@pytest.mark.parametrize("name", ["bcd", "msa_ear_clip"])
def test_merged_cells_on_the_real_areas(registry, name):
    areas = real_areas()
    if not areas:
        pytest.skip("../shared/data/areas not found (set COVPLAN_SHARED_DATA)")
    for fid, area in areas:
        width = max(0.5, math.sqrt(area.area) / 40)
        cells = _decompose(registry, name, area, width, merge_concavity=0.05)
        check_partition(area, cells)
        assert all(_depth(c) <= 0.05 * width * (1 + 1e-9) + 1e-12 for c in cells), fid


def _assert_path_inside(p, label: str) -> None:
    free = p.area.buffer(1e-6)
    shapely.prepare(free)
    for k, seg in enumerate(p.segments):
        if len(seg.points) > 1:
            assert free.covers(LineString(seg.points)), f"{label}: {seg.kind} segment {k} leaves the area"


def _plan(registry, area: Polygon, name: str, width: float, **opts):
    e = registry.get("decomposition", name)
    return plan_area(area, np.asarray(area.exterior.coords[0], dtype=float), decomposer=e.cls(e.cls.Params(**opts)),
                     pattern=registry.get("pattern", "boustrophedon").cls(),
                     stitcher=registry.get("stitching", "in_order").cls(),
                     transit=registry.get("transit", "visibility").cls(), spacing=width, width=width)


@pytest.mark.parametrize("name", ["bcd", "msa_ear_clip"])
@pytest.mark.parametrize("shape", ["random_1000_0", "random_1000_20", "random_100_5"])
def test_nearly_convex_cells_keep_the_path_inside(registry, name, shape):
    """A nearly convex cell's straight turns could cross a wall notch; the pattern pulls such ends
    back, so the whole path stays within 1e-6 m of the area."""
    area = SHAPES[shape]
    p = _plan(registry, area, name, max(0.5, math.sqrt(area.area) / 40), merge_concavity=0.02)
    _assert_path_inside(p, shape)


def test_nearly_convex_cells_keep_the_path_inside_on_the_real_areas(registry):
    areas = real_areas()
    if not areas:
        pytest.skip("../shared/data/areas not found (set COVPLAN_SHARED_DATA)")
    for fid, area in areas:
        _assert_path_inside(_plan(registry, area, "bcd", max(0.5, math.sqrt(area.area) / 40),
                                  merge_concavity=0.02), fid)
