"""Every real building map in ../shared/data/maps (ROS map_server YAML + PGM/PNG) plans without
error with both decompositions, from the default start (the largest free component): noisy
specks, ray-shaped spikes, grey walls read as unknown and furniture as holes included. The
planner checks the partition itself; here the map's holes survive, and the route keeps the
robot's radius and margin from the map's own cells. Every map of ../shared/data/maps and
its ipa/ folder, with both decompositions: minutes in all, so marked slow (CI runs them after
``make test``: ``pytest -m slow``)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from shapely.geometry import LineString

import covplan

REPO = Path(__file__).resolve().parents[2]
MAPS = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "maps"
MAP_FILES = sorted(MAPS.glob("*/*.yaml")) if MAPS.is_dir() else []
#: maps with furniture or pillars inside the free space: their polygons must keep holes
WITH_HOLES = {"gdc_1n", "gdc_3ne", "intel", "willow", "nav2_tb3_sandbox", "nav2_depot"}


@pytest.mark.slow
@pytest.mark.skipif(not MAP_FILES, reason=f"no maps at {MAPS} (../shared/data/maps is absent)")
@pytest.mark.parametrize("decomposition", ["bcd", "msa_ear_clip"])
@pytest.mark.parametrize("map_file", MAP_FILES, ids=lambda p: p.parent.name)
def test_a_real_map_plans(map_file: Path, decomposition: str) -> None:
    mission = {"name": map_file.parent.name, "seed": 1, "area": {"file": str(map_file)},
               "robot": {"plugin": "simulated", "coverage_width": 0.5},
               "decomposition": {"plugin": decomposition}, "stitching": {"plugin": "modified_tsp"},
               # the plain patterns: the coverage fills cost a multiple of the plan on these maps
               # (benchmarks/bench_floors.py measures them)
               "pattern": {"plugin": "boustrophedon", "gap_spurs_to": None},
               "transit": {"plugin": "visibility"}, "slam": {"plugin": "odometry"}}
    plan = covplan.plan(mission)
    area = plan.area
    assert area.is_valid and area.area > 10.0
    if map_file.parent.name in WITH_HOLES:
        assert len(area.interiors) >= 5
    assert plan.cells and len(plan.visits) == len(plan.patterns)
    # the route keeps the robot's radius and margin from the map's own cells (its specks too),
    # but the first segment, from a start on a wall: where a passage narrower than the robot
    # splits its space, the cells beyond are left out instead
    from covplan.mission import load_mission
    from covplan.planner import given_free_space, prepare

    given = given_free_space(prepare(load_mission(mission)))
    keep = 0.17 + 0.05
    space = given.buffer(-(keep - 5e-3))  # the fit's millimetre, the offsets' chords, a link's stubs
    for seg in plan.segments[1:]:
        if len(seg.points) > 1:
            assert space.covers(LineString(seg.points)), f"the {seg.kind} near {seg.points[0]} grazes a wall"
    # narrow gaps between furniture leave some of a noisy map unswept, but not most of it (the
    # plain patterns with radius + margin kept from the map's own cells: the office, bcd, 0.73)
    assert plan.metrics["coverage_ratio"] > 0.6
