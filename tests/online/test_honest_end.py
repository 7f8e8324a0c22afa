"""How a closed-loop run ends: the target met, short (what is left and why), and the exit code;
skipped legs on the to-do list; real maps as the simulated world."""

from __future__ import annotations

import json

import numpy as np
import yaml
from click.testing import CliRunner

from covplan.mission import load_mission
from covplan.online import run_online
from covplan.planner import plan_mission

PERFECT = {"alpha1": 0.0, "alpha2": 0.0, "alpha3": 0.0, "alpha4": 0.0, "beams": 180, "range_sigma": 0.0,
           "dropout": 0.0}
ROOM = [[0, 0], [3, 0], [3, 2], [0, 2]]


def _mission(name, area, world=None, robot=None, **online):
    r = {"plugin": "simulated", "coverage_width": 0.5, **PERFECT, **(robot or {})}
    if world is not None:
        r["world"] = world
    return {
        "name": name, "seed": 5, "area": area, "start": [0.4, 0.4], "robot": r,
        "decomposition": "msa_ear_clip", "stitching": "modified_tsp", "transit": "visibility",
        "slam": "odometry", "online": {"max_duration": 400, "area_update_interval": 5.0, **online},
    }


def _run(tmp_path, registry, d):
    mission = load_mission(d, registry)
    plan = plan_mission(mission, registry)
    return run_online(mission, plan, tmp_path, figures=False, registry=registry)


def test_a_covered_room_finishes_with_its_target_met(tmp_path, registry):
    result = _run(tmp_path, registry, _mission("met", {"polygon": ROOM}))
    m = result.metrics
    assert result.stop_reason == "finished" and result.target_met
    assert m["run_outcome"] == "target met" and m["left_m2"] == 0.0
    assert m["coverage_ratio_reachable"] >= 0.97 and m["collisions"] == 0
    assert m["true_pose_in_obstacle"] == 0 and m["min_wall_clearance_m"] >= 0.0


def test_a_time_budget_ends_short_and_says_what_is_left(tmp_path, registry):
    result = _run(tmp_path, registry, _mission("budget", {"polygon": ROOM}, max_duration=15))
    m = result.metrics
    assert result.stop_reason.startswith("time budget (15 s): ")
    assert "left, given up" in result.stop_reason
    assert not result.target_met and m["run_outcome"] == "short" and m["left_m2"] > 1.0


def test_a_leg_into_an_unmapped_obstacle_is_skipped_logged_and_left_to_do(tmp_path, registry):
    """Re-planning off: the guard skips the legs the box blocks, events.json says where and why,
    and the run ends short naming what is left (not 'finished')."""
    boxed = {"polygon": ROOM, "holes": [[[1.3, 0.6], [1.7, 0.6], [1.7, 1.4], [1.3, 1.4]]]}
    d = _mission("skip", {"polygon": ROOM}, boxed, replan=False)
    result = _run(tmp_path, registry, d)
    m = result.metrics
    events = json.loads((tmp_path / "events.json").read_text())
    assert m["skipped_legs"] >= 1 and len(events["skips"]) == m["skipped_legs"]
    first = events["skips"][0]
    assert {"t", "reason", "pose", "leg", "segment", "kind"} <= set(first)
    assert first["reason"].startswith(("guard", "bumps")) and len(first["leg"]) >= 2
    assert m["collisions"] == 0
    assert result.stop_reason.startswith("finished short: ") and "re-planning is off" in result.stop_reason
    assert not result.target_met


def test_route_end_replans_what_is_left(tmp_path, registry):
    """With re-planning on, what the skipped legs left is re-planned from where the robot is once
    the route is driven, until nothing reachable is left (or re-plans stop gaining)."""
    boxed = {"polygon": ROOM, "holes": [[[1.3, 0.6], [1.7, 0.6], [1.7, 1.4], [1.3, 1.4]]]}
    result = _run(tmp_path, registry, _mission("todo", {"polygon": ROOM}, boxed, max_duration=600))
    m = result.metrics
    replans = json.loads((tmp_path / "replans.json").read_text())
    assert m["collisions"] == 0
    assert m["coverage_ratio_reachable"] >= 0.93
    assert result.stop_reason.startswith("finished")
    if result.target_met:
        assert result.stop_reason == "finished"
    else:  # short: it says so
        assert "left" in result.stop_reason
    assert all("action" in r for r in replans)


def test_cli_run_exits_4_when_short(tmp_path):
    from covplan.cli import cli

    d = _mission("cli-short", {"polygon": ROOM}, max_duration=10)
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(d))
    res = CliRunner().invoke(cli, ["run", str(path), "--out", str(tmp_path / "out"), "--no-figures", "--no-report"])
    assert res.exit_code == 4, res.output
    assert "coverage estimated" in res.output and "true" in res.output
    assert "short of its target" in res.output


def test_mission_world_from_a_map_is_the_exact_free_cells(tmp_path, registry, shared_data):
    """A map_server map as the area: the simulator's world is its free cells (specks kept), not
    the simplified polygon the planner uses."""
    from covplan.online import CoverageLoop

    src = shared_data("maps", "yujin_inno_room", "yujin_inno_room.yaml")
    d = _mission("inno", {"file": str(src)})
    d.pop("start")
    mission = load_mission(d, registry)
    plan = plan_mission(mission, registry)
    loop = CoverageLoop(mission, plan, None, figures=False, registry=registry)
    loop.build()
    world = loop.world
    assert len(world.interiors) > len(plan.area.interiors)
    assert abs(world.area - plan.area.area) > 0.1
    # the world's edges are cell edges: axis-parallel, on the 0.05 m lattice of the map origin
    e = np.vstack([np.diff(np.asarray(r.coords), axis=0) for r in [world.exterior, *world.interiors]])
    assert np.all((np.abs(e[:, 0]) < 1e-9) | (np.abs(e[:, 1]) < 1e-9))


def test_scan_guard_stops_a_step_onto_a_seen_point_not_one_beside():
    from covplan.online.guard import scan_blocks
    from covplan.online.settings import GuardSettings
    from covplan.types import Pose2D

    approach = GuardSettings().scan_approach
    since = Pose2D(0.0, 0.0, 0.0)
    pts = np.array([[0.20, 0.0]])  # 3 cm beyond the footprint, straight ahead
    assert scan_blocks(pts, since, 0.05, 0.17, approach)
    assert not scan_blocks(pts, since, 0.02, 0.17, approach)  # still 1 cm clear after the step
    pts = np.array([[0.0, 0.18], [0.05, 0.18]])  # a wall alongside, parallel motion
    assert not scan_blocks(pts, since, 0.05, 0.17, approach)
    # the same point seen a scan ago, the robot has moved 2 cm forward since: now 1 cm clear
    pts = np.array([[0.20, 0.0]])
    since = Pose2D(0.02, 0.0, 0.0)
    assert scan_blocks(pts, since, 0.02, 0.17, approach) and not scan_blocks(pts, since, 0.005, 0.17, approach)


def test_a_default_start_on_a_wall_is_moved_inside(registry):
    from shapely.geometry import Point

    from covplan.online import start_pose

    d = _mission("start", {"polygon": ROOM})
    d["start"] = [0.0, 0.0]
    mission = load_mission(d, registry)
    plan = plan_mission(mission, registry)
    s = start_pose(plan, clearance=0.2)
    assert plan.area.exterior.distance(Point(s.x, s.y)) >= 0.2 - 1e-6
    assert start_pose(plan).x == 0.0  # without a clearance: where the plan starts


def test_a_start_keeps_its_clearance_from_the_walls_as_given(registry):
    """Douglas-Peucker can put the simplified wall beyond the real one: the start is moved off
    the wall as given (the plan's ``given``), not only off the simplified outline."""
    import dataclasses

    from shapely.geometry import Point, box

    from covplan.online import start_pose

    d = _mission("start", {"polygon": ROOM})
    d["start"] = [0.0, 1.0]
    plan = plan_mission(load_mission(d, registry), registry)
    x0, y0, x1, y1 = plan.area.bounds
    given = box(x0 + 0.08, y0, x1, y1)  # the real wall 8 cm inside the outline's
    s = start_pose(dataclasses.replace(plan, given=given), clearance=0.2)
    assert given.exterior.distance(Point(s.x, s.y)) >= 0.2 - 1e-6
    assert start_pose(plan, clearance=0.2).x < x0 + 0.08 + 0.2 - 1e-3  # the outline alone: too near


def test_pure_pursuit_leg_points_start_at_the_progress():
    from covplan.types import Pose2D
    from covplan_plugins.controller.pure_pursuit import PurePursuit

    c = PurePursuit()
    c.reset(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]))  # two legs: the corner is a stop point
    assert np.allclose(c.leg_points, [[0.0, 0.0], [2.0, 0.0]])
    for _ in range(3):
        c.command(Pose2D(0.5, 0.0, 0.0))
    assert np.allclose(c.leg_points[0], [c.progress, 0.0]) and np.allclose(c.leg_points[-1], [2.0, 0.0])
    c.skip_leg()
    assert np.allclose(c.leg_points, [[2.0, 0.0], [2.0, 1.0]])


def test_fruitless_replans_add_up_to_max_replans():
    """Re-plans that gain no coverage are counted across the run (max_replans), those in a row
    separately (replans_without_gain); a gain resets only the second."""
    from covplan.online.replanner import ReplanBudget
    from covplan.online.settings import ReplanSettings

    budget = ReplanBudget(ReplanSettings(min_gain=0.003, without_gain=2), replan=True, max_replans=3)
    budget.count(0.5, previous=False)  # the first re-plan, at 0.5
    for _ in range(2):
        budget.count(0.5, previous=True)
    assert (budget.fruitless, budget.stalled) == (2, 2)
    assert not budget.left(0.5)  # two in a row without gain, and none since
    assert not budget.left(0.502)  # less than min_gain since
    assert budget.left(0.6)  # the coverage grew since the stall: a re-plan may try again
    budget.count(0.6, previous=True)
    assert (budget.fruitless, budget.stalled) == (2, 0)
    assert budget.left(0.6)
    budget.count(0.6, previous=True)  # no gain since 0.6: the third fruitless one
    assert budget.fruitless == 3 and not budget.left(0.9)  # max_replans is over the whole run


def test_the_summary_says_what_the_run_counted_unreachable():
    """A run that finished with part of the area counted unreachable (behind an obstacle the map
    does not show) says how much in its summary; one that counted none says nothing of it."""
    from covplan.online.recorder import RunResult

    base = {"coverage_ratio_estimated": 0.9, "target_met": True}
    told = RunResult({**base, "unreachable_m2": 1.5}, None, np.zeros((0, 9)), stop_reason="finished").summary()
    assert "1.50 m^2 of the area counted unreachable" in told and told.endswith("stop: finished")
    quiet = RunResult({**base, "unreachable_m2": 0.0}, None, np.zeros((0, 9)), stop_reason="finished").summary()
    assert "unreachable" not in quiet
