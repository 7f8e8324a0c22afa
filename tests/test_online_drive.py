"""The online drive loop: robot + SLAM + controller end to end in simulation."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from covplan.errors import RobotFault
from covplan.grid import OccupancyGrid
from covplan.interfaces import Slam
from covplan.mission import load_mission
from covplan.online import TRAJECTORY_HEADER, run_online, start_pose
from covplan.outputs import write_metrics
from covplan.planner import plan_mission
from covplan.registry import Registry
from covplan.types import Odometry, Pose2D, Scan


class DeadReckoning(Slam):
    """Minimal dead reckoning for these tests (independent of the SLAM plugins)."""

    name = "test_dead_reckoning"

    def reset(self, initial_pose: Pose2D, seed: int) -> None:
        super().reset(initial_pose, seed)
        self._pose = initial_pose
        self.scans = 0

    def predict(self, odometry: Odometry) -> None:
        self._pose = self._pose.compose(odometry.delta)

    def correct(self, scan: Scan) -> None:
        self.scans += 1

    @property
    def pose(self) -> Pose2D:
        return self._pose

    def trajectory(self) -> np.ndarray:
        return np.zeros((0, 4))

    def occupancy_grid(self) -> OccupancyGrid:
        return OccupancyGrid(np.zeros((2, 2)), 0.5)


@pytest.fixture(scope="module")
def reg() -> Registry:
    from covplan_plugins.controller.pure_pursuit import PurePursuit
    from covplan_plugins.decomposition.whole import Whole
    from covplan_plugins.pattern.boustrophedon import Boustrophedon
    from covplan_plugins.robots.simulated import SimulatedRobot
    from covplan_plugins.stitching.in_order import InOrder
    from covplan_plugins.transit.straight import Straight

    r = Registry()
    for kind, cls in [("decomposition", Whole), ("pattern", Boustrophedon), ("stitching", InOrder),
                      ("transit", Straight), ("robot", SimulatedRobot), ("controller", PurePursuit),
                      ("slam", DeadReckoning)]:
        r.add(kind, cls)
    return r


PERFECT = {"alpha1": 0.0, "alpha2": 0.0, "alpha3": 0.0, "alpha4": 0.0}


def mission(reg, **robot):
    data = {
        "name": "room",
        "seed": 3,
        "area": {"polygon": [[0, 0], [4, 0], [4, 3], [0, 3]]},
        "start": [0.3, 0.3],
        "robot": {"plugin": "simulated", "coverage_width": 0.5, **robot},
        "decomposition": "whole",
        "pattern": "boustrophedon",
        "stitching": "in_order",
        "transit": "straight",
        "slam": "test_dead_reckoning",
        "controller": "pure_pursuit",
        "online": {"max_duration": 400},
    }
    return load_mission(data, reg)


def test_room_driven_end_to_end(reg, tmp_path):
    m = mission(reg, **PERFECT)
    plan = plan_mission(m, reg)
    write_metrics(tmp_path, {"path_length_m": plan.metrics["path_length_m"]})
    res = run_online(m, plan, tmp_path, registry=reg)
    assert res.stop_reason == "finished" and res.completed
    lines = (tmp_path / "trajectory.csv").read_text().splitlines()
    assert lines[0] == TRAJECTORY_HEADER
    rows = list(csv.DictReader(lines))
    assert len(rows) == len(res.trajectory) > 100
    assert all(r["x_true"] != "" for r in rows)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["path_length_m"] == pytest.approx(plan.metrics["path_length_m"])  # merged, not replaced
    for key in ("driven_length_m", "duration_s", "wall_time_s", "cross_track_rms_m", "collisions", "ate_rmse_m"):
        assert key in metrics
    assert metrics["cross_track_rms_m"] < 0.05
    assert metrics["collisions"] == 0
    assert metrics["ate_rmse_m"] < 1e-6  # perfect odometry
    assert metrics["driven_length_m"] == pytest.approx(plan.metrics["path_length_m"], rel=0.03)
    assert metrics["duration_s"] == pytest.approx(float(rows[-1]["t"]))
    assert (tmp_path / "figures" / "driven.png").stat().st_size > 1000
    end = plan.path[-1]
    assert math.hypot(float(rows[-1]["x_true"]) - end[0], float(rows[-1]["y_true"]) - end[1]) < 0.05
    assert "cross-track" in res.summary()


def test_start_pose_faces_the_first_path_point(reg):
    m = mission(reg)
    plan = plan_mission(m, reg)
    p = start_pose(plan)
    first = plan.path[1]
    assert (p.x, p.y) == (0.3, 0.3)
    assert p.theta == pytest.approx(math.atan2(first[1] - 0.3, first[0] - 0.3))


def test_time_budget_stops_the_run(reg, tmp_path):
    m = mission(reg)
    m.online.max_duration = 5.0
    res = run_online(m, plan_mission(m, reg), tmp_path, figures=False, registry=reg)
    assert res.stop_reason.startswith("time budget") and not res.completed
    assert res.metrics["duration_s"] == pytest.approx(5.0, abs=0.06)
    assert not (tmp_path / "figures" / "driven.png").exists()


def test_unmapped_obstacle_is_a_counted_collision(reg, tmp_path):
    """Without the guard (an ablation) the robot bumps into a box the map does not show, counts it
    and gets past it; with the guard, which reads the latest scan, it never touches it."""
    world = {"polygon": [[0, 0], [4, 0], [4, 3], [0, 3]], "holes": [[[1.8, 0.1], [2.2, 0.1], [2.2, 0.6], [1.8, 0.6]]]}
    m = mission(reg, world=world, **PERFECT)
    m.online.max_duration = 60.0
    guarded = run_online(m, plan_mission(m, reg), tmp_path / "guarded", figures=False, registry=reg)
    assert guarded.metrics["collisions"] == 0
    m.online.guard = False
    res = run_online(m, plan_mission(m, reg), tmp_path, figures=False, registry=reg)
    assert res.metrics["collisions"] >= 1
    from shapely import points
    from shapely.geometry import box

    tr = res.trajectory
    gap = box(1.8, 0.1, 2.2, 0.6).distance(points(tr[:, 1:3]))
    assert gap.min() >= 0.17 - 2e-3  # the footprint never entered the box
    assert res.metrics["driven_length_m"] > 2.0  # it got past the box after the bump


def _with_robot(reg: Registry, robot_cls) -> Registry:
    """A copy of ``reg`` with one more robot plugin."""
    r2 = Registry()
    for e in reg.entries():
        r2.add(e.kind, e.cls)
    r2.add("robot", robot_cls)
    return r2


def test_robot_fault_stops_keeps_the_record_and_reraises(reg, tmp_path):
    from covplan_plugins.robots.simulated import SimulatedRobot

    class Failing(SimulatedRobot):
        name = "failing"
        stops = 0

        def wait(self, dt):
            super().wait(dt)
            if self.now() > 3.0:
                raise RobotFault("no sensor stream for 0.6 s")

        def stop(self):
            Failing.stops += 1
            super().stop()

    r2 = _with_robot(reg, Failing)
    m = mission(r2)
    m.robot.plugin = "failing"
    with pytest.raises(RobotFault, match="no sensor stream"):
        run_online(m, plan_mission(m, r2), tmp_path, registry=r2)
    assert Failing.stops >= 1
    rows = (tmp_path / "trajectory.csv").read_text().splitlines()
    assert rows[0] == TRAJECTORY_HEADER and len(rows) > 50
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["stop_reason"].startswith("robot fault") and metrics["duration_s"] > 2.9
    assert (tmp_path / "figures" / "driven.png").exists()


def test_a_robot_that_does_not_connect_raises_its_fault_and_says_so(reg, tmp_path):
    """A fault before the first control period (no serial port): the fault reaches the caller,
    not an internal error, and metrics.json says the run never began."""
    from covplan_plugins.robots.simulated import SimulatedRobot

    class Unplugged(SimulatedRobot):
        name = "unplugged"

        def connect(self):
            raise RobotFault("cannot open the port")

    r2 = _with_robot(reg, Unplugged)
    m = mission(r2)
    m.robot.plugin = "unplugged"
    p = plan_mission(m, r2)
    write_metrics(tmp_path, {"path_length_m": p.metrics["path_length_m"]})
    with pytest.raises(RobotFault, match="cannot open the port"):
        run_online(m, p, tmp_path, registry=r2)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["run_outcome"] == "never began" and metrics["target_met"] is False
    assert metrics["stop_reason"] == "robot fault: cannot open the port"
    assert metrics["path_length_m"] == p.metrics["path_length_m"]  # the plan's metrics are kept


def test_no_ground_truth_leaves_true_columns_empty(reg, tmp_path):
    from covplan_plugins.robots.simulated import SimulatedRobot

    class Blind(SimulatedRobot):
        name = "blind"

        def true_pose(self):
            return None

    r2 = _with_robot(reg, Blind)
    m = mission(r2)
    m.robot.plugin = "blind"
    m.online.max_duration = 2.0
    res = run_online(m, plan_mission(m, r2), tmp_path, figures=False, registry=r2)
    rows = list(csv.DictReader((tmp_path / "trajectory.csv").read_text().splitlines()))
    assert rows and all(r["x_true"] == "" and r["x_est"] != "" for r in rows)
    assert res.metrics["ate_rmse_m"] is None


def test_without_out_dir_nothing_is_written(reg, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    m = mission(reg)
    m.online.max_duration = 2.0
    res = run_online(m, plan_mission(m, reg), None, registry=reg)
    assert res.out_dir is None and len(res.trajectory) > 10 and list(tmp_path.iterdir()) == []
    assert res.grid is not None
