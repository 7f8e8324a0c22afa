"""A robot wedged against an obstacle, and sweep shifts toward one the SLAM map shows: the
guard's wedge point in the follower's frame, the re-planner's escape budget, and the delta-A
correction refusing a shift the blocked-path check would undo at once."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from covplan.online.guard import Guard
from covplan.online.replanner import Replanner, SweepCorrector
from covplan.online.settings import CorrectionSettings, GuardSettings
from covplan.types import Pose2D


class _Poses:
    def __init__(self, pose: Pose2D) -> None:
        self.pose = pose

    def follow(self) -> Pose2D:
        return self.pose


def _guard(pose: Pose2D) -> Guard:
    return Guard(GuardSettings(), dt=0.05, radius=0.17, controller=None, robot=None, clock=None,
                 poses=_Poses(pose), slam_map=None, all_walls=np.zeros((0, 4)), route=None,
                 detour=lambda k: False, notes=[])


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(x=st.floats(-5, 5), y=st.floats(-5, 5), theta=st.floats(-math.pi, math.pi),
       dx=st.floats(-0.3, 0.3), dth=st.floats(-1.0, 1.0))
def test_the_wedge_point_is_the_nearest_scan_point_in_the_followers_frame(x, y, theta, dx, dth):
    # an obstacle point 0.25 m ahead-left of the robot when scanned; the robot has moved since
    obstacle_robot = np.array([[0.25, 0.1], [2.0, -1.0], [-1.5, 0.5]])
    g = _guard(Pose2D(0.0, 0.0, 0.0))
    g._scan, g._since_scan = obstacle_robot, Pose2D(dx, 0.0, dth)
    # where the robot is now (after the odometry since the scan), in the follower's frame
    now = Pose2D(x, y, theta)
    g.poses = _Poses(now)
    # the obstacle in the frame of the robot now, then in the world
    c, s = math.cos(dth), math.sin(dth)
    local = (obstacle_robot[0] - np.array([dx, 0.0])) @ np.array([[c, -s], [s, c]])
    cw, sw = math.cos(theta), math.sin(theta)
    expected = np.array([x + cw * local[0] - sw * local[1], y + sw * local[0] + cw * local[1]])
    np.testing.assert_allclose(g.wedge_point(), expected, atol=1e-9)


def test_no_scan_no_wedge_point():
    assert _guard(Pose2D(0.0, 0.0, 0.0)).wedge_point() is None


def _replanner(outcome: str) -> Replanner:
    rp = Replanner.__new__(Replanner)  # only what escape() reads
    rp.keep_out, rp.notes, rp.on_fill_route = [], [], False
    rp.clock = SimpleNamespace(elapsed=lambda: 12.0)
    calls = []

    def replan(cause, force=False, **_):
        calls.append((cause, force))
        rp.last_outcome = outcome

    rp.replan, rp.calls = replan, calls
    return rp


def test_an_escape_keeps_the_obstacle_out_and_replans_until_its_budget_is_spent():
    settings = GuardSettings(escapes=2, keep_out=0.1)
    rp = _replanner("planned")
    assert rp.escape(np.array([1.0, 2.0]), settings)
    assert rp.escape(np.array([3.0, 2.0]), settings)
    assert not rp.escape(np.array([5.0, 2.0]), settings)  # the budget is spent: the run ends stuck
    assert len(rp.calls) == 2 and all(force for _, force in rp.calls)
    assert "wedged against an obstacle at (1.00, 2.00)" in rp.calls[0][0]
    assert len(rp.keep_out) == 2
    assert rp.keep_out[0].contains(shapely.Point(1.0, 2.05)) and not rp.keep_out[0].contains(shapely.Point(1.0, 2.15))
    assert not rp.escape(None, GuardSettings())


@pytest.mark.parametrize(("outcome", "escaped"), [("planned", True), ("nothing left", True), ("failed", False),
                                                  ("refused", False)])
def test_an_escape_is_a_new_route_or_nothing_left_and_a_failed_replan_is_none(outcome, escaped):
    """A robot wedged where the re-plan leaves nothing to cover (a fill route into a recess) ends
    as a driven route does, short by what is left, not "stuck"; one whose re-plan fails is stuck."""
    assert _replanner(outcome).escape(np.array([1.0, 2.0]), GuardSettings()) is escaped


class _SlamMap:
    """Unmapped occupied cells round ``centre`` (a box ``half`` m each side)."""

    def __init__(self, centre, half) -> None:
        self.box = shapely.box(centre[0] - half, centre[1] - half, centre[0] + half, centre[1] + half)

    def clearance(self, points):
        return shapely.distance(self.box, shapely.points(points))


@pytest.mark.parametrize(("slam_map", "shift_blocked"), [(None, False), ("box", True)])
def test_a_sweep_shift_toward_an_obstacle_the_slam_map_shows_is_refused(slam_map, shift_blocked):
    room = shapely.box(0, 0, 4, 3)
    sm = _SlamMap((2.0, 1.8), 0.2) if slam_map == "box" else None
    corr = SweepCorrector(SimpleNamespace(), CorrectionSettings(), plan=SimpleNamespace(area=room), radius=0.17,
                          clock=None, poses=None, route=None, coverage=None, slam_map=sm)
    here = (np.array([0.5, 1.2]), np.array([3.5, 1.2]))  # 0.4 m below the box
    shifted = (here[0] + [0, 0.1], here[1] + [0, 0.1])  # 0.3 m: beyond the radius and clearance (0.23 m)
    closer = (here[0] + [0, 0.25], here[1] + [0, 0.25])  # 0.15 m: within them
    assert not corr.blocked(*here)
    assert not corr.blocked(*shifted)
    assert corr.blocked(*closer) is shift_blocked
