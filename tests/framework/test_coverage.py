"""The area coverage function and the dynamic area update, on synthetic grids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from covplan.area_update import area_error, default_epsilon, remaining_area
from covplan.coverage import CoverageGrid
from covplan.grid import OccupancyGrid


def test_sweep_covers_the_swath_area():
    area = box(0, 0, 10, 4)
    cov = CoverageGrid.for_area(area, width=1.0, resolution=0.02)
    gain = cov.sweep(np.array([1.0, 2.0]), np.array([9.0, 2.0]), t=1.0)
    expected = 8.0 * 1.0 + np.pi * 0.25  # rectangle + round ends
    assert gain == pytest.approx(expected, rel=0.02)
    assert cov.a_cov == pytest.approx(gain)
    assert cov.history == [(1.0, cov.a_cov)]
    assert cov.gain(np.array([1.0, 2.0]), np.array([9.0, 2.0])) == 0.0, "the same swath again gains nothing"


def test_best_offset_moves_toward_uncovered_area():
    area = box(0, 0, 10, 4)
    cov = CoverageGrid.for_area(area, width=1.0, resolution=0.05)
    cov.sweep(np.array([0.5, 1.5]), np.array([9.5, 1.5]))
    # the next sweep planned 0.8 m above overlaps; shifting up by 0.2 m gains more
    off, gain = cov.best_offset(np.array([0.5, 2.3]), np.array([9.5, 2.3]), np.array([-0.2, -0.1, 0.0, 0.1, 0.2]))
    assert off == pytest.approx(0.2) and gain > cov.gain(np.array([0.5, 2.3]), np.array([9.5, 2.3]))


def test_best_offset_with_the_next_sweep_fills_gaps_but_does_not_make_them():
    area = box(0, 0, 10, 4)
    cov = CoverageGrid.for_area(area, width=1.0, resolution=0.05)
    cov.sweep(np.array([0.5, 0.5]), np.array([9.5, 0.5]))  # previous sweep, where planned
    p, q, nxt = np.array([0.5, 1.5]), np.array([9.5, 1.5]), (np.array([9.5, 2.5]), np.array([0.5, 2.5]))
    offsets = np.array([-0.2, -0.1, 0.0, 0.1, 0.2])
    # swaths that already touch: no shift (shifting away would open a gap before the next sweep)
    assert cov.best_offset(p, q, offsets, then=nxt)[0] == 0.0
    off, gain = cov.best_offset(p, q, offsets, then=nxt)
    assert gain > cov.gain_with(p + [0, 0.2], q + [0, 0.2], nxt)
    # a previous sweep that drifted 0.2 m down left a gap, and the next sweep overlaps this one:
    # shifting down fills the gap without opening another
    drifted = CoverageGrid.for_area(area, width=1.0, resolution=0.05)
    drifted.sweep(np.array([0.5, 0.3]), np.array([9.5, 0.3]))
    close = (np.array([9.5, 2.3]), np.array([0.5, 2.3]))
    assert drifted.best_offset(p, q, offsets, then=close)[0] == pytest.approx(-0.2)
    # moving the gap from behind the sweep to before the next one gains nothing: no shift
    assert drifted.best_offset(p, q, offsets, then=nxt)[0] == 0.0


def test_best_offset_respects_a_veto():
    area = box(0, 0, 10, 4)
    cov = CoverageGrid.for_area(area, width=1.0, resolution=0.05)
    off, _ = cov.best_offset(np.array([0.5, 3.5]), np.array([9.5, 3.5]), np.array([0.0, 0.3]),
                             blocked=lambda a, b: max(a[1], b[1]) > 3.5)
    assert off == 0.0


def _grid_from_world(world: Polygon, res: float = 0.05, pad: float = 0.5) -> OccupancyGrid:
    """A fully observed grid of ``world``: free inside, occupied on a 2-cell band at its walls."""
    minx, miny, maxx, maxy = world.bounds
    origin = (minx - pad, miny - pad)
    w = int((maxx - minx + 2 * pad) / res)
    h = int((maxy - miny + 2 * pad) / res)
    xs = origin[0] + (np.arange(w) + 0.5) * res
    ys = origin[1] + (np.arange(h) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    import shapely

    inside = shapely.contains_xy(world, gx, gy)
    near = shapely.contains_xy(world.boundary.buffer(2 * res), gx, gy)
    lo = np.zeros((h, w))
    lo[inside] = -5
    lo[near & ~inside] = 5
    return OccupancyGrid(lo, res, origin)


def test_area_error_is_small_when_the_world_matches_the_map():
    room = box(0, 0, 8, 6)
    upd = area_error(_grid_from_world(room), room, np.array([4.0, 3.0]))
    assert upd.e_area < 0.5
    assert upd.n_outliers == 0 and abs(upd.transform[0]) < 0.05


def test_area_error_sees_an_unmapped_box():
    room = box(0, 0, 8, 6)
    world = room.difference(box(3, 2, 5, 4))  # a 2 x 2 m box the map does not have
    upd = area_error(_grid_from_world(world), room, np.array([1.0, 1.0]))
    assert upd.e_area == pytest.approx(4.0, rel=0.15)
    assert upd.n_outliers >= 4
    assert upd.e_area > default_epsilon([7.0] * 10, 0.5)


def test_remaining_area_excludes_covered_and_obstacles():
    room = box(0, 0, 8, 6)
    world = room.difference(box(3, 2, 5, 4))
    cov = CoverageGrid.for_area(room, width=0.5, resolution=0.05)
    for y in np.arange(0.25, 2.0, 0.5):
        cov.sweep(np.array([0.25, y]), np.array([7.75, y]))
    parts = remaining_area(room, _grid_from_world(world), cov.covered_polygon(), np.array([1.0, 1.0]), 0.17, 0.5)
    assert parts, "something is left"
    left = parts[0]
    assert left.intersection(box(0, 0, 8, 1.8)).area < 0.5, "covered strip is not left to do"
    assert left.intersection(box(3.2, 2.2, 4.8, 3.8)).area == 0.0, "the box is not left to do"
    assert left.area > 20


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-1, 6), st.floats(-1, 5)), min_size=2, max_size=12))
def test_covered_area_counted_as_swept_equals_a_recount(points):
    from covplan.coverage import CoverageGrid

    grid = CoverageGrid.for_area(Polygon([(0, 0), (5, 0), (5, 4), (0, 4)]), 0.5, 0.05)
    total = 0.0
    for p, q in zip(points[:-1], points[1:], strict=False):
        total += grid.sweep(np.array(p), np.array(q))
    recount = float((grid.covered & grid.target).sum()) * grid.resolution**2
    assert grid.a_cov == pytest.approx(recount, abs=1e-9)
    assert total == pytest.approx(recount, abs=1e-9)


def test_reachable_region_of_parts_all_narrower_than_the_swath():
    """A re-plan's cells can be several parts, each narrower than a swath (no inset core): the
    disc at each part's pole where the robot fits there, not an error."""
    from shapely.geometry import MultiPolygon, box

    from covplan.coverage import coverage_target, reachable_region

    strips = MultiPolygon([box(0, 0, 3, 0.4), box(0, 2, 3, 2.4), box(5, 0, 5.2, 3)])  # the last: no room for r
    got = reachable_region(strips, 0.5, clearance=0.17)
    parts = [g for g in getattr(got, "geoms", [got])]
    assert len(parts) == 2 and all(strips.geoms[i].covers(parts[i]) for i in range(2))
    assert got.area > 0 and got.difference(strips).area < 1e-9
    reach, target = coverage_target(strips, 0.5, clearance=0.17)
    assert 0 < reach < 1 and target == max(0.0, min(0.995, reach - 0.005))
