"""The closed loop on small seeded scenarios (issue 7): coverage, re-planning, no collisions.

The robot's odometry is noise-free here so that the loop's own logic is what is tested (with dead
reckoning the estimate equals the truth); the SLAM plugins are scored elsewhere and in
benchmarks/bench_online.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from covplan.mission import load_mission
from covplan.online import run_online
from covplan.planner import plan_mission
from covplan_plugins.pattern.boustrophedon import Boustrophedon

PERFECT = {"alpha1": 0.0, "alpha2": 0.0, "alpha3": 0.0, "alpha4": 0.0, "beams": 180, "range_sigma": 0.0,
           "dropout": 0.0}
ROOM = [[0, 0], [5, 0], [5, 3.5], [0, 3.5]]


def _mission(name, area, world=None, **online):
    robot = {"plugin": "simulated", "coverage_width": 0.5, **PERFECT}
    if world is not None:
        robot["world"] = world
    return {
        "name": name, "seed": 5, "area": area, "start": [0.4, 0.4], "robot": robot,
        "decomposition": "msa_ear_clip", "stitching": "modified_tsp", "transit": "visibility",
        "slam": "odometry", "online": {"max_duration": 900, "area_update_interval": 5.0, **online},
    }


def _run(tmp_path, registry, d):
    mission = load_mission(d, registry)
    plan = plan_mission(mission, registry)
    result = run_online(mission, plan, tmp_path, figures=False, registry=registry)
    return mission, result


def _true_xy(result) -> np.ndarray:
    return result.trajectory[:, 1:3]


def test_scenario1_map_matches_world_no_replan(tmp_path, registry):
    _, result = _run(tmp_path, registry, _mission("s1-small", {"polygon": ROOM}))
    m = result.metrics
    assert m["replans"] == 0, json.loads((tmp_path / "replans.json").read_text())
    assert m["guard_stops"] == 0 and m["skipped_legs"] == 0  # sweep ends facing a wall are no obstacle
    assert m["coverage_ratio_actual"] >= 0.97
    assert m["collisions"] == 0
    assert (tmp_path / "coverage.csv").read_text().startswith("t,covered_ratio,covered_m2\n")
    assert (tmp_path / "map.yaml").exists() and (tmp_path / "map.pgm").exists()


def test_scenario2_unmapped_box_replans_and_never_enters_it(tmp_path, registry):
    box = [[2.0, 1.2], [3.2, 1.2], [3.2, 2.3], [2.0, 2.3]]
    world = {"polygon": ROOM, "holes": [box]}
    _, result = _run(tmp_path, registry, _mission("s2-small", {"polygon": ROOM}, world, epsilon_th=0.5))
    m = result.metrics
    assert m["replans"] >= 1
    causes = [r["cause"] for r in json.loads((tmp_path / "replans.json").read_text())]
    assert any(c.startswith(("area error", "blocked path")) for c in causes), causes
    assert m["collisions"] == 0
    hole = Polygon(box)
    xy = _true_xy(result)
    assert not LineString(xy).intersects(hole.buffer(-0.01)), "the robot centre entered the box"
    assert min(hole.distance(Point(p)) for p in xy[::5]) > 0.1, "the footprint touched the box"
    assert m["coverage_ratio_actual"] >= 0.90  # of the free area the robot can reach


def test_scenario3_closed_door_replans_within_the_reachable_room(tmp_path, registry):
    area = {"polygon": [[0, 0], [3, 0], [3, 1.2], [3.2, 1.2], [3.2, 0], [6.2, 0], [6.2, 3], [3.2, 3],
                        [3.2, 2.2], [3, 2.2], [3, 3], [0, 3]]}
    world = {"polygon": [[0, 0], [3, 0], [3, 3], [0, 3]]}
    _, result = _run(tmp_path, registry, _mission("s3-small", area, world))
    m = result.metrics
    assert m["replans"] >= 1
    assert m["collisions"] == 0
    xy = _true_xy(result)
    assert xy[:, 0].max() < 3.0, "the robot got through a closed door"
    # of the room it can reach; the diagonal ear-clip sweeps of this small room leave its corners
    assert m["coverage_ratio_actual"] >= 0.85
    assert result.stop_reason == "finished"


def test_delta_a_correction_is_logged(tmp_path, registry):
    _run(tmp_path, registry, _mission("s1-corr", {"polygon": ROOM}))
    events = json.loads((tmp_path / "events.json").read_text())
    assert events["sweep_corrections"], "no sweep was evaluated"
    assert {"offset_m", "gain_m2", "applied"} <= set(events["sweep_corrections"][0])


@pytest.mark.parametrize("slam", ["particle_filter", "ekf"])
def test_each_slam_plugin_runs_the_loop(tmp_path, registry, slam):
    d = _mission(f"s1-{slam}", {"polygon": [[0, 0], [3, 0], [3, 2], [0, 2]]}, max_duration=60)
    d["slam"] = slam
    d["robot"].update({"alpha3": 0.01, "alpha2": 0.005})
    _, result = _run(tmp_path, registry, d)
    assert result.metrics["driven_length_m"] > 5
    assert result.metrics["ate_rmse_m"] < 0.3


def _scan_from(world: Polygon, true_pose, seed=0):
    from covplan.types import Pose2D
    from covplan_plugins.robots.simulated import SimulatedParams, SimulatedRobot

    robot = SimulatedRobot(SimulatedParams(range_sigma=0.01, dropout=0.01))
    robot.configure(world, Pose2D(*true_pose), seed)
    return robot.scan_at(np.asarray(true_pose, float))


def test_wall_fixes_measure_the_error_across_a_wall_whatever_the_heading_error():
    from covplan.area_update import map_edges, wall_fixes

    room = Polygon(ROOM)
    scan = _scan_from(room, (0.25, 1.8, 0.0))
    # estimate 4 cm too far from the left wall and 3 deg off in heading
    fixes = wall_fixes(scan.points(), (0.29, 1.8, np.radians(3.0)), map_edges(room, 0.6))
    left = [f for f in fixes if f.normal[0] < -0.99]
    assert len(left) == 1, fixes
    assert left[0].offset == pytest.approx(0.04, abs=0.005)
    assert all(abs(f.normal[1]) < 1e-9 or abs(f.normal[0]) < 1e-9 for f in fixes)
    # an object the map does not have, lying against the wall, is not taken for it
    box = Polygon(ROOM, [[[0.0, 1.2], [0.15, 1.2], [0.15, 2.4], [0.0, 2.4]]])
    cluttered = wall_fixes(_scan_from(box, (0.25, 1.8, 0.0)).points(), (0.25, 1.8, 0.0), map_edges(room, 0.6))
    assert not [f for f in cluttered if f.normal[0] < -0.99 and abs(f.offset) < 0.05]


def _offset_dead_reckoning(name: str, dx: float = 0.0, dy: float = 0.0, dtheta_deg: float = 0.0):
    """Dead reckoning started off the true start pose: its pose and map agree with each other,
    but not with the mission map. An offset (dx, dy) is a SLAM estimate with a bias; a heading
    offset turns the whole frame about the start, so the error grows with the distance from it
    (a SLAM map built a little rotated, as a long corridor leaves it)."""
    from covplan.types import Pose2D
    from covplan_plugins.slam.odometry import OdometrySlam

    class OffsetSlam(OdometrySlam):
        def reset(self, initial_pose, seed):
            p = initial_pose
            super().reset(Pose2D(p.x + dx, p.y + dy, p.theta + np.radians(dtheta_deg)), seed)

    OffsetSlam.name = name
    return OffsetSlam


def _registry_with(registry, slam_cls):
    """A copy of ``registry`` with one more SLAM plugin."""
    from covplan.registry import Registry

    reg = Registry()
    for e in registry.entries():
        reg.add(e.kind, e.cls)
    reg.add("slam", slam_cls)
    return reg


@pytest.mark.parametrize("wall_reference", [False, True])
def test_wall_reference_tracks_an_error_growing_past_its_gate(tmp_path, registry, wall_reference):
    """1.5 deg about the start is 0.3 m across the corridor 12 m on, past the 0.12 m gate of the
    wall fits: the reference follows it only if each scan is gated around the corrected pose."""
    reg = _registry_with(registry, _offset_dead_reckoning("rotated_odometry", dtheta_deg=1.5))
    corridor = [[0, 0], [12, 0], [12, 2], [0, 2]]
    d = _mission("corridor-rotated", {"polygon": corridor}, wall_reference=wall_reference, max_duration=600)
    d["slam"] = "rotated_odometry"
    _, result = _run(tmp_path, reg, d)
    m = result.metrics
    xy = _true_xy(result)
    clearance = min(Polygon(corridor).exterior.distance(Point(p)) for p in xy[::3])
    if wall_reference:
        assert m["wall_reference_max_m"] > 0.2  # it did follow the drift past the gate
        assert m["collisions"] == 0
        assert clearance > 0.17  # never nearer a wall than the robot radius
        assert m["coverage_ratio_actual"] >= 0.97
    else:
        assert m["collisions"] > 0 or clearance < 0.17 or m["coverage_ratio_actual"] < 0.97


@pytest.mark.parametrize("wall_reference", [False, True])
def test_wall_reference_steers_by_the_walls_not_a_biased_estimate(tmp_path, registry, wall_reference):
    reg = _registry_with(registry, _offset_dead_reckoning("biased_odometry", 0.05, 0.05))
    room = [[0, 0], [4, 0], [4, 2.5], [0, 2.5]]
    d = _mission("s1-biased", {"polygon": room}, wall_reference=wall_reference)
    d["slam"] = "biased_odometry"
    _, result = _run(tmp_path, reg, d)
    m = result.metrics
    xy = _true_xy(result)
    edge_gap = Polygon(room).exterior.distance
    clearance = min(edge_gap(Point(p)) for p in xy[::3])
    # the pass round the walls runs at its inset from them (a little under half a swath)
    inset = Boustrophedon()._pass_inset(0.5, 0.17 + load_mission(d, reg).robot.margin)
    if wall_reference:
        assert m["wall_reference_scans"] > 50
        assert m["coverage_ratio_actual"] >= 0.97
        assert clearance > inset - 0.01  # truly
        assert m["collisions"] == 0
    else:  # the same run without it: the bias (5 cm) shows in the truth
        assert clearance < inset - 0.03


def test_return_link_keeps_the_robot_clear_of_hole_corners(registry):
    from covplan.online.route import transit_link
    from covplan.online.settings import RouteSettings

    room = [[0, 0], [6, 0], [6, 4], [0, 4]]
    column = [[2.5, 1.5], [3.5, 1.5], [3.5, 2.5], [2.5, 2.5]]
    mission = load_mission(_mission("link", {"polygon": room, "holes": [column]}), registry)
    safety_margin = RouteSettings().safety_margin
    a, b = np.array([5.75, 3.75]), np.array([0.4, 0.4])  # a sweep end half a swath from two walls
    link = transit_link(mission, registry, a, b, Polygon(room, [column]), safety_margin)
    assert link is not None
    assert np.allclose(link[0], a) and np.allclose(link[-1], b)
    line = LineString(link)
    r = mission.robot.radius
    assert line.distance(Polygon(column)) >= r + 0.9 * safety_margin  # not through the corner
    assert Polygon(room).buffer(-r).covers(line)


@pytest.mark.parametrize("guard", [False, True])
def test_guard_never_drives_into_the_slam_map(tmp_path, registry, guard):
    """With re-planning off, only the guard stands between the route and an unmapped box on it."""
    room = [[0, 0], [3, 0], [3, 2], [0, 2]]
    box = [[1.3, 0.05], [1.7, 0.05], [1.7, 0.6], [1.3, 0.6]]
    d = _mission("guard", {"polygon": room}, {"polygon": room, "holes": [box]}, replan=False, max_duration=40,
                 guard=guard)
    _, result = _run(tmp_path, registry, d)
    m = result.metrics
    gap = min(Polygon(box).distance(Point(p)) for p in _true_xy(result))
    events = json.loads((tmp_path / "events.json").read_text())
    if guard:
        assert m["collisions"] == 0, events["bumps"]
        assert m["guard_stops"] >= 1 and events["guard"][0]["action"] in ("detour", "skip leg")
        assert gap > mission_radius(d)
        assert m["driven_length_m"] > 5  # it went on past the box
    else:
        assert m["collisions"] >= 1 and events["bumps"] and events["bumps"][0]["true"] is not None


def mission_radius(d) -> float:
    return load_mission(d).robot.radius


def test_reach_past_a_closed_door_is_one_clean_room():
    """The free space re-planned after a closed door: the left room, no spikes into the doorway,
    simplified within the margin to a plain rectangle (one cell of straight sweeps)."""
    from covplan.grid import OccupancyGrid
    from covplan.online.settings import RouteSettings
    from covplan.online.world import union_reach as _union_reach

    area = Polygon([[0, 0], [3, 0], [3, 1.2], [3.2, 1.2], [3.2, 0], [6.2, 0], [6.2, 3], [3.2, 3],
                    [3.2, 2.2], [3, 2.2], [3, 3], [0, 3]])
    res = 0.05
    lo = np.full((int(3.4 / res), int(6.6 / res)), -2.0)  # all seen free
    origin = (-0.2, -0.2)
    ys = np.arange(lo.shape[0]) * res + origin[1] + res / 2
    xs = np.arange(lo.shape[1]) * res + origin[0] + res / 2
    door_col = int((3.0 + res / 2 - origin[0]) / res)
    lo[(ys > 1.2) & (ys < 2.2), door_col] = 3.0  # the closed door's face, seen from the left
    grid = OccupancyGrid(lo, res, origin)
    assert xs[door_col] == pytest.approx(3.025)
    reach = _union_reach(area, grid, RouteSettings().safety_margin, np.array([0.5, 0.5]), 0.17)
    assert reach.bounds[2] <= 3.0 + 1e-6, "free space leaks into the doorway"
    assert reach.area > 0.95 * 9.0
    simple = reach.simplify(RouteSettings().safety_margin)
    assert len(simple.exterior.coords) - 1 <= 6 and not simple.interiors


def test_wall_fixes_see_the_wall_ahead_when_passing_a_corner():
    """Under a room's corner the wall beyond it already references the pose (the robot passes the
    corner with the clearance planned, not the estimate's error less)."""
    from covplan.area_update import map_edges, wall_fixes

    area = Polygon([[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]])
    scan = _scan_from(area, (1.9, 1.75, 0.0))
    fixes = wall_fixes(scan.points(), (1.9, 1.72, 0.0), map_edges(area, 0.6))
    up = [f for f in fixes if f.normal[1] > 0.99]
    # one scan of a short stretch seen obliquely: the fitted line's tilt noise reaches the
    # distance (the loop filters it over scans)
    assert len(up) == 1 and up[0].offset == pytest.approx(0.03, abs=0.01)


def test_delta_a_shift_never_brings_a_sweep_within_the_guard_of_a_wall(registry):
    """A sweep half a swath from a wall may not be shifted toward it (the guard would stop it)."""
    from covplan.online.replanner import correction_space
    from covplan.online.settings import CorrectionSettings, GuardSettings

    mission = load_mission(_mission("shift", {"polygon": ROOM}), registry)
    plan = plan_mission(mission, registry)
    r = mission.robot.radius
    free = correction_space(plan.area, r, CorrectionSettings().clearance)
    assert free.covers(LineString([[1, 0.25], [4, 0.25]]))  # as planned
    assert not free.covers(LineString([[1, 0.20], [4, 0.20]]))  # 5 cm toward the wall
    assert Polygon(ROOM).exterior.distance(free.exterior) >= r + GuardSettings().lookahead


@pytest.mark.parametrize("fault", ["PlanningError", "AttributeError"])
def test_a_failed_replan_keeps_the_route_and_backs_off(tmp_path, registry, monkeypatch, fault):
    """A re-plan that cannot plan (here: every online re-plan raises) must not leave the robot
    without a route: it drives the one it has, and the next try waits replan_min_interval. A
    fault in the planner itself (not a refusal it explains) is no different: the drive goes on,
    and the re-plan's record says what failed."""
    import covplan.planner
    from covplan.errors import PlanningError

    real = covplan.planner.plan_area
    error = {"PlanningError": PlanningError, "AttributeError": AttributeError}[fault]

    def failing(*args, **kwargs):
        if kwargs.get("check") is False:  # the online re-plans (any piece left), not the offline plan
            raise error("no transit link (test)")
        return real(*args, **kwargs)

    monkeypatch.setattr(covplan.planner, "plan_area", failing)
    box = [[2.0, 1.2], [3.2, 1.2], [3.2, 2.3], [2.0, 2.3]]
    d = _mission("s2-fail", {"polygon": ROOM}, {"polygon": ROOM, "holes": [box]}, epsilon_th=0.5)
    _, result = _run(tmp_path, registry, d)
    m = result.metrics
    replans = json.loads((tmp_path / "replans.json").read_text())
    # (a re-join links the robot back to its route without planning, as a pass round a blocked
    # stretch does: not re-plans that failed)
    local = ("re-joined the route", "went past the blocked stretch")
    during = [r for r in replans if not r["cause"].startswith("route driven") and r["action"] not in local]
    assert during and all(r.get("action") == "kept the current route" for r in during)
    notes = json.loads((tmp_path / "events.json").read_text())["notes"]
    assert any("no transit link (test)" in n and "kept the current route" in n for n in notes)
    times = [r["t"] for r in during]
    assert all(b - a >= 5.0 - 1e-6 for a, b in zip(times, times[1:], strict=False))  # backed off
    # the route driven, what is left cannot be re-planned either: the run says it ended short
    assert m["stop_reason"].startswith("finished short: ") and "blocked" in m["stop_reason"]
    assert not m["target_met"] and m["collisions"] == 0
    # the original route was driven to its end (its legs into the box skipped by the guard); an
    # emptied route would have stopped the run at the first re-plan, early on, with little covered
    assert times[0] < 0.25 * m["duration_s"] and m["coverage_ratio_actual"] >= 0.6


def test_a_replan_with_nothing_left_ends_the_route(registry):
    from covplan.online import CoverageLoop

    mission = load_mission(_mission("done", {"polygon": ROOM}), registry)
    loop = CoverageLoop(mission, plan_mission(mission, registry), None, figures=False, registry=registry)
    loop.build()
    loop.begin()
    loop.coverage.sweep(np.array([-1.0, 1.75]), np.array([6.0, 1.75]), t=0.0)  # pretend all is covered
    loop.coverage.covered_polygon = lambda: Polygon(ROOM).buffer(1.0)
    assert loop.replan("test", urgent=True)
    assert len(loop.parts.route.path) <= 2  # no route left: the run finishes
    assert "failures" not in loop.replans[-1]


class _Jumping:
    """Dead reckoning that jumps 0.12 m across the corridor at t = 15 s and stays there: a
    particle filter re-weighting onto another hypothesis."""

    @classmethod
    def make(cls):
        from covplan.types import Pose2D
        from covplan_plugins.slam.odometry import OdometrySlam

        class JumpingSlam(OdometrySlam):
            name = "jumping_odometry"

            def correct(self, scan):
                super().correct(scan)
                if scan.t >= 15.0 and not getattr(self, "_jumped", False):
                    self._jumped = True
                    p = self.pose
                    self._pose = Pose2D(p.x, p.y + 0.12, p.theta)

        return JumpingSlam


def test_wall_reference_absorbs_a_slam_jump_across_the_walls(registry):
    """The shift across a wall measured by the scans must not let a SLAM jump across that wall
    reach the follower: it steers by where the walls put it."""
    from covplan.online import CoverageLoop

    reg = _registry_with(registry, _Jumping.make())
    corridor = [[0, 0], [12, 0], [12, 2], [0, 2]]
    d = _mission("corridor-jump", {"polygon": corridor}, max_duration=40)
    d["slam"] = "jumping_odometry"
    mission = load_mission(d, reg)
    loop = CoverageLoop(mission, plan_mission(mission, reg), None, figures=False, registry=reg)
    loop.build()
    worst = 0.0
    with loop.robot:
        loop.begin()
        while loop.robot.now() < 30.0 and loop.step() is None:
            if loop.robot.now() > 14.0:
                t, f = loop.robot.true_pose(), loop.follow_pose()
                worst = max(worst, abs(f.y - t.y))
    assert loop.slam.pose.y - loop.robot.true_pose().y > 0.1  # the SLAM did jump and stayed off
    assert worst < 0.03


class _Revising:
    """Dead reckoning that, at t = 15 s, moves every past pose 0.15 m sideways and counts a
    trajectory revision: a pose graph's loop closure as the loop sees it."""

    @classmethod
    def make(cls):
        from covplan_plugins.slam.odometry import OdometrySlam

        class RevisingSlam(OdometrySlam):
            name = "revising_odometry"

            def reset(self, initial_pose, seed):
                super().reset(initial_pose, seed)
                self._revision = 0

            @property
            def trajectory_revision(self) -> int:
                return self._revision

            def correct(self, scan):
                super().correct(scan)
                if scan.t >= 15.0 and not self._revision:
                    self._revision = 1
                    self._rows = [(t, x, y + 0.15, th) for t, x, y, th in self._rows]

        return RevisingSlam


def test_coverage_follows_a_revised_trajectory(registry):
    """A SLAM that moves past poses (a loop closure) gets the coverage swept again along them."""
    from covplan.coverage import CoverageGrid
    from covplan.online import CoverageLoop

    reg = _registry_with(registry, _Revising.make())
    d = _mission("revised", {"polygon": ROOM}, max_duration=40)
    d["slam"] = "revising_odometry"
    mission = load_mission(d, reg)
    loop = CoverageLoop(mission, plan_mission(mission, reg), None, figures=False, registry=reg)
    loop.build()
    with loop.robot:
        loop.begin()
        before = None
        while loop.robot.now() < 30.0 and not loop.trajectory_corrections:
            before = loop.coverage.covered.copy()
            assert loop.step() is None
    assert len(loop.trajectory_corrections) == 1 and before is not None
    rows = loop.slam.trajectory()
    ref = CoverageGrid.for_area(loop.plan.area, loop.coverage.width, loop.coverage.resolution)
    for a, b in zip(rows[:-1], rows[1:], strict=False):
        ref.sweep(a[1:3], b[1:3])
    f = loop.follow_pose()
    ref.sweep(rows[-1, 1:3], np.array([f.x, f.y]))
    np.testing.assert_array_equal(loop.coverage.covered, ref.covered)
    assert (before & ~loop.coverage.covered).sum() > 20  # the old swath's edge is uncovered again


def test_reach_is_reused_while_the_unexplained_obstacles_stay_the_same(registry):
    """The reachable free space is computed again only when the SLAM map's unexplained occupied
    cells change (or the robot left the piece): the same answer, without the overlays."""
    from covplan.online import CoverageLoop
    from covplan.online.world import union_reach

    box_world = {"polygon": ROOM, "holes": [[[2.0, 1.4], [2.6, 1.4], [2.6, 2.0], [2.0, 2.0]]]}
    d = _mission("reach-cache", {"polygon": ROOM}, world=box_world, max_duration=60)
    mission = load_mission(d, registry)
    loop = CoverageLoop(mission, plan_mission(mission, registry), None, figures=False, registry=registry)
    loop.build()
    with loop.robot:
        loop.begin()
        while loop.robot.now() < 25.0 and loop.step() is None:
            pass
        parts = loop.parts
        grid, _ = parts.slam_map.read()
        assert parts.slam_map.unmapped()[1].any()  # the box is in the SLAM map, not in the mission map
        f = loop.follow_pose()
        here = np.array([f.x, f.y])
        first = parts.replanner.reach(grid, here)
        reused = parts.replanner.reach_reused
        again = parts.replanner.reach(grid, here)
        assert parts.replanner.reach_reused == reused + 1 and again is first
        fresh = union_reach(parts.known.planning_area, grid, parts.replanner.obstacle_margin, here,
                            mission.robot.radius, mapped=parts.known.free, specks=parts.known.specks)
        assert fresh.symmetric_difference(first).area < 1e-9
        assert first.area < Polygon(ROOM).area - 0.3  # the box is kept out
