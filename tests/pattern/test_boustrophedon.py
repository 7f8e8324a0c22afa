"""The boustrophedon pattern on single cells: side-following outer lines, coverage near walls."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon, box

from covplan.metrics import coverage_figures
from covplan_plugins.pattern.boustrophedon import (
    Boustrophedon,
    BoustrophedonParams,
    outer_side_line,
    ring_ccw,
    run_into_tails,
)

#: the pattern these tests are about: lines run to the walls, spurs into the corners they miss
SPURS = BoustrophedonParams(walls="spurs")

#: a room whose left wall leans 0.25 degrees off the right one, like heidelberg room 104
LEANING_ROOM = Polygon([(0, 0), (6, 0), (6, 9.1), (0.04, 9.15)])
#: a corridor whose walls converge by 0.6 degrees over 24 m
CONVERGING_CORRIDOR = Polygon([(0, 0), (1.7, 0), (1.45, 24.3), (0.2, 24.3)])


def _cover(cell: Polygon, width: float, **params) -> float:
    pattern = Boustrophedon.tuned(walls="spurs", **params).pattern(cell, width, width, 0, cell)
    return coverage_figures(pattern.variant(0), cell, width)["coverage_ratio"]


@pytest.mark.parametrize("cell", [LEANING_ROOM, CONVERGING_CORRIDOR], ids=["leaning_room", "corridor"])
def test_outer_lines_follow_nearly_parallel_walls(cell):
    width = 0.5
    followed = _cover(cell, width)
    straight = _cover(cell, width, follow_side_deg=0.0)
    assert followed >= 0.995
    assert followed > straight + 0.005  # the wedge along the leaning wall is what it buys


def test_outer_line_is_parallel_to_the_followed_side_at_half_a_swath():
    width = 0.5
    pattern = Boustrophedon(SPURS).pattern(LEANING_ROOM, width, width, 0, LEANING_ROOM)
    wall = np.array([(0.0, 0.0), (0.04, 9.15)])
    wall_dir = (wall[1] - wall[0]) / np.linalg.norm(wall[1] - wall[0])
    outer = min(pattern.lines, key=lambda ln: ln[:, 0].mean())
    d = (outer[1] - outer[0]) / np.linalg.norm(outer[1] - outer[0])
    assert abs(abs(float(np.dot(d, wall_dir))) - 1.0) < 1e-9
    # each end half a swath from the wall's supporting line
    normal = np.array([-wall_dir[1], wall_dir[0]])
    assert np.allclose(np.abs((outer - wall[0]) @ normal), width / 2, atol=1e-6)


def test_rectangle_keeps_straight_lines():
    pattern = Boustrophedon(SPURS).pattern(box(0, 0, 20, 10), 1.0, 1.0, 0, box(0, 0, 20, 10))
    assert len(pattern.lines) == 10
    assert all(abs(ln[0, 1] - ln[1, 1]) < 1e-9 for ln in pattern.lines)


def test_no_side_is_followed_on_a_curve_or_a_steep_side():
    ellipse = Polygon([(10 * math.cos(t), 6 * math.sin(t)) for t in np.linspace(0, 2 * math.pi, 41)[:-1]])
    ring = ring_ccw(ellipse)
    assert outer_side_line(ring, True, 0.5, math.radians(15)) is None  # facets are short
    triangle = ring_ccw(Polygon([(0, 0), (10, 0), (5, 8)]))
    assert outer_side_line(triangle, True, 0.5, math.radians(15)) is None  # 58 degrees


def test_cost_is_the_plain_msa_pattern_length():
    """Eq. 4's cost does not depend on the coverage refinements of the drawn pattern."""
    plain = Boustrophedon.tuned(walls="spurs", follow_side_deg=0.0)
    assert Boustrophedon(SPURS).cost(LEANING_ROOM, 0.5, 0.5) == pytest.approx(plain.cost(LEANING_ROOM, 0.5, 0.5))


def test_a_line_grazing_a_hole_corner_is_kept_whole_where_the_robot_fits():
    """The inset area splits the top line at the hole; its swath only grazes the hole there."""
    area = Polygon(box(0, 0, 10, 4).exterior.coords, [box(4, 2.2, 5, 3.5).exterior.coords])
    cell = box(0, 0, 10, 2.2)
    pattern = Boustrophedon(SPURS).pattern(cell, 0.5, 0.5, 0, area, clearance=0.17)
    top = max(pattern.lines, key=lambda ln: ln[0, 1])
    assert top[0, 1] > 2.2 - 0.5  # within half a swath of the hole's edge
    assert abs(top[1, 0] - top[0, 0]) == pytest.approx(9.5, abs=1e-5)  # not just the longer piece
    # where the robot itself does not fit past the hole, the longest piece is all that is left
    tight = Boustrophedon(SPURS).pattern(cell, 0.5, 0.5, 0, area, clearance=0.5)
    assert all(abs(ln[1, 0] - ln[0, 0]) < 9.0 for ln in tight.lines if ln[0, 1] > 1.75)


#: paper area 2: its long right wall meets the sweeps at 8 degrees, with a 1.4 m drop across them
PAPER_AREA_2 = Polygon([(7.66, 14.2), (0.0, 10.37), (1.46, 0.0), (9.63, 2.73), (10.49, 4.54)])


def test_inner_lines_end_at_the_swath_edge_of_a_followed_side():
    width = 0.5
    pattern = Boustrophedon(SPURS).pattern(PAPER_AREA_2, width, width, 0, PAPER_AREA_2)
    wall = LineString([(7.66, 14.2), (10.49, 4.54)])
    outer = min(pattern.lines, key=lambda ln: wall.distance(LineString(ln)) + LineString(ln).hausdorff_distance(wall))
    assert LineString(outer).hausdorff_distance(wall) < 0.5 * width + 0.8  # runs along the wall
    chord = LineString(outer)
    run_on = Boustrophedon.overlap_edges * width  # line ends run on this far past cell edges
    for ln in pattern.lines:
        if ln is not outer:
            assert chord.distance(LineString(ln)) >= width / 2 - run_on - 1e-6  # not inside its swath
    assert _cover(PAPER_AREA_2, width) >= 0.995
    assert _cover(PAPER_AREA_2, width) > _cover(PAPER_AREA_2, width, follow_side_deg=0.0)


def test_the_line_along_a_wall_runs_on_into_the_corner_a_diagonal_cut_off():
    """Ear clipping cuts the demo room's corner (12, 0) by the diagonal (3, 1)-(12, 0): the sweep
    along the bottom wall runs on through it to half a swath from the right wall."""
    area = Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)], [[(2, 1), (3, 1), (3, 2), (2, 2)]])
    cell = Polygon([(3, 1), (2, 1), (0, 0), (12, 0)])
    width = 0.5
    bottom = min(Boustrophedon(SPURS).pattern(cell, width, width, 0, area).lines, key=lambda ln: ln[:, 1].max())
    assert bottom[:, 0].max() == pytest.approx(12 - width / 2, abs=1e-5)
    plain = Boustrophedon.tuned(walls="spurs", corner_run_on=0.0).pattern(cell, width, width, 0, area)
    assert min(plain.lines, key=lambda ln: ln[:, 1].max())[:, 0].max() < 11.0
    # a line in the open (not along a wall) stops at the shared edge as before
    upper = max(Boustrophedon(SPURS).pattern(cell, width, width, 0, area).lines, key=lambda ln: ln[:, 1].min())
    assert upper[:, 0].max() < 12 - 9 * upper[:, 1].min() + width


def test_a_corner_no_line_reaches_gets_a_spur_to_half_a_swath_from_both_walls():
    """The demo room's upper triangle (6, 8), (6, 5), (12, 8) sweeps along its diagonal, which
    meets the top wall at 26.6 degrees: the room corner (12, 8) is reached by a corner spur."""
    area = Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)], [[(2, 1), (3, 1), (3, 2), (2, 2)]])
    cell = Polygon([(6, 8), (6, 5), (12, 8)])
    width = 0.5
    pattern = Boustrophedon(SPURS).pattern(cell, width, width, 0, area)
    corner = np.array([12 - width / 2, 8 - width / 2])
    tips = pattern.spurs[np.isfinite(pattern.spurs[..., 0])]
    assert np.hypot(*(tips - corner).T).min() < 1e-6
    for k in range(4):  # every start/end variant visits it
        assert np.hypot(*(pattern.variant(k) - corner).T).min() < 1e-6


def test_an_outer_line_runs_on_over_a_tail_thinner_than_its_swath():
    """A sliver tapering to a point: past where the outer line leaves it, the sliver lies within
    the line's swath, so the line runs on to its tip; a line whose swath misses part of the rest
    stays put."""
    ring = np.array([(0.0, 0.0), (30.0, 0.0), (0.0, 2.0)])
    low = run_into_tails(ring, np.array([[0.0, 0.5], [22.5, 0.5]]), width=1.0)
    assert low[1, 0] == pytest.approx(30.0) and low[0, 0] == 0.0
    high = np.array([[0.0, 1.5], [7.5, 1.5]])
    assert np.array_equal(run_into_tails(ring, high, width=1.0), high)


def test_a_sliver_between_two_cells_is_covered_when_shared_sides_are_followed():
    """Two cells meeting along a side that drops 0.4 m (less than a swath) across their 40 m
    sweeps: no line meets it, so following it closes the wedge each straight outer line leaves."""
    t = 0.4 / 40
    area = box(0, 0, 40, 6.5)
    lower = Polygon([(0, 0), (40, 0), (40, 3 - 20 * t), (0, 3 + 20 * t)])
    upper = Polygon([(0, 3 + 20 * t), (40, 3 - 20 * t), (40, 6.5), (0, 6.5)])
    width = 0.5

    def cover(**params) -> float:
        b = Boustrophedon.tuned(walls="spurs", angle_deg=0.0, **params)
        path = np.vstack([b.pattern(c, width, width, i, area).variant(0) for i, c in enumerate((lower, upper))])
        return coverage_figures(path, area, width)["coverage_ratio"]

    assert cover() >= 0.995
    # against evenly spread straight lines (packed ones put their leftover gap elsewhere)
    assert cover() > cover(follow_shared_sides=False, pack_lines=False) + 0.002


def test_a_shared_side_the_sweeps_meet_is_not_followed():
    """A shared side dropping 3.5 m across the sweeps meets their ends: following it would only
    add turns along it."""
    t = math.tan(math.radians(5))
    area = box(0, 0, 40, 6.5)
    lower = Polygon([(0, 0), (40, 0), (40, 3 - 20 * t), (0, 3 + 20 * t)])
    pattern = Boustrophedon(BoustrophedonParams(walls="spurs", angle_deg=0.0)).pattern(lower, 0.5, 0.5, 0, area)
    assert all(abs(ln[0, 1] - ln[1, 1]) < 1e-9 for ln in pattern.lines)
