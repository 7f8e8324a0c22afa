"""Tiny run directories for the report and export tests (planned for real, online parts faked)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

PENTAGON = [[0.0, 0.0], [5.0, 0.0], [6.0, 3.0], [3.0, 5.0], [0.0, 3.0]]


def tiny_mission(polygon: list[list[float]] | None = None, name: str = "tiny") -> dict[str, Any]:
    return {
        "name": name,
        "seed": 1,
        "area": {"polygon": polygon or PENTAGON},
        "start": [0.0, 0.0],
        "robot": {"plugin": "simulated", "coverage_width": 0.5},
        "decomposition": "whole",
        "pattern": "boustrophedon",
        "stitching": "in_order",
        "transit": "straight",
        "slam": "odometry",
        "controller": "pure_pursuit",
    }


def _core_registry():
    """The installed plugins; if one of them is broken, just the four this test needs."""
    import covplan.plugins
    from covplan.errors import PluginError
    from covplan.registry import Registry

    try:
        return covplan.plugins.build_registry(covplan.plugins.get_plugin_manager())
    except PluginError:
        from covplan_plugins.decomposition.whole import Whole
        from covplan_plugins.pattern.boustrophedon import Boustrophedon
        from covplan_plugins.stitching.in_order import InOrder
        from covplan_plugins.transit.straight import Straight

        reg = Registry()
        for kind, cls in (("decomposition", Whole), ("pattern", Boustrophedon), ("stitching", InOrder),
                          ("transit", Straight)):
            reg.add(kind, cls)
        return reg


def registry_for_tests():
    """The installed plugins, plus stand-ins for online stages that are not installed."""
    from covplan.interfaces import Controller, Robot, Slam

    reg = _core_registry()

    class _Robot(Robot):
        name = "simulated"

        def drive(self, v, omega): ...
        def wait(self, dt): ...
        def now(self): return 0.0
        def read_odometry(self): ...
        def read_scan(self): return None

    class _Slam(Slam):
        name = "odometry"

        def predict(self, odometry): ...
        def correct(self, scan): ...
        @property
        def pose(self): ...
        def trajectory(self): return np.zeros((0, 4))
        def occupancy_grid(self): ...

    class _Controller(Controller):
        name = "pure_pursuit"

        def reset(self, path): ...
        def command(self, pose): return 0.0, 0.0
        @property
        def done(self): return True

    for kind, cls in (("robot", _Robot), ("slam", _Slam), ("controller", _Controller)):
        if cls.name not in reg.names(kind):
            reg.add(kind, cls)
    return reg


def make_plan_run(out: Path, mission: dict[str, Any] | None = None, figures: bool = True):
    """Plan ``mission`` (default the pentagon) and write the plan outputs into ``out``."""
    import covplan
    from covplan.figures import write_plan_figures
    from covplan.mission import load_mission
    from covplan.outputs import write_plan_outputs
    from covplan.planner import plan_mission

    reg = registry_for_tests()
    m = load_mission(mission or tiny_mission(), registry=reg)
    plan = plan_mission(m, registry=reg)
    write_plan_outputs(out, plan, m.resolved(covplan.__version__))
    if figures:
        write_plan_figures(out, plan, m.name)
    return plan


def add_fake_online(out: Path, plan, truth: bool = True) -> None:
    """trajectory.csv, coverage.csv, replans.json and a SLAM map as the online loop writes them
    (``truth=False``: as on a real robot, no true pose, no ATE)."""
    path = plan.path
    seg = np.diff(path, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    t = np.linspace(0, s[-1] / 0.3, 400)
    x = np.interp(t * 0.3, s, path[:, 0])
    y = np.interp(t * 0.3, s, path[:, 1])
    th = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
    rows = ["t,x_true,y_true,theta_true,x_est,y_est,theta_est,v_cmd,omega_cmd"]
    for i in range(len(t)):
        true = f"{x[i]:.5f},{y[i]:.5f},{th[i]:.5f}" if truth else ",,"
        rows.append(f"{t[i]:.3f},{true},{x[i] + 0.05 * math.sin(t[i]):.5f},"
                    f"{y[i] + 0.05 * math.cos(t[i]):.5f},{th[i]:.5f},0.3,0.0")
    (out / "trajectory.csv").write_text("\n".join(rows) + "\n")
    cov = ["t,coverage_ratio"] + [f"{ti:.3f},{min(1.0, ti / t[-1]):.4f}" for ti in t[::20]]
    (out / "coverage.csv").write_text("\n".join(cov) + "\n")
    (out / "replans.json").write_text(json.dumps([
        {"t": 12.5, "cause": "deviation", "detail": "cross-track error 0.62 m > 0.5 m"},
        {"t": 40.0, "cause": "area_update", "area_error_m2": 1.3},
    ]))
    w, h, res = 70, 60, 0.1
    img = np.full((h, w), 205, np.uint8)
    img[5:55, 5:65] = 254
    (out / "map.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.tobytes())
    (out / "map.yaml").write_text(yaml.safe_dump({
        "image": "map.pgm", "resolution": res, "origin": [-0.5, -0.5, 0.0],
        "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196,
    }))
    metrics = json.loads((out / "metrics.json").read_text())
    metrics.update({"driven_length_m": float(s[-1]), "mission_time_s": float(t[-1]), "n_replans": 2.0,
                    "ate_rmse_m": 0.035 if truth else None})
    (out / "metrics.json").write_text(json.dumps(metrics))
