"""Re-plans give up what two routes in a row were to sweep and did not (a recess narrower than
the robot's clearance, a leg the guard refuses), instead of re-planning it until a budget ends."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon, box

from covplan.online.replanner import aimed_at, missed_again
from covplan.types import Segment

W = 0.5


def test_a_piece_missed_by_two_routes_is_given_up_and_one_missed_once_is_not():
    aimed = box(0, 0, 4, 1)
    covered = box(0, 0, 2, 1)  # the route swept half of what it was to
    again, missed = missed_again(aimed, covered, Polygon(), W)
    assert again.is_empty  # the first miss gives up nothing
    assert abs(missed.area - 2.0) < 0.02  # (the opening rounds its corners)
    again, missed = missed_again(aimed, covered, missed, W)
    assert abs(again.area - 2.0) < 0.02  # missed by the next route too
    # what the second route did sweep is not given up
    again, _ = missed_again(aimed, box(0, 0, 3, 1), box(2, 0, 4, 1), W)
    assert abs(again.area - 1.0) < 0.02


def test_slivers_along_covered_edges_are_no_miss():
    aimed = box(0, 0, 4, 1)
    covered = box(0, 0.1, 4, 1)  # a 10 cm strip left: thinner than a quarter swath
    again, missed = missed_again(aimed, covered, box(0, 0, 4, 1), W)
    assert missed.is_empty and again.is_empty


def test_what_a_route_is_aimed_at_is_its_swath_over_what_is_left():
    left = Polygon(box(0, 0, 6, 3).exterior, [box(2, 1, 3, 2).exterior.coords])
    segs = [Segment("sweep", np.array([[0.25, 0.25], [5.75, 0.25]]), 0),
            Segment("transit", np.array([[5.75, 0.25], [5.75, 2.75]]), 0)]
    aimed = aimed_at(segs, left, W)
    # the sweep's band and the transit's, within what is left
    assert aimed.buffer(1e-6).covers(box(0.25, 0.0, 5.75, 0.5)) and aimed.buffer(1e-6).covers(box(5.5, 0.5, 6.0, 2.75))
    assert aimed.within(left.buffer(1e-9))
    assert aimed.area < 5.5 * 0.5 + 2.75 * 0.5 + 0.2
    assert aimed_at([], left, W).is_empty
