"""The boustrophedon pattern on non-convex cells: swept along a direction the cell is monotone
across (every line one segment), turns kept inside the area, and convex cells left as they were."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon, box

from covplan.geometry import reversals
from covplan.metrics import coverage_figures
from covplan_plugins.pattern import boustrophedon
from covplan_plugins.pattern.boustrophedon import (
    Boustrophedon,
    BoustrophedonParams,
    monotone_direction,
    non_convex,
    ring_ccw,
)

#: the pattern these tests are about: lines run to the walls, spurs into the corners they miss
SPURS = BoustrophedonParams(walls="spurs")

#: a U opening upwards, 15 x 10 with 4 m arms: its hull's MSA lines (along x) meet it twice
U = Polygon([(0, 0), (15, 0), (15, 10), (11, 10), (11, 4), (4, 4), (4, 10), (0, 10)])


def test_reversals_count_turns_back_beyond_the_tolerance():
    assert reversals(np.array([0.0, 1.0, 2.0, 1.0])) == 2
    assert reversals(np.array([0.0, 2.0, 1.0, 3.0, 0.5])) == 4
    assert reversals(np.array([0.0, 2.0, 1.99, 3.0, 0.5]), tol=0.05) == 2


def test_a_u_is_swept_across_its_arms():
    """Horizontal lines would meet both arms (the hull's MSA direction); vertical ones meet the
    U once each: the pattern takes them and every line is one segment inside the U."""
    assert non_convex(U)
    assert monotone_direction(ring_ccw(U), 0.0) == pytest.approx(math.pi / 2)
    pattern = Boustrophedon(SPURS).pattern(U, 0.5, 0.5, 0, U)
    assert abs(math.cos(pattern.angle)) < 1e-9
    free = U.buffer(1e-9)
    for ln in pattern.lines:
        assert free.covers(LineString(ln))
    free = U.buffer(1e-6)
    for k in range(4):
        assert free.covers(LineString(pattern.variant(k)))
    # the steps at the arms' inner feet pull back the ends whose turns would cross them (the
    # monotone_merged decomposition cuts there): what is left still covers most of the U
    assert coverage_figures(pattern.variant(0), U, 0.5)["coverage_ratio"] >= 0.95


def test_convex_cells_keep_the_msa_direction():
    cell = box(0, 0, 20, 10)
    assert not non_convex(cell)
    assert abs(math.sin(Boustrophedon(SPURS).pattern(cell, 0.5, 0.5, 0, cell).angle)) < 1e-9


SLOT = Polygon([(0, 0), (10, 0), (10, 6), (5.5, 6), (5.5, 3), (4.5, 3), (4.5, 6), (0, 6)])


@pytest.mark.parametrize("k", range(4))
def test_turns_across_a_notch_are_pulled_back_inside(k):
    """A 10 x 6 room with a 1 m wide, 3 m deep slot down from its ceiling, swept along y: the
    turns between the lines either side of the slot would cross it; every variant stays inside."""
    pattern = Boustrophedon(Boustrophedon.Params(walls="spurs", angle_deg=90.0)).pattern(SLOT, 0.5, 0.5, 0, SLOT)
    free = SLOT.buffer(1e-6)
    shapely.prepare(free)
    for kind, pts in pattern.variant_segments(k):
        assert free.covers(LineString(pts)), kind
    assert coverage_figures(pattern.variant(k), SLOT, 0.5)["coverage_ratio"] >= 0.95


def test_without_the_pull_back_a_turn_crosses_the_slot(monkeypatch):
    """The check above is not vacuous: with the ends left where the walls trim them, a turn of
    some variant leaves the room."""
    monkeypatch.setattr(boustrophedon, "safe_turns", lambda lines, spurs, region, width, reach_back=False: (lines, spurs))
    pattern = Boustrophedon(Boustrophedon.Params(walls="spurs", angle_deg=90.0)).pattern(SLOT, 0.5, 0.5, 0, SLOT)
    free = SLOT.buffer(1e-6)
    assert not all(free.covers(LineString(pattern.variant(k))) for k in range(4))


def test_a_sliver_thinner_than_a_swath_keeps_a_line():
    """A non-convex cell everywhere narrower than a swath at its walls still gets a line, where
    the robot fits (a tenth of a swath from the walls): no neighbour's lines reach it."""
    sliver = Polygon([(0, 0), (10, 0), (10, 0.4), (5, 0.35), (0, 0.4)])
    pattern = Boustrophedon(SPURS).pattern(sliver, 1.0, 1.0, 0, sliver)
    assert len(pattern.lines) == 1
    assert sliver.buffer(1e-9).covers(LineString(pattern.lines[0]))
