"""The online loop's parts on their own: the guard, the bump recovery, the wall reference, the
route and the settings, each built from its inputs without a run."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from shapely.geometry import Polygon

from covplan.area_update import map_edges
from covplan.online.context import Poses
from covplan.online.guard import BumpRecovery, Guard
from covplan.online.route import Route
from covplan.online.settings import (
    GuardSettings,
    LoopSettings,
    RecoverySettings,
    RouteSettings,
    WallSettings,
)
from covplan.online.wall_reference import WallReference
from covplan.types import Health, Pose2D, Segment

ROOM = Polygon([[0, 0], [4, 0], [4, 2], [0, 2]])
RADIUS = 0.17


class _Slam:
    """A SLAM stand-in: ``pose`` is whatever the test sets."""

    def __init__(self, pose: Pose2D) -> None:
        self.pose = pose


class _Controller:
    """A controller stand-in with the members the parts read."""

    def __init__(self) -> None:
        self.progress: float | None = 0.0
        self.leg_remaining: float | None = None
        self.leg_points = np.array([[0.5, 1.0], [3.5, 1.0]])
        self.skips = 0
        self.done = False
        self.resets: list[np.ndarray] = []

    def skip_leg(self) -> bool:
        self.skips += 1
        return True

    def reset(self, path: np.ndarray) -> None:
        self.resets.append(path)


class _Robot:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def true_pose(self) -> Pose2D | None:
        return None


def _clock(robot: _Robot):
    from covplan.online.context import Clock

    return Clock(robot, 0.0)


def _poses(pose: Pose2D, walls: np.ndarray | None = None) -> tuple[Poses, _Slam, WallReference]:
    slam = _Slam(pose)
    wall = WallReference(np.zeros((0, 4)) if walls is None else walls, WallSettings())
    return Poses(slam, wall), slam, wall


def _route(controller, robot, poses, known=None) -> Route:
    known = known or SimpleNamespace(all_walls=np.zeros((0, 4)), wall_tree=None)
    return Route(controller, robot, _clock(robot), poses, known, RADIUS, RouteSettings())


def _guard(pose: Pose2D, detour=lambda k: False) -> tuple[Guard, _Controller, Route]:
    robot, controller = _Robot(), _Controller()
    poses, _, _ = _poses(pose)
    route = _route(controller, robot, poses)
    slam_map = SimpleNamespace(clearance=lambda points: None)  # an empty SLAM map
    guard = Guard(GuardSettings(), dt=0.05, radius=RADIUS, controller=controller, robot=robot,
                  clock=_clock(robot), poses=poses, slam_map=slam_map, all_walls=map_edges(ROOM),
                  route=route, detour=detour, notes=[])
    return guard, controller, route


# ----- the guard ---------------------------------------------------------------------------


def test_guard_refuses_a_step_into_a_wall_and_allows_one_away_or_along_it():
    toward, _, _ = _guard(Pose2D(0.2, 1.0, math.pi))  # 3 cm beyond the radius, facing the wall
    assert toward.blocks(0.2)
    away, _, _ = _guard(Pose2D(0.2, 1.0, 0.0))
    assert not away.blocks(0.2)
    along, _, _ = _guard(Pose2D(1.0, 0.18, 0.0))  # 1 cm off the wall, driving parallel to it
    assert not along.blocks(0.2)


def test_guard_steps_no_further_than_the_stop_point_the_controller_heads_for():
    guard, controller, _ = _guard(Pose2D(0.25, 1.0, math.pi))  # 8 cm beyond the radius
    assert guard.blocks(2.0)  # a long step would cross the radius
    controller.leg_remaining = 0.02  # the sweep ends 2 cm ahead
    assert not guard.blocks(2.0)


def test_guard_refusals_held_past_the_patience_skip_a_sweep_leg():
    guard, controller, route = _guard(Pose2D(0.2, 1.0, math.pi))
    route.set([Segment("sweep", np.array([[3.5, 1.0], [0.2, 1.0]]))], reset=False)
    controller.progress = 1.0
    assert guard.blocks(0.2)
    guard.refused(now=10.0)
    guard.refused(now=10.0 + GuardSettings().patience / 2)
    assert controller.skips == 0 and not guard.log  # still patient
    guard.refused(now=10.0 + GuardSettings().patience)
    assert controller.skips == 1 and len(route.skips) == 1
    assert guard.log[-1]["action"] == "skip leg" and guard.log[-1]["why"] == "mapped wall"


def test_guard_refusals_on_a_transit_detour_first():
    detours: list[int] = []

    def detour(k: int) -> bool:
        detours.append(k)
        return True

    guard, controller, route = _guard(Pose2D(0.2, 1.0, math.pi), detour=detour)
    route.set([Segment("transit", np.array([[3.5, 1.0], [0.2, 1.0]]))], reset=False)
    assert guard.blocks(0.2)
    guard.refused(now=0.0)
    guard.refused(now=5.0)
    assert detours == [0] and controller.skips == 0 and guard.log[-1]["action"] == "detour"


def _stop_at(guard: Guard, t: float) -> None:
    """One guard stop: a refusal, then one held past the patience."""
    guard.refused(now=t)
    guard.refused(now=t + GuardSettings().patience)


def test_a_robot_the_guard_keeps_stopping_at_one_spot_backs_off_then_is_stuck():
    guard, controller, route = _guard(Pose2D(0.2, 1.0, math.pi))
    route.set([Segment("sweep", np.array([[3.5, 1.0], [0.2, 1.0]]))], reset=False)
    s = GuardSettings()
    for k in range(s.back_off_after - 1):
        _stop_at(guard, 10.0 * k)
        assert guard.back_off is None
    _stop_at(guard, 100.0)
    assert guard.back_off is not None and guard.log[-1].get("back_off")
    guard.back_off = None
    for k in range(s.max_stops_at_spot - s.back_off_after - 1):
        _stop_at(guard, 200.0 + 10.0 * k)
        assert not guard.stuck
    _stop_at(guard, 1000.0)
    assert guard.stuck and guard.stops_at_spot == s.max_stops_at_spot


def test_guard_stops_no_longer_add_up_once_the_robot_left_the_spot():
    guard, controller, route = _guard(Pose2D(0.2, 1.0, math.pi))
    route.set([Segment("sweep", np.array([[3.5, 1.0], [0.2, 1.0]]))], reset=False)
    for k in range(GuardSettings().back_off_after - 1):
        _stop_at(guard, 10.0 * k)
    assert guard.stops_at_spot == GuardSettings().back_off_after - 1
    # the robot drives off (an allowed step far from the spot): the count starts again
    guard.poses = _poses(Pose2D(2.0, 1.0, 0.0))[0]
    guard.clear()
    assert guard.stops_at_spot == 0


def test_a_back_off_asked_by_the_guard_reverses_then_turns_without_counting_a_bump():
    robot, controller = _Robot(), _Controller()
    poses, _, _ = _poses(Pose2D(1.0, 1.0, 0.0))
    rec = BumpRecovery(RecoverySettings(), controller=controller, robot=robot, clock=_clock(robot),
                       poses=poses, route=_route(controller, robot, poses), notes=[])
    rec.back_off(-1.0)
    v, w = rec.command(0.0)
    assert v < 0 and w == 0
    v, w = rec.command(RecoverySettings().time + 0.01)
    assert v == 0 and w < 0
    assert rec.bumps == 0 and not rec.log


def test_guard_reads_the_latest_scan_moved_by_the_odometry_since():
    from covplan.types import Odometry, Scan

    guard, _, _ = _guard(Pose2D(2.0, 1.0, 0.0))  # in the open: no wall near
    scan = Scan(0.0, np.array([0.0]), np.array([0.25]), 5.0)  # a point 25 cm ahead
    guard.see(scan, None)
    assert not guard.blocks(0.2)  # 5 cm forward leaves it 3 cm beyond the radius
    guard.see(None, Odometry(0.1, Pose2D(0.05, 0.0, 0.0)))  # 5 cm driven since the scan
    assert guard.blocks(0.2)


# ----- the bump recovery -------------------------------------------------------------------


def _recovery(settings: RecoverySettings | None = None) -> tuple[BumpRecovery, _Controller, _Robot, Route]:
    robot, controller = _Robot(), _Controller()
    poses, _, _ = _poses(Pose2D(1.0, 1.0, 0.0))
    route = _route(controller, robot, poses)
    rec = BumpRecovery(settings or RecoverySettings(), controller=controller, robot=robot, clock=_clock(robot),
                       poses=poses, route=route, notes=[])
    return rec, controller, robot, route


def test_a_bump_backs_off_then_turns_away_from_the_bumped_side():
    s = RecoverySettings()
    rec, _, robot, _ = _recovery()
    assert rec.command(0.0) is None
    rec.on_health(Health(bumper_left=True))
    assert rec.bumps == 1 and rec.log[0]["left"] and not rec.log[0]["right"]
    assert rec.command(0.1) == (-s.speed, 0.0)
    v, w = rec.command(s.time + 0.01)
    assert v == 0.0 and w == -s.omega  # bumped on the left: turn right
    assert rec.command(s.time + s.turn / s.omega + 0.01) is None
    rec.on_health(Health(bumper_left=True))  # still pressed: the same bump
    assert rec.bumps == 1


def test_bumps_without_progress_skip_the_leg():
    s = RecoverySettings()
    rec, controller, robot, route = _recovery()
    for i in range(s.skip_after_bumps):
        assert controller.skips == 0
        robot.t = float(i)
        rec.on_bump()
    assert controller.skips == 1 and len(route.skips) == 1 and route.skips[0]["reason"].startswith("bumps")
    assert rec.bumps_here == s.skip_after_bumps and not rec.stuck


def test_bumps_that_go_on_after_skips_without_progress_end_stuck_with_the_defaults():
    s = RecoverySettings()
    rec, controller, robot, route = _recovery()
    for i in range(s.max_bumps_without_progress):
        assert not rec.stuck
        robot.t = float(i)
        rec.on_bump()  # the controller stand-in's progress never moves on
    assert rec.stuck
    assert controller.skips == s.max_bumps_without_progress - s.skip_after_bumps + 1


def test_bumps_without_progress_past_the_limit_are_stuck():
    rec, controller, robot, _ = _recovery(RecoverySettings(skip_after_bumps=6, max_bumps_without_progress=4))
    for i in range(3):
        robot.t = float(i)
        rec.on_bump()
    assert not rec.stuck
    rec.on_bump()
    assert rec.stuck and controller.skips == 0


def test_a_bump_after_progress_starts_the_count_again():
    rec, controller, robot, _ = _recovery()
    rec.on_bump()
    rec.on_bump()
    assert rec.bumps_here == 2
    controller.progress = 1.0  # it got on along the path
    rec.on_bump()
    assert rec.bumps_here == 1 and controller.skips == 0


# ----- the wall reference ------------------------------------------------------------------


def _scan(world: Polygon, true_pose: tuple[float, float, float]):
    from covplan_plugins.robots.simulated import SimulatedParams, SimulatedRobot

    robot = SimulatedRobot(SimulatedParams(range_sigma=0.0, dropout=0.0))
    robot.configure(world, Pose2D(*true_pose), 0)
    return robot.scan_at(np.asarray(true_pose, float))


def test_wall_reference_moves_the_follower_onto_where_the_walls_put_it():
    true = (1.0, 0.3, 0.0)  # 30 cm from the lower wall
    poses, _, wall = _poses(Pose2D(1.0, 0.35, 0.0), map_edges(ROOM, 0.6))  # SLAM 5 cm off across it
    scan = _scan(ROOM, true)
    for _ in range(12):
        wall.update(scan, poses)
    f = poses.follow()
    assert f.y == pytest.approx(0.3, abs=0.005) and f.x == pytest.approx(1.0, abs=0.005)
    assert wall.scans == 12 and wall.metrics()["wall_reference_max_m"] == pytest.approx(0.05, abs=0.005)


def test_wall_reference_off_or_without_walls_leaves_the_slam_pose():
    scan = _scan(ROOM, (1.0, 0.3, 0.0))
    for walls, enabled in ((map_edges(ROOM, 0.6), False), (np.zeros((0, 4)), True)):
        poses, _, wall = _poses(Pose2D(1.0, 0.35, 0.0), walls)
        wall.enabled = enabled
        wall.update(scan, poses)
        assert poses.follow() == poses.slam() and wall.scans == 0


def test_wall_reference_fades_with_the_distance_from_where_a_wall_was_seen():
    poses, slam, wall = _poses(Pose2D(1.0, 0.35, 0.0), map_edges(ROOM, 0.6))
    scan = _scan(ROOM, (1.0, 0.3, 0.0))
    for _ in range(12):
        wall.update(scan, poses)
    before = float(np.linalg.norm(wall.fix))
    slam.pose = Pose2D(1.0 + WallSettings().fade_distance, 0.35, 0.0)
    poses.sensed()
    wall.update(None, poses)  # no scan: the shift fades
    assert float(np.linalg.norm(wall.fix)) == pytest.approx(before / math.e, rel=1e-6)


def test_wall_reference_takes_a_slam_jump_across_the_walls_out_of_the_shift():
    from covplan.types import Odometry

    poses, slam, wall = _poses(Pose2D(1.0, 0.35, 0.0), map_edges(ROOM, 0.6))
    scan = _scan(ROOM, (1.0, 0.3, 0.0))
    wall.update(scan, poses)  # the lower wall seen: its normal is measured
    follow = poses.follow()
    before = poses.slam()
    slam.pose = Pose2D(1.0, 0.45, 0.0)  # the SLAM jumps 10 cm across the wall, odometry still
    poses.sensed()
    wall.absorb_jump(before, Odometry(0.1, Pose2D(0.0, 0.0, 0.0)), poses)
    assert poses.follow().y == pytest.approx(follow.y, abs=1e-9)


# ----- the route ---------------------------------------------------------------------------


def test_route_ends_follow_the_path_from_its_origin_and_the_progress_picks_the_segment():
    robot, controller = _Robot(), _Controller()
    poses, _, _ = _poses(Pose2D(0.5, 0.5, 0.0))
    route = _route(controller, robot, poses)
    segs = [Segment("transit", np.array([[0.5, 0.5], [1.0, 0.5]])),
            Segment("sweep", np.array([[1.0, 0.5], [3.0, 0.5]]))]
    route.set(segs, origin=np.array([0.0, 0.5]))
    assert np.allclose(route.ends, [1.0, 3.0])
    assert np.allclose(route.path, [[0.0, 0.5], [0.5, 0.5], [1.0, 0.5], [3.0, 0.5]])
    assert np.array_equal(controller.resets[-1], route.path)
    controller.progress = 0.4
    assert route.current() == 0 and route.kind(0) == "transit"
    controller.progress = 1.5
    assert route.current() == 1 and route.kind(1) == "sweep"
    assert route.kind(5) is None


def test_route_points_near_a_mapped_wall_are_moved_off_it():
    from covplan.online.world import KnownMap

    known = SimpleNamespace(all_walls=map_edges(ROOM))
    known.wall_tree = KnownMap.wall_tree.func(known)
    robot, controller = _Robot(), _Controller()
    poses, _, _ = _poses(Pose2D(0.5, 0.5, 0.0))
    route = _route(controller, robot, poses, known)
    s = RouteSettings()
    route.set([Segment("sweep", np.array([[1.0, 0.15], [3.0, 0.15]]))], reset=False)  # at the radius
    y = route.segments[0].points[:, 1]
    assert np.allclose(y, RADIUS + s.follow_margin, atol=1e-6)
    route.set([Segment("sweep", np.array([[1.0, 1.0], [3.0, 1.0]]))], reset=False)  # in the open
    assert np.array_equal(route.segments[0].points, [[1.0, 1.0], [3.0, 1.0]])


def test_a_route_set_again_with_its_prepared_tail_equals_one_set_whole():
    from covplan.drivable import footprint_space
    from covplan.online.world import KnownMap

    known = SimpleNamespace(all_walls=map_edges(ROOM))
    known.wall_tree = KnownMap.wall_tree.func(known)
    space = footprint_space(ROOM, RADIUS + 0.02)

    def make():
        robot, controller = _Robot(), _Controller()
        poses, _, _ = _poses(Pose2D(0.5, 0.5, 0.0))
        return Route(controller, robot, _clock(robot), poses, known, RADIUS, RouteSettings(), space,
                     lambda a, b: np.array([a, b]))

    ys = [0.15, 0.6, 1.1, 1.6, 1.85]  # the first and the last at the radius: moved off the walls
    segs = []
    for i, y in enumerate(ys):
        xs = (0.3, 3.7) if i % 2 == 0 else (3.7, 0.3)
        segs.append(Segment("sweep", np.array([[xs[0], y], [xs[1], y]]), 0))
        if i + 1 < len(ys):
            segs.append(Segment("turn", np.array([[xs[1], y], [xs[1], ys[i + 1]]]), 0))
    first = make()
    first.set(segs, reset=False)
    shifted = [Segment("sweep", first.segments[0].points + [0.0, 0.05], 0), *first.segments[1:]]
    whole, tail = make(), make()
    whole.set(shifted, reset=False)
    seen: list[int] = []
    off_walls = tail.off_walls
    tail.off_walls = lambda sgs: seen.append(len(sgs)) or off_walls(sgs)
    tail.set(shifted, reset=False, prepared_from=1)
    assert seen == [2]  # only the new segment and the one joining it to the prepared tail
    assert len(whole.segments) == len(tail.segments)
    for a, b in zip(whole.segments, tail.segments, strict=True):
        assert a.kind == b.kind
        np.testing.assert_allclose(a.points, b.points, atol=1e-9)
    np.testing.assert_allclose(whole.ends, tail.ends)


# ----- the settings ------------------------------------------------------------------------


def test_settings_keep_the_loops_defaults_and_reject_unknown_keys():
    s = LoopSettings()
    assert (s.recovery.speed, s.recovery.time, s.recovery.turn, s.recovery.omega) == (0.1, 0.6, 0.35, 1.0)
    assert (s.recovery.skip_after_bumps, s.recovery.max_bumps_without_progress) == (3, 8)
    assert (s.guard.lookahead, s.guard.patience, s.guard.reach, s.guard.scan_approach) == (0.04, 1.5, 1.0, 0.002)
    assert (s.wall.gain, s.wall.reach, s.wall.fade_distance) == (0.5, 2.0, 3.0)
    assert (s.route.follow_margin, s.route.follow_shift, s.route.safety_margin) == (0.03, 0.1, 0.1)
    assert (s.replan.min_gain, s.replan.without_gain, s.correction.clearance) == (0.003, 3, 0.06)
    with pytest.raises(ValueError):
        GuardSettings(look_ahead=0.1)
