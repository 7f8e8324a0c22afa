"""Far coordinates: random star polygons (with a hole half the time) planned at the origin and at
UTM-like offsets (x 166-834 km, y 1000-9300 km, not round numbers), default mission.

Prints per family the share of areas whose route runs outside the area it was given (by more
than 1 mm) and the worst such length, at the origin and far away, and the largest difference of
the far route from the origin route shifted (where the two have the same vertices).
Run on demand (a minute): ``.venv/bin/python benchmarks/bench_frames.py [--n 30] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np
from shapely.geometry import LineString, Polygon

from covplan.mission import load_mission
from covplan.planner import plan_mission


def star(rng: np.random.Generator) -> tuple[np.ndarray, list[np.ndarray]]:
    n = int(rng.integers(6, 30))
    t = 2 * math.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n
    r = rng.uniform(4.0, 12.0, n)
    ring = np.column_stack((np.cos(t), np.sin(t))) * r[:, None]
    holes = [np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * rng.uniform(0.5, 1.5)] if rng.random() < 0.5 else []
    return ring, holes


def route_in_caller_frame(plan, out: Path) -> np.ndarray:
    """The route as written to path.geojson (the caller's frame), whatever the version."""
    from covplan.outputs import write_plan_outputs

    write_plan_outputs(out, plan, {"name": "bench"})
    doc = json.loads((out / "path.geojson").read_text())
    f = next(f for f in doc["features"] if f["properties"]["role"] == "path")
    return np.asarray(f["geometry"]["coordinates"], float)


def plan(ring, holes, out: Path) -> np.ndarray:
    m = load_mission({"name": "bench", "seed": 1, "area": {"polygon": ring.tolist(),
                      "holes": [h.tolist() for h in holes]}, "start": ring[0].tolist()})
    return route_in_caller_frame(plan_mission(m), out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = {"origin": [], "far": []}
    diffs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.n):
            ring, holes = star(rng)
            off = np.array([rng.uniform(166_000, 834_000), rng.uniform(1_000_000, 9_300_000)])
            base = plan(ring, holes, Path(tmp) / f"o{i}")
            far_ring, far_holes = ring + off, [h + off for h in holes]
            far = plan(far_ring, far_holes, Path(tmp) / f"f{i}")
            rows["origin"].append(LineString(base).difference(Polygon(ring, holes)).length)
            rows["far"].append(LineString(far).difference(Polygon(far_ring, far_holes)).length)
            if far.shape == base.shape:
                diffs.append(float(np.abs(far - off - base).max()))
    print(f"{args.n} random stars (6-30 vertices, radii 4-12 m, a hole in half), default mission")
    for k, v in rows.items():
        v = np.asarray(v)
        bad = v > 1e-3
        print(f"  {k:>6}: route outside the given area in {bad.sum()}/{len(v)} ({100 * bad.mean():.0f} %), "
              f"worst {v.max():.3f} m, total {v.sum():.3f} m")
    if diffs:
        print(f"  far route - offset vs origin route: {len(diffs)}/{args.n} with the same vertices, "
              f"max difference {max(diffs):.3g} m")


if __name__ == "__main__":
    main()
