"""Offline default plans of real maps measured against each map's exact free cells (what the
simulator's world is): route length within the robot's radius of an obstacle cell, and within its
radius + margin (what the online loop would cut); coverage of what a swath-wide disc reaches with
its centre where the robot fits, and with the centre kept the margin further; path; planning time;
how much of the planned route the fit to the exact cells cut (all of it, and its turns).

    .venv/bin/python benchmarks/bench_world_fit.py [--maps yujin_rnd_hokuyo nav2_depot ...]

Map names as in bench_real_floors_online.py (the YAML's stem or folder; substrings match).
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import shapely

from covplan.area_update import reachable_component
from covplan.metrics import swath
from covplan.mission import load_mission
from covplan.online.world import mission_world
from covplan.planner import plan_mission

REPO = Path(__file__).resolve().parents[1]


def measure(path: Path, width: float = 0.5, margin: float = 0.05) -> dict:
    mission = load_mission({"name": path.stem, "area": {"file": str(path)},
                            "robot": {"plugin": "simulated", "coverage_width": width}})
    t0 = time.perf_counter()
    plan = plan_mission(mission)
    planning = time.perf_counter() - t0
    world = mission_world(mission, plan)
    r = mission.robot.radius
    route = shapely.linestrings(plan.path)
    obstacles = shapely.Polygon(world.exterior).difference(world)
    sw = swath(plan.path, width, quad_segs=4)
    row = {"map": path.stem, "path_m": plan.metrics["path_length_m"], "planning_s": planning,
           "within_radius_m": route.intersection(obstacles.buffer(r - 1e-3, quad_segs=8)).length,
           "within_margin_m": route.intersection(obstacles.buffer(r + margin - 1e-3, quad_segs=8)).length}
    fit = next((n for n in plan.notes if n.startswith("the route keeps")), "")
    row["fit_cut_m"] = float(re.search(r": ([0-9.]+) m of it came nearer", fit).group(1)) if fit else 0.0
    row["fit_turn_cut_m"] = float(m.group(1)) if (m := re.search(r"turn ([0-9.]+) m", fit)) else 0.0
    mid = plan.path[len(plan.path) // 2]
    for key, keep in (("cov_reach", r), ("cov_reach_margin", r + margin)):
        centre = world.buffer(-keep, quad_segs=8)
        piece = reachable_component(centre, mid) or centre
        reach = piece.buffer(width / 2 + (keep - r), quad_segs=8).intersection(world)
        row[key] = sw.intersection(reach).area / reach.area
    return row


def main() -> None:
    import sys

    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_real_floors_online import all_maps, shared_data

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", help="map names (substrings match); default every map")
    args = ap.parse_args()
    maps = all_maps(shared_data())
    names = [n for n in maps if not args.maps or any(m in n for m in args.maps)]
    cols = ["map", "within_radius_m", "within_margin_m", "cov_reach", "cov_reach_margin", "path_m", "planning_s",
            "fit_cut_m", "fit_turn_cut_m"]
    print(" | ".join(cols))
    for name in names:
        row = measure(maps[name])
        row["map"] = name
        print(" | ".join(f"{row[c]:.4g}" if isinstance(row[c], float) else str(row[c]) for c in cols), flush=True)


if __name__ == "__main__":
    main()
