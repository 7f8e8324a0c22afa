"""Generated families of areas for the planner's property tests and ``benchmarks/bench_floors.py``.

Each family is a function ``(rng) -> (polygon, width, radius)`` drawing one area from a
:class:`numpy.random.Generator`: random star polygons with holes, rotated / translated / scaled
copies of them, slivers, near-collinear and duplicate vertices, and areas smaller than the swath.
Pure functions: the same seed gives the same area.
"""

from __future__ import annotations

import math

import numpy as np
from shapely import affinity
from shapely.geometry import Polygon, box


def star(rng: np.random.Generator, n: int, r_lo: float, r_hi: float, n_holes: int = 0,
         hole_r: float = 0.8) -> Polygon:
    """A star polygon of ``n`` vertices at radii in [r_lo, r_hi] about the origin, with up to
    ``n_holes`` small square holes near the middle (those that fit without touching)."""
    ang = np.sort(rng.uniform(0, 2 * math.pi, n))
    ang += np.arange(n) * 1e-9  # distinct angles
    rad = rng.uniform(r_lo, r_hi, n)
    outer = Polygon(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    holes: list[Polygon] = []
    for _ in range(n_holes * 4):
        if len(holes) >= n_holes:
            break
        c = rng.uniform(-0.4 * r_lo, 0.4 * r_lo, 2)
        h = affinity.rotate(box(c[0] - hole_r, c[1] - hole_r, c[0] + hole_r, c[1] + hole_r), rng.uniform(0, 90))
        if outer.buffer(-1.0).contains(h) and all(h.distance(o) > 1.0 for o in holes):
            holes.append(h)
    return Polygon(outer.exterior.coords, [h.exterior.coords for h in holes])


def fam_star(rng: np.random.Generator) -> tuple[Polygon, float, float]:
    """Random star polygons with two small holes: 12-60 vertices, radii 3-10 m."""
    n = int(rng.integers(12, 61))
    return star(rng, n, 3.0, 10.0, 2), 0.5, float(rng.choice([0.0, 0.17]))


def fam_transformed(rng: np.random.Generator) -> tuple[Polygon, float, float]:
    """A star rotated, scaled (0.5-3x, the swath with it) and translated up to UTM-sized offsets."""
    poly, width, radius = fam_star(rng)
    s = float(rng.uniform(0.5, 3.0))
    poly = affinity.scale(affinity.rotate(poly, float(rng.uniform(0, 360)), origin=(0, 0)), s, s, origin=(0, 0))
    off = rng.choice([0.0, 1e3, 5e5]) * np.array([1.0, 10.0])
    return affinity.translate(poly, *off), width * s, radius * s


def fam_sliver(rng: np.random.Generator) -> tuple[Polygon, float, float]:
    """A room with a sliver: a spike or a corridor thinner than the swath off one side."""
    w, h = rng.uniform(2.0, 8.0, 2)
    t = float(rng.uniform(0.01, 0.45))
    x = float(rng.uniform(0.3, w - 0.3 - t))
    spike = float(rng.uniform(0.5, 3.0))
    pts = [(0, 0), (w, 0), (w, h), (x + t, h), (x + t / 2 if rng.random() < 0.5 else x + t, h + spike),
           (x, h + spike) if rng.random() < 0.5 else (x + t / 2, h + spike), (x, h), (0, h)]
    poly = Polygon(pts)
    if not poly.is_valid:
        poly = Polygon([(0, 0), (w, 0), (w, h), (x + t, h), (x + t, h + spike), (x, h + spike), (x, h), (0, h)])
    return poly, 0.5, 0.17


def fam_near_collinear(rng: np.random.Generator) -> tuple[Polygon, float, float]:
    """A rectangle whose sides carry many near-collinear (jitter up to a centimetre) and duplicate vertices."""
    w, h = rng.uniform(2.0, 10.0, 2)
    k = int(rng.integers(3, 15))
    jit = float(rng.uniform(0.0, 0.01))
    sides = [np.column_stack([np.linspace(0, w, k, endpoint=False), rng.uniform(-jit, jit, k)]),
             np.column_stack([w + rng.uniform(-jit, jit, k), np.linspace(0, h, k, endpoint=False)]),
             np.column_stack([np.linspace(w, 0, k, endpoint=False), h + rng.uniform(-jit, jit, k)]),
             np.column_stack([rng.uniform(-jit, jit, k), np.linspace(h, 0, k, endpoint=False)])]
    pts = np.vstack(sides)
    dup = rng.integers(0, len(pts), 3)
    pts = np.insert(pts, dup, pts[dup], axis=0)  # duplicate vertices
    poly = Polygon(pts)
    if not poly.is_valid:
        poly = box(0, 0, w, h)
    return poly, 0.5, 0.17


def fam_tiny(rng: np.random.Generator) -> tuple[Polygon, float, float]:
    """Areas about the swath's size or smaller: squares, triangles and thin rectangles 0.05-0.8 m."""
    a, b = rng.uniform(0.05, 0.8, 2)
    kind = int(rng.integers(0, 3))
    if kind == 0:
        poly = box(0, 0, a, a)
    elif kind == 1:
        poly = Polygon([(0, 0), (a, 0), (a * rng.uniform(0, 1), b)])
    else:
        poly = box(0, 0, a, b / 8)
    poly = affinity.rotate(poly, float(rng.uniform(0, 360)))
    return poly, 0.5, float(rng.choice([0.0, 0.05, 0.17]))


FAMILIES = {
    "star_holes": fam_star,
    "transformed": fam_transformed,
    "sliver": fam_sliver,
    "near_collinear": fam_near_collinear,
    "tiny": fam_tiny,
}


#: metres per cell of the generated occupancy-grid floors
FLOOR_RESOLUTION = 0.05


def office_floor(rng: np.random.Generator) -> np.ndarray:
    """A map_server-style occupancy grid of an office floor (254 free, 0 occupied, top row
    first, :data:`FLOOR_RESOLUTION` m per cell): a corridor 1.2-2.2 m wide with two to five rooms
    above and below it, each behind a 0.8-1.1 m door; walls 0.1-0.2 m thick and jagged by a cell
    here and there; in the rooms a few desks and cabinets (0.4-1.5 m, obstacles that make cells)
    and one- to three-cell specks (table legs, noise, under ``min_hole_area``)."""
    c = FLOOR_RESOLUTION
    n_up, n_down = int(rng.integers(1, 4)), int(rng.integers(1, 3))
    widths_up = rng.uniform(2.5, 5.0, n_up)
    widths_down = rng.uniform(2.5, 5.0, n_down)
    wall = int(round(rng.uniform(0.1, 0.2) / c))
    length = max(widths_up.sum(), widths_down.sum()) + wall * c * 6
    corridor = rng.uniform(1.2, 2.2)
    depth_up, depth_down = rng.uniform(2.5, 4.5), rng.uniform(2.5, 4.5)
    h = int(round((depth_up + depth_down + corridor) / c)) + 4 * wall
    w = int(round(length / c)) + 2 * wall
    px = np.zeros((h, w), np.uint8)
    y_cor = wall + int(round(depth_up / c)) + wall  # the corridor's top row
    y_cor_end = y_cor + int(round(corridor / c))
    px[y_cor:y_cor_end, wall:w - wall] = 254
    rooms = []
    for widths, top in ((widths_up, True), (widths_down, False)):
        x = wall
        for rw in widths:
            x1 = min(x + int(round(rw / c)), w - wall)
            y0, y1 = (wall, y_cor - wall) if top else (y_cor_end + wall, h - wall)
            px[y0:y1, x:x1] = 254
            door = int(round(rng.uniform(0.8, 1.1) / c))
            dx = int(rng.integers(x + 2, max(x + 3, x1 - door - 2)))
            if top:
                px[y1:y_cor, dx:dx + door] = 254
            else:
                px[y_cor_end:y0, dx:dx + door] = 254
            rooms.append((y0, y1, x, x1, top))
            x = x1 + wall
    for y0, y1, x0, x1, _ in rooms:
        for _ in range(int(rng.integers(0, 3))):  # desks and cabinets, off the walls
            bh, bw = (int(round(rng.uniform(0.4, 1.5) / c)) for _ in range(2))
            if y1 - y0 - bh > 24 and x1 - x0 - bw > 24:
                by, bx = int(rng.integers(y0 + 12, y1 - bh - 12)), int(rng.integers(x0 + 12, x1 - bw - 12))
                px[by:by + bh, bx:bx + bw] = 0
        for _ in range(int(rng.integers(0, 6))):  # specks
            s = int(rng.integers(1, 4))
            by, bx = int(rng.integers(y0 + 8, y1 - 8)), int(rng.integers(x0 + 8, x1 - 8))
            px[by:by + s, bx:bx + s] = 0
    free = px == 254
    edges = np.argwhere(free & ~np.roll(free, 1, axis=0) | free & ~np.roll(free, -1, axis=0)
                        | free & ~np.roll(free, 1, axis=1) | free & ~np.roll(free, -1, axis=1))
    for y, x in edges[rng.random(len(edges)) < 0.03]:  # jags: a wall cell here and there
        px[y, x] = 0
    return px


def write_floor_map(folder, pixels: np.ndarray, resolution: float = FLOOR_RESOLUTION):
    """A generated floor as a map_server map in ``folder`` (floor.pgm and floor.yaml, origin at
    0, 0): the YAML's path."""
    from pathlib import Path

    import yaml
    from PIL import Image

    Image.fromarray(pixels).save(Path(folder) / "floor.pgm")
    path = Path(folder) / "floor.yaml"
    path.write_text(yaml.safe_dump({"image": "floor.pgm", "resolution": resolution, "origin": [0.0, 0.0, 0.0],
                                    "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}))
    return path


#: families of generated occupancy-grid floors: ``(rng) -> pixels``, planned from a map file
MAP_FAMILIES = {"office_floors": office_floor}
