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
