"""A built and begun CoverageLoop over a small room, for tests that drive its parts by hand."""

from __future__ import annotations

from typing import Any

#: a simulated robot without odometry or range noise
PERFECT = {"alpha1": 0.0, "alpha2": 0.0, "alpha3": 0.0, "alpha4": 0.0, "beams": 180, "range_sigma": 0.0,
           "dropout": 0.0}


def begun_loop(registry, name: str, area: dict[str, Any], start: list[float], online: dict | None = None):
    """The loop of a mission over ``area`` (msa_ear_clip, modified TSP, visibility transits,
    odometry SLAM, a noiseless simulated robot), its parts built and the run begun."""
    from covplan.mission import load_mission
    from covplan.online import CoverageLoop
    from covplan.planner import plan_mission

    d = {"name": name, "seed": 5, "area": area, "start": start,
         "robot": {"plugin": "simulated", "coverage_width": 0.5, **PERFECT}, "decomposition": "msa_ear_clip",
         "stitching": "modified_tsp", "transit": "visibility", "slam": "odometry", "online": online or {}}
    mission = load_mission(d, registry)
    loop = CoverageLoop(mission, plan_mission(mission, registry), None, figures=False, registry=registry)
    loop.build()
    loop.begin()
    return loop
