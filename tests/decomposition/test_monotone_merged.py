"""BCD ``cells: monotone_merged``: Choset's monotone cells merged while the union stays monotone
across the slices with no notch a turn could cross. The partition invariant on every input, cells
monotone along the slices, far fewer cells than exact convexity on a jagged outline, and plans
whose path never leaves the area (the pattern pulls back line ends whose turn would)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from decomp_shapes import DEGENERATE_AREAS, WIDE_AREAS, random_area, real_areas
from shapely.geometry import LineString, Polygon
from test_decomposition import assert_monotone, assert_partition, context, decomposer, plan

from covplan_plugins.decomposition.bcd import chain_notch, x_monotone

OPTS = {"cells": "monotone_merged"}
RANDOM = {"random_100_0": random_area(100, 0, 100), "random_100_5": random_area(100, 5, 105),
          "random_1000_0": random_area(1000, 0, 1000), "random_1000_20": random_area(1000, 20, 1020)}


def _width(area: Polygon) -> float:
    return max(math.sqrt(area.area) / 40, 1e-3)


@pytest.mark.parametrize("shape", sorted({**WIDE_AREAS, **DEGENERATE_AREAS, **RANDOM}))
def test_partition(registry, shape):
    area = {**WIDE_AREAS, **DEGENERATE_AREAS, **RANDOM}[shape]
    cells = decomposer(registry, "bcd", OPTS).decompose(area, context(registry, area, _width(area)))
    assert_partition(area, cells, "bcd", OPTS)


@pytest.mark.parametrize("angle_deg", [0.0, 90.0, 37.0])
@pytest.mark.parametrize("shape", sorted(WIDE_AREAS) + ["comb", "staircase", "same_x_holes", "diamond_holes"])
def test_cells_are_monotone_along_the_slices(registry, shape, angle_deg):
    area = {**WIDE_AREAS, **DEGENERATE_AREAS}[shape]
    opts = {**OPTS, "angle_deg": angle_deg}
    cells = decomposer(registry, "bcd", opts).decompose(area, context(registry, area, 0.5))
    assert_partition(area, cells, "bcd", opts)
    for c in cells:
        assert_monotone(c, math.radians(angle_deg))


def test_a_comb_keeps_its_teeth_apart(registry):
    """The comb's slots are notches deeper than any turn may cross: its teeth stay separate
    cells (Choset's 7), merged only where no step is left."""
    area = DEGENERATE_AREAS["comb"]
    cells = decomposer(registry, "bcd", {**OPTS, "angle_deg": 90.0}).decompose(area, context(registry, area, 0.5))
    assert len(cells) >= 7


def test_jagged_outline_gives_a_handful_of_cells(registry):
    area = RANDOM["random_1000_0"]
    ctx = context(registry, area, _width(area))
    merged = decomposer(registry, "bcd", OPTS).decompose(area, ctx)
    convex = decomposer(registry, "bcd", {}).decompose(area, ctx)
    nearly = decomposer(registry, "bcd", {"merge_concavity": 0.02}).decompose(area, ctx)
    monotone = decomposer(registry, "bcd", {"cells": "monotone"}).decompose(area, ctx)
    assert len(merged) < 0.05 * len(convex), (len(merged), len(convex))
    assert len(merged) < min(len(monotone), len(nearly)), (len(merged), len(monotone), len(nearly))


def test_merge_helpers():
    """x_monotone counts turns back in x beyond the jag; chain_notch sees a step in the ceiling
    (an L) and not a straight ceiling."""
    rect = np.array([(0, 0), (4, 0), (4, 1), (0, 1)], dtype=float)
    assert x_monotone([0, 1, 2, 3], rect) and chain_notch([0, 1, 2, 3], rect, 1.0) < 1e-12
    ell = np.array([(0, 0), (4, 0), (4, 1), (2, 1), (2, 3), (0, 3)], dtype=float)
    assert x_monotone(list(range(6)), ell)
    assert chain_notch(list(range(6)), ell, 1.0) > 0.5
    # a 1 cm jag backwards in x on the floor: monotone with a 2 cm tolerance, not without
    jag = np.array([(0, 0), (2, 0), (1.99, -0.01), (4, -0.01), (4, 1), (0, 1)], dtype=float)
    assert not x_monotone(list(range(6)), jag)
    assert x_monotone(list(range(6)), jag, 0.02)


def _assert_inside(p) -> None:
    free = p.area.buffer(1e-6)
    shapely.prepare(free)
    for k, seg in enumerate(p.segments):
        if len(seg.points) > 1:
            assert free.covers(LineString(seg.points)), f"{seg.kind} segment {k} leaves the area"


@pytest.mark.parametrize("shape", sorted(RANDOM) + ["u_shape", "room_pillars", "hexagon_hole", "trapezoid_room"])
def test_plans_stay_inside_the_area(registry, shape):
    area = {**WIDE_AREAS, **RANDOM}[shape]
    width = max(0.5, math.sqrt(area.area) / 40)
    p = plan(registry, area, "bcd", OPTS, width)
    _assert_inside(p)
    assert p.metrics["outside_ratio"] <= 0.01, p.metrics


def test_jagged_outline_plan_is_short_and_covers(registry):
    """random_1000_0: a handful of cells swept along their monotone direction cover the bar with
    a path within a quarter of the lower bound (exact convex cells: several times it)."""
    area = RANDOM["random_1000_0"]
    p = plan(registry, area, "bcd", OPTS, max(0.5, math.sqrt(area.area) / 40))
    assert p.metrics["coverage_ratio"] >= 0.995, p.metrics
    assert p.metrics["length_ratio"] < 1.25, p.metrics


def test_real_areas_stay_inside(registry):
    areas = real_areas()
    if not areas:
        pytest.skip("../shared/data/areas not found (set COVPLAN_SHARED_DATA)")
    for fid, area in areas:
        width = max(0.5, math.sqrt(area.area) / 40)
        cells = decomposer(registry, "bcd", OPTS).decompose(area, context(registry, area, width))
        assert_partition(area, cells, "bcd", OPTS)
        p = plan(registry, area, "bcd", OPTS, width)
        try:
            _assert_inside(p)
        except AssertionError as exc:
            raise AssertionError(f"{fid}: {exc}") from None
