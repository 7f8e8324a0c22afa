"""Rooms benchmark: the ``rooms`` decomposition (with the ``room_order`` stitcher) against bcd and
msa_ear_clip (with modified_tsp) on the real building maps, in one run. Prints a table; not a test.

Per map (../shared/data/maps/*/*.yaml and ../shared/data/maps/ipa/*.yaml, or COVPLAN_SHARED_DATA)
and per decomposition, at coverage_width 0.5 with the default robot (radius 0.17) and the
visibility transit: rooms found by the segmentation, cells, path / (reachable area / swath),
transit share of the path, coverage of the reachable area (the area a swath-wide disc centred
where the robot fits can reach), swath outside the area, planning time (the plan's own
planning_time_s: wall clock, scoring apart). Figures (the rooms and each plan's route) go to ``--out``.

    .venv/bin/python benchmarks/bench_rooms.py [--maps SUBSTR ...] [--decomps rooms bcd ...] [--out DIR] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data"))
if not SHARED.is_dir():
    SHARED = Path("/work/shared/data")

import covplan  # noqa: E402
from covplan.geometry import partition_mismatch  # noqa: E402
from covplan.metrics import coverage_figures  # noqa: E402
from covplan.mission import load_mission  # noqa: E402
from covplan.planner import prepare  # noqa: E402
from covplan.plugins import default_registry  # noqa: E402
from covplan_plugins.decomposition._rooms_segmentation import segment_rooms  # noqa: E402

WIDTH = 0.5
RADIUS = 0.17
STITCH = {"rooms": "room_order"}


def map_files(subs: list[str] | None) -> list[Path]:
    files = sorted((SHARED / "maps").glob("*/*.yaml"))
    files = [f for f in files if f.parent.name != "ipa"] + sorted((SHARED / "maps" / "ipa").glob("*.yaml"))
    if subs:
        files = [f for f in files if any(s in str(f) for s in subs)]
    return files


def mission(f: Path, decomposition: str) -> dict:
    return {"name": f.stem, "seed": 1, "area": {"file": str(f)},
            "robot": {"plugin": "simulated", "coverage_width": WIDTH, "radius": RADIUS},
            "decomposition": {"plugin": decomposition},
            "stitching": {"plugin": STITCH.get(decomposition, "modified_tsp")},
            "transit": {"plugin": "visibility"}, "slam": {"plugin": "odometry"}}


def reachable(area, width: float, radius: float):
    """What a swath-wide disc centred where the robot fits reaches."""
    return area.buffer(-radius).buffer(width / 2.0).intersection(area)


def draw(out: Path, name: str, plan, rooms=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from shapely.plotting import plot_polygon

    fig, ax = plt.subplots(figsize=(11, 8))
    for i, r in enumerate(rooms or []):
        plot_polygon(r, ax=ax, add_points=False, alpha=0.35, color=plt.cm.tab20(i % 20), linewidth=0.5)
    if not rooms:
        plot_polygon(plan.area, ax=ax, add_points=False, alpha=0.15, color="#1f3b73", linewidth=0.5)
    colors = {"sweep": "#1565c0", "turn": "#2e7d32", "transit": "#e65100"}
    for seg in plan.segments:
        ax.plot(seg.points[:, 0], seg.points[:, 1], "-", color=colors[seg.kind],
                lw=1.4 if seg.kind == "transit" else 0.6)
    ax.plot(*plan.start, "r*", ms=10)
    m = plan.metrics
    ax.set_title(f"{name}: {len(plan.cells)} cells, path {m['path_length_m']:.0f} m, "
                 f"transit {100 * m['transit_length_m'] / m['path_length_m']:.1f} %")
    ax.set_aspect("equal")
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{name}.png", dpi=90, bbox_inches="tight")
    plt.close(fig)


def draw_rooms(out: Path, name: str, area, seg, seconds: float) -> None:
    """The segmentation alone: each room in its own colour, each door's midpoint and width."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from shapely.plotting import plot_polygon

    fig, ax = plt.subplots(figsize=(11, 8))
    for i, r in enumerate(seg.rooms):
        plot_polygon(r, ax=ax, add_points=False, alpha=0.45, color=plt.cm.tab20(i % 20), linewidth=0.6)
        p = r.representative_point()
        ax.annotate(str(i), (p.x, p.y), fontsize=6, ha="center", va="center")
    for mid, _width in seg.doors.values():
        ax.plot(mid[0], mid[1], "k^", ms=3)
    ax.set_title(f"{name}: {len(seg.rooms)} rooms, {len(seg.doors)} doors, {area.area:.0f} m2, "
                 f"segmented in {seconds:.2f} s CPU")
    ax.set_aspect("equal")
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{name}_segmentation.png", dpi=90, bbox_inches="tight")
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", help="only maps whose path contains one of these")
    ap.add_argument("--decomps", nargs="*", default=["rooms", "bcd", "msa_ear_clip"],
                    help="decompositions to plan (none: the segmentation and its figure only)")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "bench_rooms")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    files = map_files(args.maps)
    if not files:
        print(f"no maps under {SHARED / 'maps'} (set COVPLAN_SHARED_DATA)")
        return 1
    reg = default_registry()
    rows = []
    head = (f"{'map':26s} {'decomp':12s} {'m2':>6s} {'rooms':>5s} {'cells':>5s} {'len/LB':>7s} "
            f"{'transit':>7s} {'cov':>6s} {'out':>6s} {'time s':>7s}")
    print(head)
    for f in files:
        area = prepare(load_mission(mission(f, "rooms"), reg)).polygon
        reach = reachable(area, WIDTH, RADIUS)
        t0 = time.process_time()
        seg = segment_rooms(area)
        seg_time = time.process_time() - t0
        mismatch = partition_mismatch(area, seg.rooms)
        print(f"{f.stem:26s} {'(segment)':12s} {area.area:6.0f} {len(seg.rooms):5d} rooms, {len(seg.doors)} doors, "
              f"partition mismatch {mismatch:.2g} m2, {seg_time:.2f} s CPU", flush=True)
        draw_rooms(args.out, f.stem, area, seg, seg_time)
        for dec in args.decomps:
            try:
                plan = covplan.plan(mission(f, dec))
            except Exception as exc:  # noqa: BLE001 - a failure is a row, not the end of the run
                print(f"{f.stem:26s} {dec:12s} FAILED: {exc}")
                rows.append({"map": f.stem, "decomposition": dec, "error": str(exc)})
                continue
            m = plan.metrics
            cpu = m["planning_time_s"]
            fig = coverage_figures(plan.path, reach, WIDTH)
            row = {"map": f.stem, "decomposition": dec, "area_m2": area.area, "reachable_m2": reach.area,
                   "rooms": len(seg.rooms), "segment_time_s": seg_time, "cells": len(plan.cells),
                   "length_ratio": m["path_length_m"] / (reach.area / WIDTH),
                   "transit_share": m["transit_length_m"] / m["path_length_m"],
                   "coverage_reachable": fig["coverage_ratio"], "outside_ratio": m["outside_ratio"],
                   "path_m": m["path_length_m"], "time_s": cpu}
            rows.append(row)
            print(f"{f.stem:26s} {dec:12s} {area.area:6.0f} {len(seg.rooms):5d} {len(plan.cells):5d} "
                  f"{row['length_ratio']:7.3f} {100 * row['transit_share']:6.1f}% {row['coverage_reachable']:6.3f} "
                  f"{row['outside_ratio']:6.4f} {cpu:7.2f}", flush=True)
            draw(args.out, f"{f.stem}_{dec}", plan, seg.rooms if dec == "rooms" else None)
    print()
    for dec in args.decomps:
        ok = [r for r in rows if r["decomposition"] == dec and "error" not in r]
        if not ok:
            continue
        lr = [r["length_ratio"] for r in ok]
        print(f"{dec:12s} maps {len(ok):2d}  len/LB median {statistics.median(lr):.3f} worst {max(lr):.3f}  "
              f"transit median {100 * statistics.median(r['transit_share'] for r in ok):.1f}%  "
              f"coverage median {statistics.median(r['coverage_reachable'] for r in ok):.3f} "
              f"worst {min(r['coverage_reachable'] for r in ok):.3f}  "
              f"time median {statistics.median(r['time_s'] for r in ok):.1f} s")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=float))
    print(f"figures in {args.out}")
    return 0 if np.isfinite([r.get("length_ratio", 0.0) for r in rows]).all() else 1


if __name__ == "__main__":
    sys.exit(main())
