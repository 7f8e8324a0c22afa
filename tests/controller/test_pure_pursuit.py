"""Pure pursuit: cross-track error on the demo path, monotone progress, in-place reversals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from covplan.types import Pose2D
from covplan_plugins.controller.pure_pursuit import PurePursuit, PurePursuitParams
from covplan_plugins.robots.simulated import SimulatedParams, SimulatedRobot

PERFECT = {"alpha1": 0.0, "alpha2": 0.0, "alpha3": 0.0, "alpha4": 0.0, "lidar": False}


def follow(path: np.ndarray, start: Pose2D | None = None, max_t: float = 3000.0, **params):
    """Follow ``path`` with perfect odometry (no world); returns (controller, poses, commands)."""
    if start is None:
        d = path[1] - path[0]
        start = Pose2D(float(path[0, 0]), float(path[0, 1]), math.atan2(d[1], d[0]))
    robot = SimulatedRobot(SimulatedParams(**PERFECT))
    robot.configure(None, start, 0)
    c = PurePursuit(PurePursuitParams(**params))
    c.reset(path)
    pose, poses, cmds, cte = start, [], [], []
    with robot:
        while not c.done and robot.now() < max_t:
            v, w = c.command(pose)
            cmds.append((v, w))
            cte.append(c.cross_track_error)
            robot.drive(v, w)
            robot.wait(0.05)
            pose = pose.compose(robot.read_odometry().delta)
            poses.append((pose.x, pose.y, pose.theta))
    return c, np.array(poses), np.array(cmds), np.array(cte)


def demo_path() -> np.ndarray:
    """The demo mission's area planned with core-repo plugins (whole cell, boustrophedon: its pass
    round the walls and the obstacle, linked round the obstacle)."""
    from shapely.geometry import Polygon

    from covplan.planner import plan_area
    from covplan_plugins.decomposition.whole import Whole
    from covplan_plugins.pattern.boustrophedon import Boustrophedon
    from covplan_plugins.stitching.in_order import InOrder
    from covplan_plugins.transit.visibility import Visibility

    area = Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)], [[(2, 1), (3, 1), (3, 2), (2, 2)]])
    plan = plan_area(area, np.array([0.0, 0.0]), decomposer=Whole(), pattern=Boustrophedon(),
                     stitcher=InOrder(), transit=Visibility(), spacing=0.5, width=0.5, check=False)
    return plan.path


def zigzag(n: int = 6, length: float = 4.0, spacing: float = 0.5) -> np.ndarray:
    pts = []
    for i in range(n):
        a, b = (0.0, length) if i % 2 == 0 else (length, 0.0)
        pts += [(a, i * spacing), (b, i * spacing)]
    return np.array(pts)


def test_demo_path_cross_track_rms_below_5cm():
    path = demo_path()
    assert len(path) > 40
    c, poses, _, cte = follow(path)
    assert c.done
    rms = math.sqrt(np.mean(cte**2))
    assert rms < 0.05
    assert np.hypot(*(poses[-1, :2] - path[-1])) < 0.05
    assert c.progress == pytest.approx(c.length)


def test_zigzag_is_followed_closely_and_ends_at_the_end():
    path = zigzag()
    c, poses, cmds, cte = follow(path)
    assert c.done and math.sqrt(np.mean(cte**2)) < 0.02
    assert np.hypot(*(poses[-1, :2] - path[-1])) < 0.03
    assert np.abs(cmds[:, 0]).max() <= 0.3 + 1e-9 and np.abs(cmds[:, 1]).max() <= 1.5 + 1e-9


def test_reversals_turn_in_place():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [0.5, 0.0]])  # a 180 deg reversal
    c, poses, cmds, cte = follow(path)
    assert c.done
    turning = (cmds[:, 0] == 0) & (np.abs(cmds[:, 1]) > 0)
    assert turning.sum() > 10  # it stopped and rotated at x = 2
    assert poses[:, 0].max() == pytest.approx(2.0, abs=0.03)
    assert np.abs(poses[:, 1]).max() < 0.02  # no loop out to the side
    assert poses[-1, 0] == pytest.approx(0.5, abs=0.03)


def test_in_place_turns_brake_late_and_do_not_overshoot():
    """The braking profile turns at full rate until it must decelerate: the zigzag's turns take
    less time than under the proportional law (whose tail decays exponentially), and the rate
    never reverses within a turn (no overshoot past the heading)."""
    path = zigzag(n=6, length=2.0)

    def turning_time(**params) -> tuple[float, int]:
        c, poses, cmds, _ = follow(path, **params)
        assert c.done and poses[-1, 0] == pytest.approx(path[-1, 0], abs=0.03)
        in_place = (cmds[:, 0] == 0) & (np.abs(cmds[:, 1]) > 0)
        # a turn is a run of in-place commands; within one, the rate keeps its sign
        runs = np.split(np.arange(len(cmds)), np.flatnonzero(np.diff(in_place.astype(int))) + 1)
        reversals = sum(int((np.diff(np.sign(cmds[r, 1])) != 0).any()) for r in runs if in_place[r[0]])
        return 0.05 * in_place.sum(), reversals

    braking, braking_reversals = turning_time()
    proportional, _ = turning_time(turn_decel=0.0)
    assert braking_reversals == 0
    assert braking < 0.85 * proportional


def test_progress_is_monotone_and_never_jumps_to_a_nearby_parallel_sweep():
    # two 3 m sweeps 0.3 m apart; the robot starts 0.2 m off line 1, i.e. closer to line 2
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.3], [0.0, 0.3]])
    c = PurePursuit()
    c.reset(path)
    c.command(Pose2D(0.5, 0.2, 0.0))
    assert c.progress < 3.0  # projected on line 1, not on line 2 (arc length 3.3 .. 6.3)
    c2, poses, _, _ = follow(path, start=Pose2D(0.5, 0.2, 0.0))
    assert c2.done
    # it drove line 1 to its end before going up
    assert poses[:, 0].max() == pytest.approx(3.0, abs=0.03)
    first_up = int(np.argmax(poses[:, 1] > 0.25))
    assert poses[first_up, 0] > 2.9
    # progress only grows
    c3 = PurePursuit()
    c3.reset(path)
    prog = []
    for x in np.linspace(0, 2.5, 20):
        c3.command(Pose2D(float(x), 0.0, 0.0))
        prog.append(c3.progress)
    c3.command(Pose2D(0.2, 0.0, 0.0))  # a pose estimate jumping back does not undo progress
    assert np.all(np.diff(prog) >= 0) and c3.progress == prog[-1]


def test_degenerate_paths():
    c = PurePursuit()
    c.reset(np.array([[1.0, 1.0]]))
    assert c.done and c.command(Pose2D(0, 0, 0)) == (0.0, 0.0)
    c.reset(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]))  # duplicate points are dropped
    assert not c.done and c.length == pytest.approx(1.0)


def test_leg_remaining_is_the_arc_length_to_the_next_stop_point():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.5, 1.0]])  # two 90 deg corners: 3 legs
    c = PurePursuit()
    c.reset(path)
    assert c.leg_remaining == pytest.approx(2.0)
    c.command(Pose2D(0.0, 0.0, 0.0))
    c.command(Pose2D(0.8, 0.01, 0.0))
    assert c.leg_remaining == pytest.approx(1.2, abs=1e-6)
    c.skip_leg()  # on to the 1 m leg up
    assert c.leg_remaining == pytest.approx(1.0)
    c.skip_leg()
    c.skip_leg()
    assert c.done and c.leg_remaining == 0.0
