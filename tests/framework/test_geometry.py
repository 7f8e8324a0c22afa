"""covplan.geometry's small helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest


def test_edge_directions_longest_total_first_and_folded_mod_pi():
    from covplan.geometry import edge_directions

    # an L-shaped ring: 12 m of horizontal edges (east and west), 8 m of vertical ones
    ring = np.array([[0, 0], [6, 0], [6, 2], [2, 2], [2, 4], [0, 4]], float)
    nxt = np.roll(np.arange(len(ring)), -1)
    dirs = edge_directions(ring, nxt)
    assert len(dirs) == 2  # east and west edges are one direction, north and south the other
    assert dirs[0] == pytest.approx(0.0) and dirs[1] == pytest.approx(np.pi / 2)
    assert edge_directions(ring, nxt, max_candidates=1) == dirs[:1]


def test_turning_counts_sharp_corners_and_the_heading_change():
    """A boustrophedon of three lines: four right-angle corners, one revolution in all; a
    spur out and back adds a sharp corner and half a turn; collinear and duplicate points add
    nothing."""
    from covplan.geometry import turning

    zig = np.array([[0, 0], [4, 0], [4, 0.5], [0, 0.5], [0, 1.0], [4, 1.0]], dtype=float)
    sharp, turned = turning(zig)
    assert sharp == 4 and turned == pytest.approx(2 * math.pi)
    spur = np.array([[0, 0], [2, 0], [3, 0], [3, 0], [2, 0]], dtype=float)
    sharp, turned = turning(spur)
    assert sharp == 1 and turned == pytest.approx(math.pi)
    gentle = np.array([[0, 0], [1, 0], [2, 0.2], [3, 0.5]], dtype=float)
    assert turning(gentle)[0] == 0 and 0 < turning(gentle)[1] < math.radians(35)
    assert turning(np.array([[0.0, 0.0], [1.0, 0.0]])) == (0, 0.0)


def _star(radii: list[float], x0: float, y0: float):
    from shapely.geometry import Polygon

    a = np.linspace(0.0, 2.0 * math.pi, len(radii), endpoint=False)
    return Polygon(np.c_[x0 + np.array(radii) * np.cos(a), y0 + np.array(radii) * np.sin(a)])


@pytest.mark.parametrize("how", ["intersection", "difference", "union", "symmetric_difference"])
def test_overlay_is_the_plain_overlay_on_valid_inputs(how):
    import shapely
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from covplan.geometry import overlay

    @settings(max_examples=30, deadline=None, derandomize=True, database=None)
    @given(r1=st.lists(st.floats(1.0, 5.0), min_size=3, max_size=24), r2=st.lists(st.floats(1.0, 5.0), min_size=3, max_size=24),
           dx=st.floats(-3, 3), far=st.sampled_from([0.0, 5e5]))
    def check(r1, r2, dx, far):
        a, b = _star(r1, far, far), _star(r2, far + dx, far)
        got, want = overlay(a, b, how), getattr(shapely, how)(a, b)
        assert got.symmetric_difference(want).area <= 1e-9 * max(want.area, 1.0)

    check()


def test_overlay_repairs_what_a_floating_overlay_refuses():
    """A bow-tie (a ring crossing itself, as a mitred buffer of a map's outline can leave) makes
    GEOS raise a TopologyException; overlay() repairs it and snaps, and the result is the
    overlay of the repaired polygon (its two triangles), not lines."""
    import shapely
    from shapely.geometry import Polygon, box

    from covplan.geometry import overlay

    bow = Polygon([(0, 0), (2, 2), (2, 0), (0, 2)])
    with pytest.raises(shapely.errors.GEOSException):
        shapely.intersection(bow, box(0, 0, 1, 2))
    got = overlay(bow, box(0, 0, 1, 2), "intersection")
    assert got.geom_type in ("Polygon", "MultiPolygon") and got.is_valid
    assert got.area == pytest.approx(1.0)  # the left triangle (0,0), (1,1), (0,2)
    assert overlay(box(0, 0, 2, 2), bow, "difference").area == pytest.approx(2.0)  # the two side wedges


def test_polyline_from_keeps_the_rest_of_the_line_from_an_arc_length():
    """Over generated polylines and arc lengths: what is kept is as long as the line less ``s``,
    starts at the point ``s`` along it and ends where the line ends."""
    from shapely.geometry import LineString

    from covplan.geometry import polyline_from, polyline_length

    rng = np.random.default_rng(17)
    for _ in range(200):
        p = np.cumsum(rng.normal(size=(int(rng.integers(2, 9)), 2)), axis=0)
        total = polyline_length(p)
        s = float(rng.uniform(-0.5, total + 0.5))
        rest = polyline_from(p, s)
        assert np.allclose(rest[-1], p[-1])
        assert math.isclose(polyline_length(rest), max(0.0, total - max(s, 0.0)), abs_tol=1e-9)
        at = LineString(p).interpolate(min(max(s, 0.0), total))
        assert np.allclose(rest[0], [at.x, at.y], atol=1e-9)
