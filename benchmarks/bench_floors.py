"""Floors and generated families: the default plan against the targets. Prints tables; not a test.

1. Generated families (``tests/decomposition/plan_families.py``): ``--n`` areas per family, each
   planned with the default mission (the family's swath and radius). Per family: planned, refused
   (a robot that fits nowhere, said so), crashes (any other exception), hangs (over
   ``--timeout`` s), route outside the area given (> 1e-6 of its scale), coverage target met,
   short of it with a note, short without one; the failure rate = crashes + hangs + outside +
   short without a note, and the rate at which the target is met.
2. Real floors: every map_server map in ``../shared/data/maps/*/`` and ``maps/ipa/`` planned with
   the default mission (robot radius 0.17 m, swath 0.5 m): coverage of the reachable share
   (coverage / reachable), path / (reachable area / swath), transit share of the path, swath
   outside the free space, corners over 35 deg and revolutions turned per m^2 reached (what a
   differential drive spends turning in place), planning time; each plan's figures go to ``--out``/<map>/figures.

    .venv/bin/python benchmarks/bench_floors.py [--n 10000] [--families tiny,sliver] [--no-maps]
        [--maps SUBSTR ...] [--decomposition NAME] [--finished N] [--out runs/bench_floors]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import shapely

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "decomposition"))

from plan_families import FAMILIES, MAP_FAMILIES, write_floor_map  # noqa: E402

import covplan  # noqa: E402
from covplan.errors import CovplanError  # noqa: E402
from covplan.plugins import default_registry  # noqa: E402


def shared_data() -> Path:
    for p in (os.environ.get("COVPLAN_SHARED_DATA"), REPO.parent / "shared" / "data", Path("/work/shared/data")):
        if p and Path(p).is_dir():
            return Path(p)
    raise SystemExit("shared data not found: set COVPLAN_SHARED_DATA")


class Timeout(Exception):
    pass


def _alarm(*_):
    raise Timeout


def mission_of(poly, width: float, radius: float, decomposition: str | None) -> dict:
    m = {"name": "fam",
         "area": {"polygon": [list(map(float, p)) for p in poly.exterior.coords[:-1]],
                  "holes": [[list(map(float, p)) for p in r.coords[:-1]] for r in poly.interiors]},
         "robot": {"coverage_width": width, "radius": radius}}
    if decomposition:
        m["decomposition"] = decomposition
    return m


def footprint_breach(path: Path, plan, keep: float = 0.22, tol: float = 3e-3) -> bool:
    """Whether the route (past its first segment, from a start on the wall) comes nearer than
    ``keep`` (the default robot's radius and margin) to the map's exact obstacle cells."""
    from covplan.area_update import exact_free_space
    from covplan.grid import OccupancyGrid

    route = plan.frame.to_output(plan.path)
    world = exact_free_space(OccupancyGrid.load_ros(path), near=route[min(1, len(route) - 1)], route=route)
    head = len(plan.segments[0].points) if plan.segments and plan.segments[0].kind == "transit" else 1
    rest = route[max(1, head - 1):]  # from the end of the way in (a start on a wall lies within keep)
    return len(rest) > 1 and float(shapely.distance(world.boundary, shapely.linestrings(rest))) < keep - tol


def bench_families(args, registry) -> None:
    import tempfile

    names = args.families.split(",") if args.families else list(FAMILIES) + list(MAP_FAMILIES)
    print(f"{'family':<16} {'n':>6} {'planned':>7} {'refused':>7} {'crash':>5} {'hang':>4} {'outside':>7} "
          f"{'met':>6} {'noted':>5} {'silent':>6} {'fail %':>7} {'met %':>7} {'t_med s':>7} {'t_max s':>7}")
    signal.signal(signal.SIGALRM, _alarm)
    tmp = Path(tempfile.mkdtemp(prefix="bench_floors_"))
    for name in names:
        c = dict(planned=0, refused=0, crash=0, hang=0, outside=0, met=0, noted=0, silent=0)
        times, examples = [], []
        for i in range(args.n):
            rng = np.random.default_rng(args.seed + i)
            if name in MAP_FAMILIES:  # an occupancy-grid floor, planned from its map file
                floor = write_floor_map(tmp, MAP_FAMILIES[name](rng))
                mission = {"name": name, "area": {"file": str(floor)}}
                if args.decomposition:
                    mission["decomposition"] = args.decomposition
            else:
                poly, width, radius = FAMILIES[name](rng)
                mission = mission_of(poly, width, radius, args.decomposition)
            if args.walls:
                mission["pattern"] = {"plugin": "boustrophedon", "walls": args.walls}
            t = time.perf_counter()
            signal.alarm(args.timeout)
            try:
                plan = covplan.plan(mission, registry)
                signal.alarm(0)
            except Timeout:
                c["hang"] += 1
                examples.append((i, "hang"))
                continue
            except CovplanError as exc:
                signal.alarm(0)
                if "too small for the robot" in str(exc):
                    c["refused"] += 1
                else:
                    c["crash"] += 1
                    examples.append((i, str(exc)[:80]))
                continue
            except Exception as exc:  # noqa: BLE001 - counted
                signal.alarm(0)
                c["crash"] += 1
                examples.append((i, f"{type(exc).__name__}: {str(exc)[:80]}"))
                continue
            times.append(time.perf_counter() - t)
            c["planned"] += 1
            if name in MAP_FAMILIES:  # outside: the footprint over an obstacle cell of the map
                outside = footprint_breach(floor, plan)
            else:
                scale = max(1.0, *map(abs, poly.bounds))
                route = shapely.points(plan.frame.to_output(plan.path))
                outside = float(shapely.distance(poly, route).max()) > 1e-6 * scale
            if outside:
                c["outside"] += 1
                examples.append((i, "outside"))
            if plan.metrics["coverage_met"] >= 1.0:
                c["met"] += 1
            elif any("short of the target" in n for n in plan.notes):
                c["noted"] += 1
            else:
                c["silent"] += 1
        fail = c["crash"] + c["hang"] + c["outside"] + c["silent"]
        print(f"{name:<16} {args.n:>6} {c['planned']:>7} {c['refused']:>7} {c['crash']:>5} {c['hang']:>4} "
              f"{c['outside']:>7} {c['met']:>6} {c['noted']:>5} {c['silent']:>6} {100 * fail / args.n:>7.2f} "
              f"{100 * c['met'] / max(1, c['planned']):>7.2f} "
              f"{statistics.median(times) if times else float('nan'):>7.2f} {max(times, default=float('nan')):>7.2f}",
              flush=True)
        for i, what in examples[:5]:
            print(f"    seed {args.seed + i}: {what}")


def floor_maps(args) -> list[Path]:
    root = shared_data() / "maps"
    maps = sorted(root.glob("*/*.yaml")) + sorted((root / "ipa").glob("*.yaml"))
    maps = [m for m in dict.fromkeys(maps)]
    if args.maps:
        maps = [m for m in maps if any(s in str(m) for s in args.maps)]
    return maps


def bench_maps(args, registry) -> None:
    from covplan.figures import write_plan_figures

    print(f"\n{'map':<28} {'area m2':>8} {'cells':>5} {'reach':>6} {'cov':>6} {'cov/reach':>9} {'path/lb':>7} "
          f"{'transit':>7} {'outside':>7} {'corners/m2':>10} {'rev/m2':>6} {'plan s':>6}  target")
    rows = []
    for m in floor_maps(args):
        mission = {"name": m.stem, "area": {"file": str(m)}}
        if args.decomposition:
            mission["decomposition"] = args.decomposition
        if args.walls:
            mission["pattern"] = {"plugin": "boustrophedon", "walls": args.walls}
        t = time.perf_counter()
        try:
            plan = covplan.plan(mission, registry)
        except Exception as exc:  # noqa: BLE001 - reported
            print(f"{m.stem:<28} error: {type(exc).__name__}: {str(exc)[:90]}")
            continue
        wall = time.perf_counter() - t
        mt = plan.metrics
        width = 0.5
        reach_area = mt["reachable_ratio"] * mt["area_m2"]
        row = {"map": m.stem, "cov_reach": mt["coverage_ratio"] / max(mt["reachable_ratio"], 1e-12),
               "path_lb": mt["path_length_m"] / (reach_area / width) if reach_area > 0 else float("nan"),
               "transit": mt["transit_length_m"] / mt["path_length_m"], "outside": mt["outside_ratio"],
               "time": mt["planning_time_s"], "area": mt["area_m2"],
               # stops to turn in place and revolutions turned, per m^2 reached: what the length hides
               "corners": mt["sharp_turns"] / max(reach_area, 1e-12), "rev": mt["turning_rev"] / max(reach_area, 1e-12)}
        rows.append(row)
        print(f"{m.stem[:28]:<28} {mt['area_m2']:>8.0f} {int(mt['n_cells']):>5} {mt['reachable_ratio']:>6.3f} "
              f"{mt['coverage_ratio']:>6.3f} {row['cov_reach']:>9.3f} {row['path_lb']:>7.2f} {row['transit']:>7.3f} "
              f"{row['outside']:>7.3f} {row['corners']:>10.2f} {row['rev']:>6.2f} {row['time']:>6.1f}  "
              f"{'met' if mt['coverage_met'] else 'short'} "
              f"(wall {wall:.1f} s)", flush=True)
        if args.out:
            write_plan_figures(Path(args.out) / m.stem, plan, m.stem)
    if rows:
        med = {k: statistics.median(r[k] for r in rows)
               for k in ("cov_reach", "path_lb", "transit", "outside", "time", "corners", "rev")}
        worst = {"cov_reach": min(r["cov_reach"] for r in rows), "path_lb": max(r["path_lb"] for r in rows),
                 "transit": max(r["transit"] for r in rows), "outside": max(r["outside"] for r in rows),
                 "time": max(r["time"] for r in rows)}
        print(f"\nmedian: coverage/reachable {med['cov_reach']:.3f} (target >= 0.98), path/(reachable/swath) "
              f"{med['path_lb']:.2f} (<= 1.15), transit {med['transit']:.3f} (<= 0.08), outside {med['outside']:.3f} "
              f"(<= 0.01), time {med['time']:.1f} s, {med['corners']:.2f} corners and {med['rev']:.2f} revolutions "
              "per m^2 reached")
        print(f"worst:  coverage/reachable {worst['cov_reach']:.3f}, path/(reachable/swath) {worst['path_lb']:.2f} "
              f"(<= 1.30), transit {worst['transit']:.3f}, outside {worst['outside']:.3f}, time {worst['time']:.1f} s")


def route_breakdown(plan, width: float) -> dict:
    """Where a plan's path goes: sweeps (how many, how many shorter than two swaths), turns
    between sweeps (their straight part and what spurs add), out-and-back fills from the route
    (three-point turn pieces that return to where they left), transits; in metres."""
    out = dict(sweep=0.0, n_sweeps=0, short_sweeps=0, short_len=0.0, turn=0.0, turn_detour=0.0, fill=0.0,
               n_fills=0, transit=0.0)
    for seg in plan.segments:
        p = np.asarray(seg.points, dtype=float)
        if len(p) < 2:
            continue
        length = float(np.hypot(*np.diff(p, axis=0).T).sum())
        if seg.kind == "sweep":
            out["sweep"] += length
            out["n_sweeps"] += 1
            if length < 2 * width:
                out["short_sweeps"] += 1
                out["short_len"] += length
        elif seg.kind == "transit":
            out["transit"] += length
        elif len(p) == 3 and np.allclose(p[0], p[-1]):
            out["fill"] += length
            out["n_fills"] += 1
        else:
            out["turn"] += length
            out["turn_detour"] += length - float(np.hypot(*(p[-1] - p[0])))
    return out


class StageTimer:
    """Wall time spent in the pattern's ``pattern`` and ``touch_up`` (patched on its class)."""

    def __init__(self, cls) -> None:
        self.cls, self.t = cls, {"pattern": 0.0, "touch_up": 0.0}
        self.orig = {k: getattr(cls, k) for k in self.t}
        for k, f in self.orig.items():
            setattr(cls, k, self._wrap(k, f))

    def _wrap(self, key, f):
        def timed(*a, **kw):
            t = time.perf_counter()
            try:
                return f(*a, **kw)
            finally:
                self.t[key] += time.perf_counter() - t
        return timed

    def reset(self) -> None:
        self.t = dict.fromkeys(self.t, 0.0)


def bench_breakdown(args, registry) -> None:
    """Per map: cells, sweeps, and the path split into sweeps / turns / fills / transits (as shares
    of the path and of the lower bound reachable area / swath), with the pattern's and the fills'
    share of the planning time."""
    from covplan_plugins.pattern.boustrophedon import Boustrophedon

    timer = StageTimer(Boustrophedon)
    width = 0.5
    print(f"\n{'map':<24} {'opts':<10} {'cells':>5} {'sweeps':>6} {'short':>5} {'lb m':>7} {'path/lb':>7} "
          f"{'sweep':>6} {'turn':>6} {'(spur)':>6} {'fill':>6} {'#fill':>5} {'transit':>7} {'cov/rch':>7} "
          f"{'plan s':>6} {'pat s':>5} {'fill s':>6}")
    variants = [("default", None)] + ([("no_fills", {"gap_spurs_to": None})] if args.breakdown_no_fills else [])
    for m in floor_maps(args):
        for label, pat in variants:
            mission = {"name": m.stem, "area": {"file": str(m)}}
            if args.decomposition:
                mission["decomposition"] = args.decomposition
            if args.stitching:
                mission["stitching"] = args.stitching
            if pat:
                mission["pattern"] = {"plugin": "boustrophedon", **pat}
            timer.reset()
            try:
                plan = covplan.plan(mission, registry)
            except Exception as exc:  # noqa: BLE001 - reported
                print(f"{m.stem:<24} {label:<10} error: {type(exc).__name__}: {str(exc)[:80]}")
                continue
            mt = plan.metrics
            lb = mt["reachable_ratio"] * mt["area_m2"] / width
            b = route_breakdown(plan, width)
            path = mt["path_length_m"]
            print(f"{m.stem[:24]:<24} {label:<10} {int(mt['n_cells']):>5} {b['n_sweeps']:>6} {b['short_sweeps']:>5} "
                  f"{lb:>7.0f} {path / lb:>7.3f} {b['sweep'] / lb:>6.3f} {b['turn'] / lb:>6.3f} "
                  f"{b['turn_detour'] / lb:>6.3f} {b['fill'] / lb:>6.3f} {b['n_fills']:>5} {b['transit'] / lb:>7.3f} "
                  f"{mt['coverage_ratio'] / max(mt['reachable_ratio'], 1e-12):>7.3f} {mt['planning_time_s']:>6.1f} "
                  f"{timer.t['pattern']:>5.1f} {timer.t['touch_up']:>6.1f}", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200, help="areas per generated family")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--families", help="comma-separated family names (default all)")
    ap.add_argument("--timeout", type=int, default=60, help="seconds before a plan counts as a hang")
    ap.add_argument("--decomposition", help="decomposition plugin (default the mission's default)")
    ap.add_argument("--maps", nargs="+", metavar="SUBSTR", help="only the maps whose path contains one of these")
    ap.add_argument("--no-maps", action="store_true")
    ap.add_argument("--no-families", action="store_true")
    ap.add_argument("--breakdown", action="store_true",
                    help="per map: where the path goes (sweeps, turns, fills, transits) and the pattern's time")
    ap.add_argument("--breakdown-no-fills", action="store_true", help="with --breakdown: also without fills")
    ap.add_argument("--walls", choices=("spurs", "perimeter"), help="the pattern's walls option (default its default)")
    ap.add_argument("--stitching", help="stitching plugin (default the mission's default)")
    ap.add_argument("--out", default="runs/bench_floors", help="figures per map go here ('' : none)")
    ap.add_argument("--finished", type=int, metavar="N",
                    help="auto's finished_candidates (default its default; 0 finishes every candidate)")
    args = ap.parse_args(argv)
    if args.finished is not None:
        args.decomposition = {"plugin": args.decomposition or "auto", "finished_candidates": args.finished}
    registry = default_registry()
    if args.breakdown:
        bench_breakdown(args, registry)
        return 0
    if not args.no_families:
        bench_families(args, registry)
    if not args.no_maps:
        bench_maps(args, registry)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
