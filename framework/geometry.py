"""Pure geometry helpers used by the core and offered to plugins."""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon


def ring_coords(poly: Polygon) -> np.ndarray:
    """The outer ring's vertices (n, 2), without the closing repeat."""
    return np.asarray(poly.exterior.coords, dtype=float)[:-1]


def is_convex(poly: Polygon, tol: float = 1e-9) -> bool:
    """True for a hole-free polygon with no reflex vertex (collinear vertices allowed)."""
    if poly.interiors:
        return False
    p = ring_coords(poly)
    if len(p) < 3:
        return False
    d1 = np.roll(p, -1, axis=0) - p
    d2 = np.roll(d1, -1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    scale = np.abs(d1).max() ** 2
    s = 1.0 if poly.exterior.is_ccw else -1.0
    return bool(np.all(s * cross >= -tol * scale))


def edge_directions(points: np.ndarray, nxt: np.ndarray, max_candidates: int | None = None) -> list[float]:
    """The directions (radians in [0, pi)) of the edges ``points[i] -> points[nxt[i]]``, the
    longest total edge length first (ties in edge order): a polygon's candidate sweep directions,
    since a wall is best swept along. At most ``max_candidates`` of them."""
    d = points[nxt] - points
    length = np.hypot(d[:, 0], d[:, 1])
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]), math.pi)
    ang[ang >= math.pi - 1e-12] = 0.0
    key = np.round(ang / 1e-9).astype(np.int64)
    uniq, inv = np.unique(key, return_inverse=True)
    inv = inv.ravel()
    total = np.bincount(inv, weights=length)
    rep = np.zeros(len(uniq))
    rep[inv] = ang
    order = np.argsort(-total, kind="stable")
    return [float(rep[i]) for i in (order if max_candidates is None else order[:max_candidates])]


def msa_direction(poly: Polygon) -> tuple[float, float]:
    """(width, angle) of the Minimum-Sum-of-Altitudes sweep direction (paper Eq. 3).

    For each edge of the convex hull, the span is the largest distance of any vertex from the
    edge's line; the MSA direction is the edge with the smallest span. Rotating calipers make
    this O(n) over the hull. ``angle`` is the edge's direction in radians (sweep lines run
    parallel to it), ``width`` the span across it.
    """
    hull = poly.convex_hull
    if not isinstance(hull, Polygon) or hull.area == 0:
        coords = np.asarray(hull.coords if hasattr(hull, "coords") else [(0, 0)])
        if len(coords) >= 2:
            d = coords[-1] - coords[0]
            return 0.0, math.atan2(d[1], d[0])
        return 0.0, 0.0
    p = ring_coords(shapely.geometry.polygon.orient(hull, 1.0))
    n = len(p)
    best_w, best_a = math.inf, 0.0
    j = 1  # the antipodal vertex only moves forward: O(n) over all edges
    for i in range(n):
        a, e = p[i], p[(i + 1) % n] - p[i]
        le = math.hypot(e[0], e[1])
        if le == 0:
            continue
        steps = 0
        while steps < n and _span(p, a, e, le, j + 1) >= _span(p, a, e, le, j) - 1e-15 * le:
            j += 1
            steps += 1
        w = _span(p, a, e, le, j)
        if w < best_w - 1e-12:
            best_w, best_a = w, math.atan2(e[1], e[0])
    return float(best_w), float(best_a)


def _span(p: np.ndarray, a: np.ndarray, e: np.ndarray, le: float, k: int) -> float:
    """Distance of vertex ``k`` (mod n) from the line through ``a`` along ``e``."""
    q = p[k % len(p)] - a
    return (e[0] * q[1] - e[1] * q[0]) / le


def rotate_points(p: np.ndarray, angle: float) -> np.ndarray:
    """Points (n, 2) rotated counter-clockwise by ``angle`` radians about the origin."""
    c, s = math.cos(angle), math.sin(angle)
    return p @ np.array([[c, s], [-s, c]])


def dedupe(path: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """``path`` without consecutive points less than ``tol`` apart (repeats)."""
    keep = np.ones(len(path), bool)
    keep[1:] = np.linalg.norm(np.diff(path, axis=0), axis=1) > tol
    return path[keep]


def polyline_length(p: np.ndarray) -> float:
    p = np.asarray(p, dtype=float)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def polyline_from(p: np.ndarray, s: float) -> np.ndarray:
    """The part of polyline ``p`` from arc length ``s`` on (its point there first); the last
    point alone where ``s`` is past its end, all of it where ``s`` <= 0."""
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    if len(p) < 2 or s <= 0:
        return p.copy()
    cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))))
    if s >= cum[-1]:
        return p[-1:].copy()
    i = int(np.searchsorted(cum, s, side="right"))  # s lies on the edge p[i-1] -> p[i]
    t = (s - cum[i - 1]) / max(cum[i] - cum[i - 1], 1e-300)
    head = p[i - 1] + t * (p[i] - p[i - 1])
    rest = p[i:]
    return np.vstack([head, rest[1:]]) if np.allclose(head, rest[0], rtol=0, atol=1e-12) else np.vstack([head, rest])


def segment_inside(area, a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    """True when the segment a-b lies in ``area`` (a prepared geometry helps)."""
    if np.allclose(a, b):
        return bool(area.buffer(tol).covers(shapely.Point(a))) if tol else bool(area.covers(shapely.Point(a)))
    return bool(area.covers(LineString([a, b])))


def _heading_steps(p: np.ndarray) -> np.ndarray:
    """The absolute heading change (radians) at each interior vertex of a polyline, zero-length
    steps dropped."""
    p = np.asarray(p, dtype=float)
    if len(p) < 3:
        return np.zeros(0)
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9]
    if len(d) < 2:
        return np.zeros(0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)


def heading_changes(p: np.ndarray, threshold_deg: float = 10.0) -> int:
    """How many vertices of a polyline turn by more than ``threshold_deg``."""
    return int(np.sum(_heading_steps(p) > math.radians(threshold_deg)))


def turning(p: np.ndarray, sharp_deg: float = 35.0) -> tuple[int, float]:
    """(vertices turning by more than ``sharp_deg``, total heading change in radians) of a
    polyline: the corners a differential-drive robot stops and turns in place at, and how far
    it turns in all (a spur out and back adds two half turns for a few centimetres of path)."""
    dh = _heading_steps(p)
    return int(np.sum(dh > math.radians(sharp_deg))), float(dh.sum())


def partition_mismatch(area: Polygon, cells, rel_tol: float = 1e-9) -> float:
    """The area (m^2) of the symmetric difference between the cells' union and ``area``.

    GEOS's floating-point overlay can drop a hole from the union of many cells that meet around
    it (a hole no cell covers can vanish from a union of many monotone cells), so a
    mismatch above ``rel_tol`` of the area is measured again with snap rounding on a grid of
    1e-11 of the area's extent, which is robust; the smaller of the two is returned.
    """
    cells = list(cells)
    diff = float(shapely.union_all(cells).symmetric_difference(area).area)
    if diff <= rel_tol * area.area:
        return diff
    x0, y0, x1, y1 = area.bounds
    grid = 1e-11 * max(x1 - x0, y1 - y0, abs(x0), abs(y0), abs(x1), abs(y1))
    snapped = shapely.union_all(cells, grid_size=grid)
    return min(diff, float(snapped.symmetric_difference(area).area))


_OVERLAYS = {"intersection": shapely.intersection, "difference": shapely.difference,
             "union": shapely.union, "symmetric_difference": shapely.symmetric_difference}


def overlay(a, b, how: str):
    """``a`` ``how`` ``b`` ("intersection", "difference", "union", "symmetric_difference"); where
    GEOS's floating-point overlay fails on near-coincident edges (a TopologyException), once more
    on the inputs made valid, with snap-rounding on a grid a billionth of their extent (OverlayNG's
    robust mode), which moves no vertex by more than that."""
    op = _OVERLAYS[how]
    try:
        return op(a, b)
    except shapely.errors.GEOSException:
        # an input a buffer left invalid (a zero-length edge, a ring touching itself) is repaired
        a, b = (g if g.is_valid else _repaired(g) for g in (a, b))
        bounds = np.array([a.bounds, b.bounds], float)
        span = float(np.nanmax(np.abs(bounds))) if np.isfinite(bounds).any() else 1.0
        return op(a, b, grid_size=max(span, 1.0) * 1e-9)


def _repaired(g):
    """``g`` made valid, keeping its dimension: a polygon's collapsed slivers are dropped, not
    kept as lines (an overlay refuses mixed dimensions)."""
    fixed = shapely.make_valid(g)
    if g.geom_type not in ("Polygon", "MultiPolygon"):
        return fixed
    return shapely.union_all([p for p in shapely.get_parts(fixed) if p.geom_type in ("Polygon", "MultiPolygon")])


def nearest_inside(poly: Polygon, p: np.ndarray, inset: float = 1e-6) -> np.ndarray:
    """``p`` if ``poly`` covers it, else its nearest point of ``poly`` shrunk by ``inset`` (a hair
    inside, so that a link from there starts inside), or of ``poly`` where that shrinks to nothing."""
    import shapely
    from shapely.geometry import Point
    from shapely.ops import nearest_points

    pt = Point(p)
    if poly.covers(pt):
        return np.asarray(p, dtype=float)
    # only the polygon round ``p`` is shrunk (a floor's whole outline costs a tenth of a second):
    # its nearest point lies within d + inset of p, the clip's own edges 2 d + 10 inset away
    d = float(poly.distance(pt))
    r = 2.0 * d + 10.0 * inset + 1e-9 * max(1.0, abs(float(p[0])), abs(float(p[1])))
    rect = (float(p[0]) - r, float(p[1]) - r, float(p[0]) + r, float(p[1]) + r)
    try:
        local = shapely.clip_by_rect(poly, *rect)
    except shapely.errors.GEOSException:
        local = shapely.intersection(poly, shapely.box(*rect))
    inner = local.buffer(-inset) if not local.is_empty else local
    _, q = nearest_points(pt, inner if not inner.is_empty else poly)
    return np.array([q.x, q.y])


def project_onto_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, q): the parameter in [0, 1] along segment a-b and the point there nearest to ``p``
    (arrays broadcasting to (..., 2)); a zero-length segment projects onto its point."""
    d = b - a
    t = np.clip(((p - a) * d).sum(axis=-1) / np.maximum((d * d).sum(axis=-1), 1e-300), 0.0, 1.0)
    return t, a + t[..., None] * d


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The distance from ``p`` to segment a-b (arrays broadcasting to (..., 2))."""
    return np.linalg.norm(p - project_onto_segments(p, a, b)[1], axis=-1)


#: a ring counts as monotone across a sweep direction up to jags this deep, in swath widths:
#: the boustrophedon pattern and BCD's merge of monotone cells agree on it
MONOTONE_JAG = 0.05


def reversals(values: np.ndarray, tol: float = 0.0) -> int:
    """How many times a cyclic sequence turns back by more than ``tol`` (hysteresis: a jag of at
    most ``tol`` is not a turn): 2 for a ring monotone across the lines this measures against."""
    v = np.asarray(values, dtype=float)
    if len(v) < 3:
        return 0
    eps = max(tol, 1e-9 * max(float(np.ptp(v)), 1e-300))
    v = np.roll(v, -int(np.argmin(v))).tolist() + [float(v.min())]
    count, up, ext = 0, True, v[0]
    for x in v[1:]:
        if up:
            if x > ext:
                ext = x
            elif x < ext - eps:
                count, up, ext = count + 1, False, x
        elif x < ext:
            ext = x
        elif x > ext + eps:
            count, up, ext = count + 1, True, x
    return count + (0 if up else 1)
