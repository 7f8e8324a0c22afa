"""BCD ``monotone_merged`` keeps the slices at a wall edge nearly along them (``steep_cut_deg``):
merged into a neighbour, a hole's side 3-9 degrees off the sweeps lies beside a grid line that
passes it, and the wedge between them is up to a swath wide. Also the partition check's snap
rounded fallback (GEOS's floating overlay once dropped a hole from the union of such cells)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from decomp_shapes import random_area
from shapely.geometry import Polygon
from test_decomposition import assert_partition

from covplan.geometry import partition_mismatch
from covplan.interfaces import PlanContext
from covplan.metrics import coverage_figures
from covplan.planner import plan_area
from covplan_plugins.decomposition.bcd import BCD

WIDTH = 2.0


def room_with_tilted_hole(tilt_deg: float) -> Polygon:
    """A 40 x 30 m room; a quadrilateral hole whose right side, 8 m long, leans ``tilt_deg``
    off the vertical sweeps (its left side leans 9.5 degrees)."""
    t = math.radians(tilt_deg)
    x0, y0 = 20.7, 10.0
    hole = [(x0 - 6, y0 + 1), (x0, y0), (x0 + 8 * math.sin(t), y0 + 8 * math.cos(t)), (x0 - 5, y0 + 7)]
    return Polygon([(0, 0), (40, 0), (40, 30), (0, 30)], [hole])


def plan_room(registry, area: Polygon, steep_cut_deg: float, monkeypatch) -> tuple[list[Polygon], dict]:
    monkeypatch.setattr(BCD, "steep_cut_deg", steep_cut_deg)
    pattern = registry.get("pattern", "boustrophedon").cls
    plan = plan_area(area, np.zeros(2), decomposer=BCD(BCD.Params(cells="monotone_merged", angle_deg=90.0)),
                     pattern=pattern(pattern.Params(line_grid="shared", gap_spurs_to=None, walls="spurs")),
                     stitcher=registry.get("stitching", "modified_tsp").cls(),
                     transit=registry.get("transit", "visibility").cls(), spacing=WIDTH, width=WIDTH)
    return plan.cells, coverage_figures(plan.path, area, WIDTH)


@pytest.mark.parametrize("tilt_deg", [3.0, 6.0, 9.0])
def test_a_hole_side_nearly_along_the_sweeps_keeps_its_slices(registry, monkeypatch, tilt_deg):
    area = room_with_tilted_hole(tilt_deg)
    merged, merged_cov = plan_room(registry, area, 0.0, monkeypatch)
    kept, kept_cov = plan_room(registry, area, 10.0, monkeypatch)
    assert_partition(area, kept, "bcd", {"cells": "monotone_merged"})
    assert len(kept) > len(merged)
    # the steep side is now a cell's side: some cell's extreme x is one of its ends
    side = np.asarray(area.interiors[0].coords)[1:3]
    assert any(np.isclose(np.asarray(c.exterior.coords)[:, 0].max(), side[:, 0]).any() for c in kept)
    assert merged_cov["coverage_ratio"] < 0.99
    assert kept_cov["coverage_ratio"] >= 0.995
    assert kept_cov["outside_ratio"] <= 0.01


def test_sides_beyond_the_angle_are_merged_as_before(registry, monkeypatch):
    area = room_with_tilted_hole(12.0)
    merged, _ = plan_room(registry, area, 0.0, monkeypatch)
    assert len(plan_room(registry, area, 9.0, monkeypatch)[0]) == len(merged)
    assert len(plan_room(registry, area, 13.0, monkeypatch)[0]) > len(merged)


def test_partition_check_survives_an_overlay_that_drops_a_hole(registry, monkeypatch):
    """random_1000_h20's monotone cells with the steep cut at 20 degrees / one spacing: GEOS's
    floating union of the 83 cells loses a 5.2 m^2 hole no cell covers; snap rounding does not."""
    monkeypatch.setattr(BCD, "steep_cut_deg", 20.0)
    monkeypatch.setattr(BCD, "steep_min_len", 1.0)
    area = random_area(1000, 20, seed=1020)
    width = math.sqrt(area.area) / 40
    pattern = registry.get("pattern", "boustrophedon").cls
    ctx = PlanContext(start=np.asarray(area.exterior.coords[0]), spacing=width, coverage_width=width, seed=0,
                      pattern=pattern(pattern.Params(line_grid="shared")))
    cells = BCD(BCD.Params(cells="monotone_merged")).decompose(area, ctx)
    plain = shapely.union_all(cells).symmetric_difference(area).area
    if plain <= 1e-9 * area.area:
        pytest.skip("GEOS's plain union of these cells is exact now: nothing for the fallback to mend")
    assert plain > 1.0  # the lost hole
    assert partition_mismatch(area, cells) <= 1e-9 * area.area
    assert_partition(area, cells, "bcd", {"cells": "monotone_merged"})
