"""Outer lines along a side bent by a hair where a shared edge meets a wall (merge_flat_runs)."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon

from covplan.metrics import coverage_figures
from covplan_plugins.pattern import lines
from covplan_plugins.pattern.boustrophedon import (
    Boustrophedon,
    BoustrophedonParams,
    merge_flat_runs,
)

#: a field whose left cell is swept along its shared edge (x 30 -> 29.6 over 40 m, parallel to its
#: left wall: the MSA direction), which a wall continues 0.9 degrees off it (29.6 -> 29.45 over 9 m):
#: the straight outer line half a swath from the shared edge comes within half a swath of that wall
#: and is cut back there, leaving a strip along it unswept
AREA = Polygon([(0.4, 0), (50, 0), (50, 40), (29.6, 40), (29.45, 49), (-0.09, 49)])
LEFT = Polygon([(0.4, 0), (30, 0), (29.6, 40), (29.45, 49), (-0.09, 49)])
RIGHT = Polygon([(30, 0), (50, 0), (50, 40), (29.6, 40)])


def _cover() -> float:
    pattern = Boustrophedon(BoustrophedonParams(walls="spurs"))
    path = np.vstack([pattern.pattern(c, 1.0, 1.0, i, AREA).variant(0) for i, c in enumerate((LEFT, RIGHT))])
    return coverage_figures(path, AREA, 1.0)["coverage_ratio"]


def test_a_side_bent_by_a_hair_is_followed_as_one_edge(monkeypatch):
    merged = _cover()
    monkeypatch.setattr(lines, "FLAT_TURN_DEG", 0.0)  # no merging: the straight outer line
    straight = _cover()
    assert merged >= 0.995
    assert merged > straight + 0.001


def test_merge_flat_runs_keeps_corners_and_marks_walls():
    ring = np.array([(0, 0), (10, 0), (10.02, 5), (10.02, 10), (0, 10)], dtype=float)  # CCW, convex
    walls = np.array([True, False, True, True, True])
    flat, flat_walls = merge_flat_runs(ring, walls, width=1.0)
    assert flat.tolist() == [[0, 0], [10, 0], [10.02, 10], [0, 10]]
    assert flat_walls.tolist() == [True, True, True, True]  # the merged side has a wall in it
    assert Polygon(ring).covers(Polygon(flat))
    bulging = ring.copy()
    bulging[2] = (10.05, 5)  # 0.04 outside the chord: merged for a 1 m swath, not for a 0.3 m one
    assert len(merge_flat_runs(bulging, walls, width=1.0)[0]) == 4
    assert len(merge_flat_runs(bulging, walls, width=0.3)[0]) == 5
    turned = ring.copy()
    turned[2] = (10.3, 5)  # a 6.6 degree turn is a corner
    assert len(merge_flat_runs(turned, walls, width=10.0)[0]) == 5
