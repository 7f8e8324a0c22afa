"""The boustrophedon's corner cuts: a spur beside a turn swept by a diagonal from the line instead
of out and back, the same swath (or more) for less length."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from covplan.geometry import polyline_length
from covplan.metrics import coverage_figures, swath
from covplan_plugins.pattern.boustrophedon import (
    Boustrophedon,
    corner_cut_depths,
)

CELLS = {
    "room": box(0, 0, 4.0, 4.25),
    "rectangle": box(0, 0, 20, 10),
    "parallelogram": Polygon([(0, 0), (30, 0), (36, 12), (6, 12)]),
    "leaning_45": Polygon([(0, 0), (12, 0), (20, 8), (8, 8)]),
    "trapezoid": Polygon([(0, 0), (14, 0), (11, 6), (2, 9)]),
}


def _pattern(cell: Polygon, width: float, **params):
    return Boustrophedon.tuned(walls="spurs", **params).pattern(cell, width, width, 0, cell)


@pytest.mark.parametrize("name", list(CELLS))
@pytest.mark.parametrize("width", [0.5, 1.0])
def test_cuts_shorten_every_variant_and_keep_its_swath(name, width):
    cell = CELLS[name]
    plain, cut = _pattern(cell, width, corner_cuts=False), _pattern(cell, width)
    for k in range(4):
        old, new = plain.variant(k), cut.variant(k)
        assert polyline_length(new) <= polyline_length(old) + 1e-9
        # the new swath holds the old one (to the arcs' discretisation) and spills no more
        assert swath(old, width).difference(swath(new, width)).area < 1e-4 * cell.area
        f_old, f_new = coverage_figures(old, cell, width), coverage_figures(new, cell, width)
        assert f_new["coverage_ratio"] >= f_old["coverage_ratio"] - 1e-6
        assert f_new["outside_ratio"] <= f_old["outside_ratio"] + 1e-6
        # the stitching's start/end points are the same
        for a, b in zip(plain.endpoints(k), cut.endpoints(k), strict=True):
            assert np.allclose(a, b)
        assert np.allclose(old[[0, -1]], new[[0, -1]])


def test_a_room_saves_most_of_its_spurs_length():
    """A 4 x 4.25 m room at 0.5 m: lines along the long side, a spur beside every turn."""
    cell, width = CELLS["room"], 0.5
    plain, cut = _pattern(cell, width, corner_cuts=False), _pattern(cell, width)
    assert cut.cuts is not None and (cut.cuts > 0).any() and plain.cuts is None
    old, new = polyline_length(plain.variant(0)), polyline_length(cut.variant(0))
    spurs = int((~np.isnan(cut.spurs[..., 0])).sum())
    assert spurs >= len(cut.lines)
    # each cut saves s + a - hypot(a, s) of the spur's 2 s; here well over 2 % of the path
    assert new < 0.98 * old


def test_no_cut_where_the_turn_does_not_pass_the_line_end():
    """A spur not on the straight line through the turn (a wall's vertex between the ends) is kept."""
    lines = np.array([[[0.0, 0.0], [0.0, 5.0]], [[1.0, 0.0], [1.0, 5.0]], [[2.0, 0.0], [2.0, 5.5]]])
    spurs = np.full((3, 2, 2, 2), np.nan)
    spurs[1, 1, 0] = [0.7, 5.0]  # toward line 0; the turn to line 2's higher top end rises
    spurs[1, 0, 0] = [0.7, 0.0]  # along the bottom wall, the turn to line 2 runs along it
    inner = box(-1, -1, 3, 7)
    d = corner_cut_depths(lines, spurs, 1.0, inner)
    assert d[1, 1, 0] == 0.0  # line 2's top end is higher: the turn leaves (1, 5) upward
    assert d[1, 0, 0] == pytest.approx(0.5)
    # and none where the diagonal would leave the inner area
    d = corner_cut_depths(lines, spurs, 1.0, box(0.69, -1, 3, 7).difference(box(0.69, 0.01, 0.9, 0.6)))
    assert d[1, 0, 0] < 0.5
