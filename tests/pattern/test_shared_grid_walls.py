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
from covplan_plugins.pattern.boustrophedon import (
    Boustrophedon,
    BoustrophedonParams,
    grid_offsets,
    walk_ring,
)
from covplan_plugins.pattern.clip import clip_lines
from covplan_plugins.pattern.regions import AreaGeometry
from covplan_plugins.pattern.spurs import end_spurs, ghost_spurs
from covplan_plugins.pattern.turns import safe_turns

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
    pat = Boustrophedon(BoustrophedonParams(walls="spurs", line_grid="shared", angle_deg=0.0))
    path = np.vstack([p.variant(0) for i, c in enumerate(cells) if (p := pat.pattern(c, 1.0, 1.0, i, area)).lines])
    swath = shapely.buffer(shapely.linestrings(path), 0.5, cap_style="flat")
    band = area.intersection(LineString([(0, 0), (10, 3)]).buffer(1.0, cap_style="flat")).intersection(
        shapely.box(2, -1, 9, 9))
    assert band.difference(swath).area <= 0.03 * band.area
    assert float(shapely.distance(area, shapely.points(path)).max()) <= 1e-6


@pytest.mark.parametrize("n, holes", [(100, 5), (1000, 20)])
def test_a_jagged_area_with_holes_meets_the_bar_at_the_bench_width(registry, n, holes):
    """The benchmark's random_100_h5 and random_1000_h20 (bcd's cells, most of the latter's too
    thin to hold a grid line of their own) at its width max(0.5, sqrt(area) / 40): coverage >=
    0.995, outside <= 0.01."""
    area = random_area(n, holes, seed=n + holes)
    w = width_for(area)
    bcd = registry.get("decomposition", "bcd").cls
    p = plan_area(area, np.asarray(area.exterior.coords[0], dtype=float), decomposer=bcd(),
                  pattern=Boustrophedon(BoustrophedonParams(walls="spurs", line_grid="shared")),
                  stitcher=registry.get("stitching", "modified_tsp").cls(),
                  transit=registry.get("transit", "visibility").cls(), spacing=w, width=w)
    f = coverage_figures(p.path, area, w)
    assert f["coverage_ratio"] >= 0.995
    assert f["outside_ratio"] <= 0.01
    assert math.isfinite(p.metrics["length_ratio"])
    assert float(shapely.distance(area, shapely.points(p.path)).max()) <= 1e-6


def test_a_pulled_back_line_end_keeps_a_spur_to_where_it_ended():
    """A hole's corner between two lines' ends blocks their turn: the ends are pulled back until
    it clears; on the shared grid (``reach_back``) a spur runs back along the line to its old end,
    which no neighbour's line would sweep."""
    region = Polygon(shapely.box(0, 0, 10, 4).exterior.coords, [shapely.box(8.8, 1.3, 9.8, 1.7).exterior.coords])
    lines = np.array([[[0.5, 1.0], [9.5, 1.0]], [[0.5, 2.0], [9.5, 2.0]]])
    plain, spurs = safe_turns(lines, None, region, 1.0)
    assert plain[:, 1, 0].max() < 8.8 and spurs is None
    kept, spurs = safe_turns(lines, None, region, 1.0, reach_back=True)
    assert np.allclose(kept, plain)
    assert np.allclose(spurs[:, 1], np.repeat(lines[:, 1][:, None, :], 2, axis=1))  # both sides
    assert np.isnan(spurs[:, 0]).all()  # the unmoved ends get none


def test_a_dip_keeps_the_grid_line_the_neighbour_relies_on():
    """A non-convex cell whose wall dips a little below the slice it shares with a neighbour: the
    grid line the neighbour leaves to it stays (its swath reaches the dip), no extra inset line;
    a dip deeper than the grid line's swath reaches gets its inset line too."""
    ys = grid_offsets(29.694, 32.905, 0.0, 1.0, 1.0, ("dip", "shared"), (-math.inf, 33.0), 1e-9)
    assert np.allclose(ys, [30.0, 31.0, 32.0])
    ys = grid_offsets(29.3, 32.905, 0.0, 1.0, 1.0, ("dip", "shared"), (-math.inf, 33.0), 1e-9)
    assert np.allclose(ys, [29.8, 30.0, 31.0, 32.0])


def test_a_jag_between_two_line_ends_is_walked_round():
    """A bump of the wall between two lines' ends blocks the straight spur from one toward the
    other; on the shared grid a spur walks round it along the inset ring instead."""
    area = Polygon([(0, 0), (10, 0), (10, 1.3), (9.75, 1.5), (10, 1.7), (10, 3), (0, 3)])
    rules = Boustrophedon(BoustrophedonParams(walls="spurs", line_grid="shared"))
    geo = AreaGeometry(area)
    raw = np.array([[[0.0, 1.0], [10.0, 1.0]], [[0.0, 2.0], [10.0, 2.0]]])
    inner = geo.inner(0.5 * (1 - rules.wall_tolerance), True)
    lines, kept = clip_lines(raw, geo.inner(0.5, True), inner, geo.inner(0.0, True), rules.piece_min * 0.5)
    trimmed = np.linalg.norm(lines - raw[kept], axis=2) > 1e-7
    straight = end_spurs(lines, trimmed, 1.0, inner, 0.0, rules.spur_fraction)
    assert np.isnan(straight[:, 1]).all()  # at the right ends: the bump is in the way
    loose = geo.inner(0.5 * (1.0 - rules.ghost_spur_graze), True)
    spurs = ghost_spurs(lines, trimmed, straight, (math.nan, math.nan), 0.0, geo.rings(inner), loose, 1.0, 1.0,
                        0.0, min(rules.spur_fraction, rules.ghost_spur_fraction), rules.ghost_spur_reach)
    up, down = spurs[0, 1, 1], spurs[1, 1, 0]
    assert 1.0 < up[1] <= 1.5 and 1.5 <= down[1] < 2.0  # each toward the other line, at most halfway
    assert up[0] < lines[0, 1, 0] and down[0] < lines[1, 1, 0]  # round the bump, not through it
    for tip, base in ((up, lines[0, 1]), (down, lines[1, 1])):
        assert area.buffer(-0.4).covers(LineString([base, tip]))
