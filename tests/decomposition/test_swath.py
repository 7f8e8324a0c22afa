"""The metrics' swath in pieces is the one-buffer swath (to the arcs' discretisation).

(Here because the plan quality figures of the decomposition tests rest on it.)"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from covplan.metrics import SWATH_PIECE, coverage_figures, swath


@pytest.mark.parametrize("n", [2, SWATH_PIECE + 1, SWATH_PIECE + 2, 150, 400])
def test_swath_in_pieces_is_the_whole_buffer(n):
    rng = np.random.default_rng(n)
    p = rng.uniform(0, 10, (n, 2))
    if n > 8:
        p[5] = p[4]  # a zero-length segment
        p[7] = p[4]  # and a return to the same point
    whole = LineString(p).buffer(0.25, cap_style="flat")
    got = swath(p, 0.5)
    assert got.is_valid
    assert got.symmetric_difference(whole).area <= 2e-6 * whole.area
    # the flat caps stay flat: nothing beyond the first segment's start
    d = p[1] - p[0]
    d /= np.linalg.norm(d)
    beyond = shapely.Point(p[0] - 0.05 * d).buffer(1e-3)
    assert not got.contains(beyond) or whole.contains(beyond)


def test_coverage_figures_of_a_boustrophedon_route():
    """Ten 10 m lines 1 m apart joined by turns, width 1: covers the 10 x 10 square exactly
    once (overlap only at the turns), no spill from the lines."""
    pts = []
    for k in range(10):
        y = 0.5 + k
        xs = (0.0, 10.0) if k % 2 == 0 else (10.0, 0.0)
        pts += [(xs[0], y), (xs[1], y)]
    p = np.array(pts * 4)  # the route driven four times: many pieces, same swath
    sq = shapely.box(0, 0, 10, 10)
    f = coverage_figures(p, sq, 1.0)
    g = coverage_figures(p[:20], sq, 1.0)
    assert f["coverage_ratio"] == pytest.approx(g["coverage_ratio"], abs=1e-6)
    assert f["coverage_ratio"] > 0.999
