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


ROOM = [[0, 0], [4, 0], [4, 3], [0, 3]]
CORNER = box(3.0, 2.0, 4.0, 3.0)


def _loop_with_a_corner_left(registry):
    """A built closed loop in a 4 x 3 m room whose coverage is all of it but a 1 m^2 corner."""
    from covplan.mission import load_mission
    from covplan.online import CoverageLoop
    from covplan.planner import plan_mission

    d = {"name": "corner-left", "seed": 5, "area": {"polygon": ROOM}, "start": [0.4, 0.4],
         "robot": {"plugin": "simulated", "coverage_width": W}, "slam": "odometry"}
    mission = load_mission(d, registry)
    loop = CoverageLoop(mission, plan_mission(mission, registry), None, figures=False, registry=registry)
    loop.build()
    loop.begin()
    loop.coverage.covered_polygon = lambda: Polygon(ROOM).difference(CORNER)
    return loop


def _route_done(loop) -> str | None:
    """The stop reason once the route is driven, after the fill rounds (each passes the pieces
    given up on once; here the coverage stays as it is, so they end with the pieces left)."""
    rp = loop.parts.replanner
    for _ in range(rp.budget.settings.fill_rounds + 2):
        reason = loop.parts.ending.route_done()
        if reason is not None:
            return reason
    return None


def test_a_run_with_only_given_up_pieces_left_ends_short_and_says_so(registry):
    loop = _loop_with_a_corner_left(registry)
    loop.parts.replanner.given_up = CORNER  # which two routes were to sweep and did not
    reason = _route_done(loop)
    assert loop.parts.replanner.fills_adopted >= 1  # the fill rounds passed it first
    assert reason is not None and reason.startswith("finished short: ")
    assert "given up" in reason and "could not sweep" in reason
    assert loop.parts.ending.outcome["target_met"] is False


def test_a_replanned_route_that_sweeps_none_of_what_is_left_is_not_driven(registry, monkeypatch):
    """A re-plan whose route would not sweep any of the pieces left (they lie in recesses the
    clearance keeps it out of) gives them up at once: the run ends short, not after a budget."""
    from covplan.online.replanner import Replanner

    loop = _loop_with_a_corner_left(registry)
    far = [Segment("sweep", np.array([[0.4, 0.4], [2.0, 0.4]]), 0)]  # nowhere near the corner

    def plan_left(self, here, reach, left):  # as the planner would: nothing left, no route
        if left.area < W * W:
            self.last_outcome = "nothing left"
            return [], 0, []
        return far, 1, []

    monkeypatch.setattr(Replanner, "_plan_left", plan_left)
    rp = loop.parts.replanner
    assert rp.replan("test", force=True, driven=True)
    assert rp.last_outcome == "nothing left" and rp.given_up.buffer(1e-6).covers(CORNER.buffer(-0.05))
    assert not len(loop.parts.route.segments) or all(not len(sg.points) for sg in loop.parts.route.segments)
    reason = _route_done(loop)
    assert reason is not None and reason.startswith("finished short: ") and "given up" in reason
