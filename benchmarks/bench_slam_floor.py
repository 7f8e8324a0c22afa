"""SLAM on a large floor: a 60 x 40 m building whose corridor runs round a block of rooms, driven in
closed loop once round the corridor and back to the start, with each SLAM plugin in a process of its
own (so that memory is its own).

The corridor (2 m wide) has door recesses on both walls at seeded, irregular spacing: enough
structure to match against, not so much that a long corridor stops aliasing. The mission covers the
corridor with a 2 m swath (one pass) and returns to the start, so the run ends where a loop closure
can be found. Prints per plugin: ATE RMSE over the run (as recorded, and with the estimate's frame
error at the first scan removed: :func:`ate_from_first_scan`), the loop-closure error at the start, true
coverage, simulated and wall time, the real-time factor, resident memory growth and peak, and the
graph's closure counts where it has them.

    .venv/bin/python benchmarks/bench_slam_floor.py [--only graph] [--set graph.KEY=VALUE] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_graph_slam import rss_mb  # the benchmarks' folder is the script's: resident memory, MB

REPO = Path(__file__).resolve().parents[1]
PLUGINS = ("particle_filter", "graph")


def corridor_floor(width: float = 60.0, height: float = 40.0, corridor: float = 2.0, seed: int = 0):
    """The corridor ring of a ``width`` x ``height`` floor as a polygon with one hole (the block of
    rooms), door recesses (0.9-1.2 m wide, 0.3 m deep) cut into both walls every 4-9 m."""
    from shapely.geometry import box
    from shapely.ops import unary_union

    rng = np.random.default_rng(seed)
    outer, inner = box(0, 0, width, height), box(corridor, corridor, width - corridor, height - corridor)
    recesses = []
    for wall_box, inset in ((outer, 0.0), (inner, corridor)):
        x0, y0, x1, y1 = wall_box.bounds
        for (ax, ay), (bx, by) in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
            length = float(np.hypot(bx - ax, by - ay))
            u = np.array([bx - ax, by - ay]) / length
            n = np.array([-u[1], u[0]])  # left normal: into the ring for the outer wall, into the block for the inner
            s = float(rng.uniform(3, 6))
            while s < length - 3:
                w = float(rng.uniform(0.9, 1.2))
                depth = 0.3 if inset == 0.0 else -0.3
                c = np.array([ax, ay]) + u * s
                quad = [c, c + u * w, c + u * w - n * depth, c - n * depth]
                recesses.append(quad)
                s += w + float(rng.uniform(4, 9))
    from shapely.geometry import Polygon

    ring = outer.difference(inner)
    pockets = unary_union([Polygon(q) for q in recesses])
    floor = unary_union([ring, pockets.intersection(outer.buffer(0.31).difference(inner.buffer(-0.31)))])
    return floor.buffer(0)


def worker(name: str, options: dict, seed: int, max_time: float, keep: Path | None = None) -> dict:
    from covplan.mission import load_mission
    from covplan.online import CoverageLoop
    from covplan.planner import plan_mission

    floor = corridor_floor(seed=seed)
    shell = [list(map(float, xy)) for xy in np.asarray(floor.exterior.coords)[:-1]]
    holes = [[list(map(float, xy)) for xy in np.asarray(h.coords)[:-1]] for h in floor.interiors]
    mission = load_mission({
        "name": f"floor-{name}", "seed": seed,
        "area": {"polygon": shell, "holes": holes}, "start": [1.0, 1.0],
        "robot": {"plugin": "simulated", "coverage_width": 2.0},
        "slam": {"plugin": name, **options},
        "online": {"max_duration": max_time, "return_to_start": True},
    })
    plan = plan_mission(mission)
    rss0 = rss_mb()
    t0, c0 = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        out = keep / name if keep is not None else Path(tmp)
        loop = CoverageLoop(mission, plan, out, figures=keep is not None)
        result = loop.run()
        stats = getattr(loop.slam, "stats", None)
        first_scan = loop.slam.trajectory()[:1, 0]
        counts = {k: v for k, v in (stats() if callable(stats) else {}).items() if k.startswith("loop_closures")}
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = result.metrics
    tr = loop.trajectory()
    return {
        "slam": name, "route_m": plan.metrics.get("path_length_m"), "ate_m": m.get("ate_rmse_m"),
        "ate_first_scan_m": ate_from_first_scan(tr, float(first_scan[0])) if len(first_scan) else None,
        "loop_m": m.get("loop_closure_error_m"), "cov_true": m.get("coverage_ratio_actual"),
        "sim_s": m.get("duration_s"), "wall_s": wall, "cpu_s": cpu,
        "x_real": (m.get("duration_s") or 0.0) / wall if wall else None,
        "x_real_cpu": (m.get("duration_s") or 0.0) / cpu if cpu else None,
        "rss_growth_mb": rss_mb() - rss0, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "stop": result.stop_reason, **counts,
    }


def ate_from_first_scan(tr: np.ndarray, t1: float) -> float:
    """ATE RMSE of the recorded trajectory (rows t, true x y theta, estimated x y theta) once the
    estimate is moved rigidly so that its pose at the first scan (time ``t1``) is the true one:
    the odometry between the start and the first scan sets the estimate's frame (a heading error
    there rotates the whole run about the start), and no SLAM can observe it from its data."""
    k = min(int(np.searchsorted(tr[:, 0], t1 - 1e-9)), len(tr) - 1)
    d = float(tr[k, 3] - tr[k, 6])
    c, s = np.cos(d), np.sin(d)
    rel = tr[:, 4:6] - tr[k, 4:6]
    est = np.column_stack((c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1])) + tr[k, 1:3]
    return float(np.sqrt(np.mean(np.sum((est - tr[:, 1:3]) ** 2, axis=1))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", action="append", choices=PLUGINS)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="PLUGIN.KEY=VALUE")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-sim-time", type=float, default=3600.0)
    ap.add_argument("--figure", type=Path, help="draw the floor here (PNG) and exit")
    ap.add_argument("--out", type=Path, help="keep each run's outputs (figures too) in OUT/PLUGIN")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--options", default="{}", help=argparse.SUPPRESS)
    ap.add_argument("--json", type=Path, help="append the rows here (JSON lines)")
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, json.loads(args.options), args.seed, args.max_sim_time, args.out)))
        return
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        floor = corridor_floor(seed=args.seed)
        fig, ax = plt.subplots(figsize=(12, 8))
        for ring in (floor.exterior, *floor.interiors):
            ax.plot(*ring.xy, "k-", lw=0.8)
        ax.set_aspect("equal")
        fig.savefig(args.figure, dpi=90)
        return
    opts: dict[str, dict] = {p: {} for p in PLUGINS}
    for s in args.sets:
        key, _, value = s.partition("=")
        plugin, _, k = key.partition(".")
        opts.setdefault(plugin, {})[k] = json.loads(value) if value[:1] in "[{0123456789-tfn" else value
    cols = ["slam", "route_m", "ate_m", "ate_first_scan_m", "loop_m", "cov_true", "sim_s", "wall_s", "cpu_s", "x_real",
            "x_real_cpu", "rss_growth_mb", "peak_mb", "loop_closures_accepted", "loop_closures_rejected"]
    print(" | ".join(cols) + " | stop")
    for name in args.only or PLUGINS:
        cmd = [sys.executable, __file__, "--worker", name, "--options", json.dumps(opts.get(name, {})),
               "--seed", str(args.seed), "--max-sim-time", str(args.max_sim_time)]
        if args.out is not None:
            cmd += ["--out", str(args.out.resolve())]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
        if proc.returncode != 0:
            print(f"{name} | error: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}")
            continue
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        print(" | ".join(_fmt(row.get(c)) for c in cols) + f" | {row.get('stop', '')}", flush=True)
        if args.json:
            with open(args.json, "a", encoding="utf-8") as f:
                f.write(json.dumps(row) + "\n")


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


if __name__ == "__main__":
    main()
