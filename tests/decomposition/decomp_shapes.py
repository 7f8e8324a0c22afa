"""Areas for the decomposition tests and benchmark: fixed shapes, seeded random polygons, the real data.

Imported by ``tests/decomposition/test_*.py`` and by ``benchmarks/bench_decomposition.py``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from shapely import affinity
from shapely.geometry import Polygon, box

REPO = Path(__file__).resolve().parents[2]
AREAS_DIR = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "areas"


def _room_with_pillars() -> Polygon:
    holes = [box(3 + 5 * i, 3 + 5 * j, 4 + 5 * i, 4 + 5 * j).exterior.coords for i in range(3) for j in range(2)]
    return Polygon(box(0, 0, 17, 12).exterior.coords, holes)


#: areas whose narrowest passage is at least 1 m: the coverage bar applies at widths <= 1 m
WIDE_AREAS: dict[str, Polygon] = {
    "rectangle_20x10": box(0, 0, 20, 10),
    "l_shape": Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)]),
    "demo": Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)], [[(2, 1), (3, 1), (3, 2), (2, 2)]]),
    "u_shape": Polygon([(0, 0), (15, 0), (15, 10), (11, 10), (11, 4), (4, 4), (4, 10), (0, 10)]),
    "room_two_holes": Polygon(box(0, 0, 20, 14).exterior.coords, [
        box(3, 3, 7, 6).exterior.coords, box(11, 6, 16, 11).exterior.coords]),
    "room_pillars": _room_with_pillars(),
    "rotated_l": affinity.rotate(Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)]), 27.0, origin=(0, 0)),
    "hexagon_hole": Polygon(
        [(10 * math.cos(k * math.pi / 3), 10 * math.sin(k * math.pi / 3)) for k in range(6)],
        [[(2 * math.cos(k * math.pi / 3 + 0.3), 2 * math.sin(k * math.pi / 3 + 0.3)) for k in range(6)][::-1]],
    ),
    "trapezoid_room": Polygon([(0, 0), (18, 0), (14, 9), (3, 11)], [[(6, 3), (9, 3), (8, 6)]]),
}

#: degenerate inputs: vertical edges, collinear runs, many vertices at one x, slivers, touching holes
DEGENERATE_AREAS: dict[str, Polygon] = {
    "collinear_square": Polygon([(0, 0), (5, 0), (10, 0), (10, 5), (10, 10), (5, 10), (0, 10), (0, 5)]),
    "comb": Polygon(
        [(0, 0), (13, 0), (13, 6)]
        + [p for k in range(6, 0, -1) for p in ((2 * k, 6), (2 * k, 2), (2 * k - 1, 2), (2 * k - 1, 6))]
        + [(0, 6)]
    ),
    "same_x_holes": Polygon(box(0, 0, 10, 10).exterior.coords, [
        box(2, 1, 4, 3).exterior.coords, box(2, 5, 4, 7).exterior.coords, box(6, 1, 8, 9).exterior.coords]),
    "staircase": Polygon([(0, 0), (8, 0), (8, 2), (6, 2), (6, 4), (4, 4), (4, 6), (2, 6), (2, 8), (0, 8)]),
    "sliver_spike": Polygon([(0, 0), (10, 0), (10, 5), (5, 5.000001), (5, 9), (4.999999, 5.000001), (0, 5)]),
    "hole_touching_hole": Polygon(box(0, 0, 10, 10).exterior.coords, [
        [(2, 2), (5, 2), (5, 5), (2, 5)], [(5, 5), (8, 5), (8, 8), (5, 8)]]),
    "diamond_holes": Polygon(box(0, 0, 10, 10).exterior.coords, [
        [(3, 5), (5, 3), (7, 5), (5, 7)], [(1, 1), (2, 1.5), (1, 2)]]),
    "tiny_scale": affinity.scale(Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)]), 1e-3, 1e-3, origin=(0, 0)),
    "far_from_origin": affinity.translate(
        Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)], [[(2, 1), (3, 1), (3, 2), (2, 2)]]), 4.5e5, 5.4e6),
}


def random_area(n: int, n_holes: int = 0, seed: int = 0, radius: float = 50.0) -> Polygon:
    """A seeded star-shaped polygon with ``n`` outer vertices (smooth low-frequency outline plus
    jitter) and ``n_holes`` separate 6-9-gon holes, each at least 2 m from the rest."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 2 * math.pi, n))
    k = np.arange(2, 6)
    amp = rng.uniform(0.03, 0.12, len(k))
    ph = rng.uniform(0, 2 * math.pi, len(k))
    r = radius * (1 + (amp[None, :] * np.cos(k[None, :] * t[:, None] + ph[None, :])).sum(axis=1))
    r += rng.normal(0.0, 0.01 * radius * min(1.0, 30.0 / n), n)
    outer = Polygon(np.column_stack((r * np.cos(t), r * np.sin(t))))
    holes: list[Polygon] = []
    inner = outer.buffer(-2.0)
    tries = 0
    while len(holes) < n_holes and tries < 5000:
        tries += 1
        m = int(rng.integers(6, 10))
        hr = rng.uniform(1.0, 0.35 * radius / max(1.0, math.sqrt(n_holes)))
        c = rng.uniform(-radius, radius, 2)
        a = np.sort(rng.uniform(0, 2 * math.pi, m))
        hp = Polygon(np.column_stack((c[0] + hr * np.cos(a) * rng.uniform(0.6, 1, m), c[1] + hr * np.sin(a) * rng.uniform(0.6, 1, m))))
        if not hp.is_valid or hp.area < 0.5 or not inner.contains(hp):
            continue
        if any(hp.distance(h) < 2.0 for h in holes):
            continue
        holes.append(hp)
    poly = Polygon(outer.exterior.coords, [h.exterior.coords for h in holes])
    assert poly.is_valid, "random_area made an invalid polygon"
    return poly


def real_areas(tolerance: float = 0.1) -> list[tuple[str, Polygon]]:
    """Every feature of every GeoJSON in the shared areas folder, prepared as the planner does
    (normalise + Douglas-Peucker ``tolerance``); [] when the folder is absent."""
    from covplan.area import geojson_features, normalise, simplify

    out = []
    if not AREAS_DIR.is_dir():
        return out
    for f in sorted(AREAS_DIR.glob("*.geojson")):
        for fid, poly in geojson_features(f.read_text(encoding="utf-8"), f):
            out.append((f"{f.stem}:{fid}", simplify(normalise(poly), tolerance)))
    return out


def width_for(area: Polygon) -> float:
    """The benchmark's coverage width: max(0.5 m, sqrt(area) / 40)."""
    return max(0.5, math.sqrt(area.area) / 40.0)
