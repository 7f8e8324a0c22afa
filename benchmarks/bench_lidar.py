"""LiDAR ray casting speed: scans/s of 360 beams against a 100-edge world (target >= 2,000).

Run: ``.venv/bin/python benchmarks/bench_lidar.py [--scans N]``. Prints the angular-culling
caster used by the simulator (``ray_cast``), the dense beams x edges reference and the whole
``SimulatedRobot.scan_at`` (noise and dropouts included, 360 beams).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from shapely.geometry import Polygon

from covplan.types import Pose2D
from covplan_plugins.robots.simulated import (
    SimulatedParams,
    SimulatedRobot,
    ray_cast,
    ray_cast_dense,
    world_edges,
)

TARGET = 2000.0


def world_100_edges() -> Polygon:
    """A star-ish room (80 outer edges) with 5 square pillars (20 edges): 100 edges."""
    a = np.linspace(0, 2 * math.pi, 80, endpoint=False)
    r = 5.0 + 0.6 * np.sin(7 * a)
    outer = np.column_stack((r * np.cos(a), r * np.sin(a)))
    holes = []
    for cx, cy in [(-2, -2), (2, -2), (2, 2), (-2, 2), (0, 3)]:
        holes.append([(cx - 0.3, cy - 0.3), (cx - 0.3, cy + 0.3), (cx + 0.3, cy + 0.3), (cx + 0.3, cy - 0.3)])
    return Polygon(outer, holes)


def rate(fn, poses: np.ndarray) -> float:
    for p in poses[:20]:
        fn(p)
    t = time.perf_counter()
    for p in poses:
        fn(p)
    return len(poses) / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=3000)
    args = ap.parse_args()
    world = world_100_edges()
    edges = world_edges(world)
    assert len(edges) == 100, len(edges)
    rng = np.random.default_rng(0)
    poses = []
    while len(poses) < args.scans:
        x, y = rng.uniform(-4, 4, 2)
        if world.buffer(-0.2).contains(Polygon([(x, y), (x + 1e-3, y), (x, y + 1e-3)])):
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    poses = np.array(poses)
    beams = -math.pi + np.arange(360) * (2 * math.pi / 360)
    culled = rate(lambda p: ray_cast(edges, p[0], p[1], beams + p[2], 6.0), poses)
    dense = rate(lambda p: ray_cast_dense(edges, p[0], p[1], beams + p[2], 6.0), poses[: max(200, args.scans // 5)])
    robot = SimulatedRobot(SimulatedParams(beams=360))
    robot.configure(world, Pose2D(0.0, 0.0, 0.0), 0)
    full = rate(lambda p: robot.scan_at(p), poses)
    print("360 beams x 100 edges, 6 m max range")
    print(f"  ray_cast (angular culling) : {culled:8.0f} scans/s  {'OK' if culled >= TARGET else 'BELOW'} target {TARGET:.0f}")
    print(f"  ray_cast_dense (reference) : {dense:8.0f} scans/s")
    print(f"  SimulatedRobot.scan_at     : {full:8.0f} scans/s  (noise + dropouts)")


if __name__ == "__main__":
    main()
