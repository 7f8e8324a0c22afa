"""The closed loop on real floors: every map_server map in ../shared/data/maps (maps/ipa too) as
both the mission's area and the simulated robot's world (its exact free cells), the default
mission (simulated robot, 0.5 m swath, particle filter).

``--furniture N`` adds N boxes to the world that the map does not show (furniture moved; placed
by the seed in open floor, away from the start), each map then runs twice: as mapped, and moved.

Prints one row per run: true coverage of what the robot can reach (its centre's reachable space
grown by half a swath, within the world), collisions, true poses inside an obstacle, the least
footprint clearance to the world, guard stops, skipped legs, re-plans, ATE, simulated and wall
time, the real-time factor, and how the run ended. Run on demand (long: minutes to hours):

    .venv/bin/python benchmarks/bench_real_floors_online.py --maps yujin_rnd_hokuyo --max-sim-time 3600
    .venv/bin/python benchmarks/bench_real_floors_online.py --furniture 4 --out runs/floors

``--maps`` takes map names (the YAML's stem or its folder; substrings match), ``--list`` shows them;
``--room-pillar`` adds a generated 10 x 8 m room with a pillar (``--maps room`` runs it alone).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from covplan.mission import load_mission
from covplan.online import run_online
from covplan.planner import plan_mission

REPO = Path(__file__).resolve().parents[1]


def shared_data() -> Path:
    """COVPLAN_SHARED_DATA, else the repository's ../shared/data, else /work/shared/data."""
    for p in (os.environ.get("COVPLAN_SHARED_DATA"), REPO.parent / "shared" / "data", "/work/shared/data"):
        if p and Path(p, "maps").is_dir():
            return Path(p)
    raise SystemExit("shared data not found: set COVPLAN_SHARED_DATA to the folder holding maps/")


def all_maps(root: Path) -> dict[str, Path]:
    maps = sorted((root / "maps").glob("*/*.yaml")) + sorted((root / "maps" / "ipa").glob("*.yaml"))
    return {p.stem if p.parent.name == "ipa" else p.parent.name: p for p in maps}


def furniture(area, start: np.ndarray, n: int, seed: int) -> list[list[tuple[float, float]]]:
    """``n`` boxes (0.4-0.8 m a side) in open floor: each at least 0.9 m from the map's walls and
    from the others, 1.5 m from the start; where the floor has no room for them all, the rest
    centred 0.7 m from the walls with 0.5 m between a box and a wall, 0.7 m between boxes (the
    robot still passes); fewer where there is no room for that either."""
    from shapely.geometry import Point, box

    rng = np.random.default_rng(seed)
    room = area.buffer(-0.5)  # the second round: every box 0.5 m from the walls
    out, placed = [], []
    for gap in (0.9, 0.7):
        open_floor = area.buffer(-gap)
        if open_floor.is_empty:
            continue
        minx, miny, maxx, maxy = open_floor.bounds
        for _ in range(2000):
            if len(out) >= n:
                break
            c = rng.uniform((minx, miny), (maxx, maxy))
            if not open_floor.contains(Point(c)) or np.hypot(*(c - start)) < 1.5:
                continue
            w, h = rng.uniform(0.4, 0.8, 2)
            b = box(c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2)
            if (gap < 0.9 and not room.contains(b)) or any(b.distance(o) < gap for o in placed):
                continue
            placed.append(b)
            out.append([tuple(map(float, xy)) for xy in np.asarray(b.exterior.coords)[:-1].round(3)])
    return out


def run_one(name: str, path: Path, args: argparse.Namespace, boxes: int) -> dict:
    d = {
        "name": f"{name}{'-moved' if boxes else ''}", "seed": args.seed,
        "area": {"file": str(path)},
        "robot": {"plugin": "simulated", "coverage_width": 0.5},
        "slam": {"plugin": args.slam},
        "online": {"max_duration": args.max_sim_time},
    }
    if getattr(args, "walls", None):
        d["pattern"] = {"plugin": "boustrophedon", "walls": args.walls}
    if getattr(args, "spacing", None):
        d["robot"]["sweep_spacing"] = args.spacing
    mission = load_mission(d)
    plan = plan_mission(mission)
    obstacles = furniture(plan.area, np.asarray(plan.start, float), boxes, args.seed) if boxes else []
    if obstacles:
        d["robot"]["obstacles"] = obstacles
        mission = load_mission(d)
    t0 = time.perf_counter()
    if args.out is not None:
        result = run_online(mission, plan, args.out / d["name"], figures=True)
    else:
        with tempfile.TemporaryDirectory() as out:
            result = run_online(mission, plan, out, figures=False)
    wall = time.perf_counter() - t0
    m = result.metrics
    row = {
        "map": d["name"], "area_m2": plan.area.area, "coverable_m2": m.get("coverable_area_m2"),
        "boxes": len(obstacles),
        "cov_reach": m.get("coverage_ratio_reachable"), "cov_true": m.get("coverage_ratio_actual"),
        "cov_est": m.get("coverage_ratio_estimated"),
        "collisions": m.get("collisions"), "in_obstacle": m.get("true_pose_in_obstacle"),
        "min_clear_m": m.get("min_wall_clearance_m"), "guard": m.get("guard_stops"),
        "skipped": m.get("skipped_legs"), "replans": m.get("replans"), "fills": m.get("fill_routes"), "ate_m": m.get("ate_rmse_m"),
        "sim_s": m.get("duration_s"), "wall_s": wall,
        "x_real": (m.get("duration_s") or 0.0) / wall if wall > 0 else math.nan,
        "target_met": m.get("target_met"), "stop": result.stop_reason,
    }
    if obstacles:
        from shapely.geometry import LineString, Polygon

        xy = result.trajectory[:, 1:3]
        row["box_clear_m"] = float(min(Polygon(b).distance(LineString(xy)) for b in obstacles)) \
            - mission.robot.radius if len(xy) > 1 else None
    return row


def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def room_with_pillar(folder: Path) -> Path:
    """A 10 x 8 m room with a 1 x 1 m pillar off its centre, as a map_server map (0.05 m cells,
    walls a cell thick) in ``folder``: the YAML's path."""
    import yaml
    from PIL import Image

    res = 0.05
    px = np.zeros((int(8 / res) + 2, int(10 / res) + 2), np.uint8)  # occupied border: the walls
    px[1:-1, 1:-1] = 254
    row, col = int(4.5 / res), int(3.5 / res)  # the pillar's top left cell, rows from the top
    px[row:row + int(1 / res), col:col + int(1 / res)] = 0
    Image.fromarray(px).save(folder / "room.pgm")
    path = folder / "room.yaml"
    path.write_text(yaml.safe_dump({"image": "room.pgm", "resolution": res, "origin": [-res, -res, 0.0],
                                    "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--maps", nargs="*", help="map names (substrings match); default every map")
    ap.add_argument("--max-sim-time", type=float, default=7200.0, help="simulated seconds per run")
    ap.add_argument("--furniture", type=int, default=0, help="also run with this many unmapped boxes")
    ap.add_argument("--only-moved", action="store_true", help="with --furniture: skip the run as mapped")
    ap.add_argument("--slam", default="particle_filter")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="keep each run's outputs (figures too) here")
    ap.add_argument("--json", type=Path, help="append the rows here (JSON lines)")
    ap.add_argument("--walls", choices=("spurs", "perimeter"), help="the pattern's walls option (default its default)")
    ap.add_argument("--spacing", type=float, help="robot.sweep_spacing (default the swath)")
    ap.add_argument("--list", action="store_true", help="list the maps and exit")
    ap.add_argument("--room-pillar", action="store_true",
                    help="also the 10 x 8 m room with a 1 x 1 m pillar (a generated map; issue 17's bar: 0.99)")
    args = ap.parse_args()
    maps = all_maps(shared_data())
    if args.room_pillar:
        maps["room_10x8_pillar"] = room_with_pillar(Path(tempfile.mkdtemp(prefix="room_pillar_")))
    if args.list:
        for k, v in maps.items():
            print(f"{k:28s} {v}")
        return
    chosen = {k: v for k, v in maps.items() if not args.maps or any(s in k for s in args.maps)}
    if not chosen:
        raise SystemExit(f"no map matches {args.maps}; --list shows them")
    cols = ["map", "area_m2", "coverable_m2", "cov_reach", "cov_true", "collisions", "in_obstacle", "min_clear_m",
            "box_clear_m", "guard", "skipped", "replans", "fills", "ate_m", "sim_s", "wall_s", "x_real", "target_met"]
    print(" | ".join(cols) + " | stop")
    for name, path in chosen.items():
        variants = ([] if args.only_moved and args.furniture else [0]) + ([args.furniture] if args.furniture else [])
        for boxes in variants:
            try:
                row = run_one(name, path, args, boxes)
            except Exception as exc:  # noqa: BLE001 - one map's failure must not end the table
                traceback.print_exc()
                row = {"map": name, "stop": f"error: {type(exc).__name__}: {exc}"}
            print(" | ".join(fmt(row.get(c)) for c in cols) + f" | {row.get('stop', '')}", flush=True)
            if args.json is not None:
                with open(args.json, "a", encoding="utf-8") as f:
                    f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
