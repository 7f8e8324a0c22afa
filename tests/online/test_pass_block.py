"""A route the SLAM map blocks is a local matter: the robot goes round the obstacle to the route
past it and drives the rest as planned (the blocked stretch waits for a re-plan), and an area
update re-plans only for free space lost where the route ahead goes."""

from __future__ import annotations

import json

import numpy as np
from shapely.geometry import LineString, Point, Polygon, box

from covplan.mission import load_mission
from covplan.online import run_online
from covplan.planner import plan_mission

from ._loops import PERFECT, begun_loop

ROOM = [[0, 0], [6, 0], [6, 3.5], [0, 3.5]]
BOX = [[2.6, 1.3], [3.4, 1.3], [3.4, 2.1], [2.6, 2.1]]  # in the world, not in the map


def _run(tmp_path, registry, **online):
    d = {"name": "pass", "seed": 5, "area": {"polygon": ROOM}, "start": [0.4, 0.4],
         "robot": {"plugin": "simulated", "coverage_width": 0.5, **PERFECT, "world": {"polygon": ROOM, "holes": [BOX]}},
         "decomposition": "bcd", "stitching": "modified_tsp", "transit": "visibility", "slam": "odometry",
         "online": {"max_duration": 900, "area_update_interval": 5.0, **online}}
    mission = load_mission(d, registry)
    plan = plan_mission(mission, registry)
    result = run_online(mission, plan, tmp_path, figures=False, registry=registry)
    return result, json.loads((tmp_path / "replans.json").read_text())


def test_a_blocked_sweep_is_passed_round_and_the_route_kept(tmp_path, registry):
    # epsilon so large that no area update re-plans: the blocked-path check meets the box
    result, replans = _run(tmp_path, registry, epsilon_th=1e3)
    passes = [r for r in replans if r["action"] == "went past the blocked stretch"]
    assert passes, [(r["cause"], r["action"]) for r in replans]
    assert all(r["passed_m"] > 0 for r in passes)
    # fewer re-plans than passes: each pass kept the route (a re-plan would have replaced it)
    planned = [r for r in replans if r["action"] == "new route" and r["cause"].startswith("blocked path")]
    assert len(planned) < len(passes)
    m = result.metrics
    assert m["collisions"] == 0
    hole = Polygon(BOX)
    xy = result.trajectory[:, 1:3]
    assert not LineString(xy).intersects(hole.buffer(-0.01)), "the robot centre entered the box"
    assert min(hole.distance(Point(p)) for p in xy[::5]) > 0.1, "the footprint touched the box"
    assert m["coverage_ratio_actual"] >= 0.85  # the stretches passed are swept by the re-plans at the end


def test_free_space_lost_off_the_route_ahead_counts_for_nothing(registry):
    loop = begun_loop(registry, "lost", {"polygon": ROOM}, [0.4, 0.4])
    watch, route = loop.parts.area_watch, loop.parts.route
    ahead = LineString(route.path)
    on = Point(route.path[len(route.path) // 2]).buffer(0.3)
    assert watch.lost_on_route(on) > 0.5 * on.area  # the route runs through it
    beyond = box(10, 10, 11, 11)  # nowhere near the room
    assert watch.lost_on_route(beyond) == 0.0
    # a strip just outside the robot's radius of the route: not on it
    far = ahead.buffer(watch.radius + 0.05).difference(ahead.buffer(watch.radius + 0.02))
    assert watch.lost_on_route(far) <= 1e-6 * far.area
    assert np.isclose(watch.lost_on_route(beyond.union(on)), watch.lost_on_route(on))
