"""``line_grid: shared`` at walls meeting the sweeps at a shallow angle: the spurs between two
cells' line ends run along the wall's inset ring (:func:`walk_ring`), so the long wedge there is
swept; a jagged area with holes meets the bar at the benchmark's width."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import LinearRing, LineString, Polygon

from covplan.metrics import coverage_figures
from covplan.planner import plan_area
from covplan_plugins.pattern.boustrophedon import Boustrophedon, BoustrophedonParams, walk_ring

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
from decomp_shapes import random_area, width_for  # noqa: E402

#: a wall from (0, 0) rising at about 11 degrees to (10, 2), then a square-ish room above it
SHALLOW = LinearRing([(0, 0), (10, 2), (10, 8), (0, 8)])


def test_walk_follows_a_side_wall_to_the_offset():
    square = LinearRing([(0, 0), (10, 0), (10, 10), (0, 10)])
    way = walk_ring([square], np.array([10.0, 3.0]), 0.0, 1.0, 3.5, 10.0, 1e-6)
    assert way is not None and np.allclose(way[-1], [10.0, 3.5])
    down = walk_ring([square], np.array([10.0, 3.0]), 0.0, -1.0, 2.5, 10.0, 1e-6)
    assert np.allclose(down[-1], [10.0, 2.5])


def test_walk_runs_along_a_shallow_wall_and_stops_where_it_turns_back():
    base = np.array([5.0, 1.0])  # on the shallow wall
    way = walk_ring([SHALLOW], base, 0.0, -1.0, 0.5, 20.0, 1e-6)
    assert np.allclose(way[-1], [2.5, 0.5])  # five times as far along the lines as across them
    # past the wall's lowest vertex the ring rises again: the walk ends at the vertex
    way = walk_ring([SHALLOW], base, 0.0, -1.0, -3.0, 20.0, 1e-6)
    assert np.allclose(way[-1], [0.0, 0.0])
    # no further than max_len along the ring
    way = walk_ring([SHALLOW], base, 0.0, -1.0, -3.0, 2.0, 1e-6)
    assert float(np.hypot(*(way[-1] - base))) <= 2.0 + 1e-9


def test_no_walk_from_far_off_the_ring():
    assert walk_ring([SHALLOW], np.array([5.0, 4.0]), 0.0, -1.0, 0.5, 20.0, 0.1) is None


def test_stacked_cells_sweep_the_wedge_at_a_shallow_wall():
    """Bands 0.7 swath thick stacked across the sweeps above a wall rising at 17 degrees: each
    holds one grid line or none, every line ends at the wall with no turn to the next; the strip
    along the wall (away from the acute corner no swath reaches) is swept all the same (spurs a
    quarter of the way straight toward the neighbour's line end left a quarter of it)."""
    area = Polygon([(0, 0), (10, 3), (10, 8), (0, 8)])
    cuts = [*np.round(np.arange(0.0, 7.9, 0.7), 6), 8.0]
    cells = [area.intersection(shapely.box(-1, a, 11, b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    pat = Boustrophedon(BoustrophedonParams(line_grid="shared", angle_deg=0.0))
    path = np.vstack([p.variant(0) for i, c in enumerate(cells) if (p := pat.pattern(c, 1.0, 1.0, i, area)).lines])
    swath = shapely.buffer(shapely.linestrings(path), 0.5, cap_style="flat")
    band = area.intersection(LineString([(0, 0), (10, 3)]).buffer(1.0, cap_style="flat")).intersection(
        shapely.box(2, -1, 9, 9))
    assert band.difference(swath).area <= 0.03 * band.area
    assert float(shapely.distance(area, shapely.points(path)).max()) <= 1e-6


@pytest.mark.parametrize("n, holes", [(1000, 20)])
def test_a_jagged_area_with_holes_meets_the_bar_at_the_bench_width(registry, n, holes):
    """The benchmark's random_1000_h20 (bcd's cells, most of them too thin to hold a grid line of
    their own) at its width max(0.5, sqrt(area) / 40): coverage >= 0.995, outside <= 0.01."""
    area = random_area(n, holes, seed=n + holes)
    w = width_for(area)
    bcd = registry.get("decomposition", "bcd").cls
    p = plan_area(area, np.asarray(area.exterior.coords[0], dtype=float), decomposer=bcd(),
                  pattern=Boustrophedon(BoustrophedonParams(line_grid="shared")),
                  stitcher=registry.get("stitching", "modified_tsp").cls(),
                  transit=registry.get("transit", "visibility").cls(), spacing=w, width=w)
    f = coverage_figures(p.path, area, w)
    assert f["coverage_ratio"] >= 0.995
    assert f["outside_ratio"] <= 0.01
    assert math.isfinite(p.metrics["length_ratio"])
    assert float(shapely.distance(area, shapely.points(p.path)).max()) <= 1e-6
