"""``line_grid: shared``: one grid of sweep lines for all the cells of a uni-directional (BCD)
decomposition instead of each cell spreading its own (inset half a swath from each of its sides)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import Polygon, box

from covplan.interfaces import PlanContext
from covplan.metrics import coverage_figures
from covplan.planner import check_partition, plan_area
from covplan_plugins.pattern.boustrophedon import Boustrophedon, BoustrophedonParams, grid_offsets

#: the pattern these tests are about: lines run to the walls, spurs into the corners they miss
SPURS = BoustrophedonParams(walls="spurs")

ROOM = box(0, 0, 20, 10)
#: the room cut into bands stacked across the sweeps (cuts that are no whole number of swaths apart)
BANDS = [box(0, 0, 20, 3.3), box(0, 3.3, 20, 6.1), box(0, 6.1, 20, 10)]


def lines_of(pattern: Boustrophedon, cells: list[Polygon], area: Polygon, width: float) -> list[np.ndarray]:
    return [np.array(pattern.pattern(c, width, width, i, area).lines) for i, c in enumerate(cells)]


def shared(angle_deg: float | None = None) -> Boustrophedon:
    return Boustrophedon(BoustrophedonParams(walls="spurs", line_grid="shared", angle_deg=angle_deg))


@pytest.mark.parametrize("angle_deg", [0.0, None])
def test_stacked_cells_get_the_lines_of_the_whole_room(angle_deg):
    whole = len(shared(angle_deg).pattern(ROOM, 1.0, 1.0, 0, ROOM).lines)
    per_cell = sum(map(len, lines_of(shared(angle_deg), BANDS, ROOM, 1.0)))
    assert whole == 10
    assert per_cell == whole
    # each cell spreading its own lines rounds each band's count up
    own = sum(map(len, lines_of(Boustrophedon(BoustrophedonParams(walls="spurs", angle_deg=angle_deg)), BANDS, ROOM, 1.0)))
    assert own > whole


def test_a_cell_without_neighbours_spreads_its_own_lines():
    area = Polygon([(0, 0), (18, 0), (14, 9), (3, 11)])
    own = Boustrophedon(SPURS).pattern(area, 1.0, 1.0, 0, area)
    grid = shared().pattern(area, 1.0, 1.0, 0, area)
    assert grid.angle == own.angle
    assert np.array_equal(np.array(grid.lines), np.array(own.lines))


def test_stacked_cells_sweep_one_grid_spacing_apart():
    ys = np.sort(np.concatenate([ln[:, :, 1].ravel() for ln in lines_of(shared(0.0), BANDS, ROOM, 1.0)]))
    levels = np.unique(np.round(ys, 9))
    assert levels[0] == pytest.approx(0.5) and levels[-1] == pytest.approx(9.5)
    assert np.allclose(np.diff(levels), 1.0)


def test_rotated_bands_find_the_grid_from_their_shared_edges():
    """Unset angle: each band takes the direction of its slices (rounded so that the world
    coordinates' rounding does not give two cells two grids) and the bands share one grid."""
    rot = [affinity.rotate(c, 33.0, origin=(0, 0)) for c in BANDS]
    room = affinity.rotate(ROOM, 33.0, origin=(0, 0))
    pats = [shared().pattern(c, 1.0, 1.0, i, room) for i, c in enumerate(rot)]
    assert {round(math.degrees(p.angle), 6) for p in pats} == {33.0}
    assert sum(len(p.lines) for p in pats) == 10


def test_grid_offsets_inset_at_walls_only():
    # bottom wall, top shared: a line half a swath above the wall, the grid above, none on the top side
    ys = grid_offsets(0.0, 3.3, 0.5, 1.0, 1.0, ("wall", "shared"), (-math.inf, 3.5), 1e-9)
    assert np.allclose(ys, [0.5, 1.5, 2.5])
    # a wall off the grid gets its own inset line, a grid line nearer than half a swath goes
    ys = grid_offsets(6.1, 9.8, 0.5, 1.0, 1.0, ("shared", "wall"), (5.5, math.inf), 1e-9)
    assert np.allclose(ys, [6.5, 7.5, 8.5, 9.3])
    # a slice continued by a wall (mixed) keeps the grid line the neighbour needs and adds the inset
    ys = grid_offsets(6.1, 9.8, 0.5, 1.0, 1.0, ("shared", "mixed"), (5.5, math.inf), 1e-9)
    assert np.allclose(ys, [6.5, 7.5, 8.5, 9.3, 9.5])


def test_a_hole_on_a_slice_keeps_its_wall_swept():
    """A hole whose bottom edge lies on a cell's side (axis-aligned holes swept along their edges):
    the strip along the hole is a wall's and needs its inset line."""
    area = Polygon(box(0, 0, 20, 10).exterior.coords, [box(6, 4.3, 12, 7).exterior.coords])
    cells = [box(0, 0, 20, 4.3), box(0, 4.3, 6, 7), box(12, 4.3, 20, 7), box(0, 7, 20, 10)]
    check_partition(area, cells)
    pats = [shared(0.0).pattern(c, 1.0, 1.0, i, area) for i, c in enumerate(cells)]
    path = np.vstack([p.variant(0) for p in pats])
    swath = shapely.buffer(shapely.linestrings(path), 0.5, cap_style="flat")
    strip = box(6, 3.8, 12, 4.3)  # along the hole's bottom
    assert strip.difference(swath).area < 0.01 * strip.area


def plan(area: Polygon, width: float, bcd_opts: dict, pattern: Boustrophedon, registry):
    bcd = registry.get("decomposition", "bcd").cls
    return plan_area(area, np.asarray(area.exterior.coords[0], dtype=float),
                     decomposer=bcd(bcd.Params(**bcd_opts)), pattern=pattern,
                     stitcher=registry.get("stitching", "modified_tsp").cls(),
                     transit=registry.get("transit", "visibility").cls(), spacing=width, width=width)


@pytest.fixture(scope="module")
def registry():
    from covplan.plugins import default_registry

    return default_registry()


def random_areas():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
    from decomp_shapes import random_area

    return {"random_10_h1": random_area(10, 1, seed=11), "random_100_h5": random_area(100, 5, seed=105)}


@pytest.mark.parametrize("name", ["random_10_h1", "random_100_h5"])
@pytest.mark.parametrize("bcd_opts", [{}, {"cells": "monotone_merged"}])
def test_random_areas_with_holes_meet_the_bar(registry, name, bcd_opts):
    """Coverage >= 0.995, outside <= 0.01 with the shared grid (at a 1 m swath on these 100 m
    areas; the benchmark's widths: test_shared_grid_walls.py)."""
    area = random_areas()[name]
    p = plan(area, 1.0, bcd_opts, shared(), registry)
    f = coverage_figures(p.path, area, 1.0)
    assert f["coverage_ratio"] >= 0.995
    assert f["outside_ratio"] <= 0.01
    assert float(shapely.distance(area, shapely.points(p.path)).max()) <= 1e-6


def test_shared_grid_sweeps_less_than_own_lines_on_a_jagged_area(registry):
    area = random_areas()["random_100_h5"]
    own = plan(area, 1.0, {}, Boustrophedon(SPURS), registry)
    grid = plan(area, 1.0, {}, shared(), registry)
    assert sum(map(len, (p.lines for p in grid.patterns))) < sum(map(len, (p.lines for p in own.patterns)))
    assert grid.metrics["length_ratio"] < own.metrics["length_ratio"]


def test_the_decomposition_does_not_depend_on_the_grid(registry):
    """The grid changes the drawn lines, not the cells (the decompositions' merge criterion is the
    pattern's plain per-cell cost): the partition is the default one and stays a partition."""
    area = random_areas()["random_100_h5"]
    bcd = registry.get("decomposition", "bcd").cls
    cells = {}
    for grid in ("cell", "shared"):
        pat = Boustrophedon(BoustrophedonParams(walls="spurs", line_grid=grid))
        ctx = PlanContext(start=np.asarray(area.exterior.coords[0]), spacing=1.0, coverage_width=1.0, seed=0, pattern=pat)
        cells[grid] = bcd().decompose(area, ctx)
    check_partition(area, cells["shared"])
    assert [c.wkb for c in cells["cell"]] == [c.wkb for c in cells["shared"]]
