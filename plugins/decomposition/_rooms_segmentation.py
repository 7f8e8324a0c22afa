"""Room segmentation of a free-space polygon, and the pure geometry a room-wise plan needs.

:func:`segment_rooms` splits the area at its doors: the distance transform of a raster of the
free space, thresholded at half a door's width, leaves one seed per room and corridor (a door
narrower than that closes between them); a watershed over the inverted distance grows the seeds
back, so that two rooms meet where the free space is narrowest between them (the door). The
labels' boundaries are straightened (Douglas-Peucker on each boundary chain) and the area is cut
along them, so that the rooms partition the exact area: the raster only decides where to cut.

:func:`regularise` and :func:`dominant_direction` give the outline a decomposition should cut
(wall jags, specks and door frames smoothed away) and the direction of a room's walls;
:func:`order_rooms` orders rooms once over their door graph (exact for few, 2-opt/Or-opt for many).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import Point, Polygon

from covplan.geometry import overlay

__all__ = [
    "RoomSegmentation",
    "dominant_direction",
    "geodesic_distances",
    "order_rooms",
    "path_cost",
    "polygon_parts",
    "reassign_fragments",
    "regularise",
    "room_distances",
    "room_of",
    "segment_rooms",
]


@dataclass
class RoomSegmentation:
    """Rooms (polygons partitioning the area) and their doors.

    ``doors[(a, b)]`` (``a < b``) is ``(midpoint (2,), width in metres)`` of the boundary two
    adjacent rooms share in the free space.
    """

    rooms: list[Polygon]
    doors: dict[tuple[int, int], tuple[np.ndarray, float]] = field(default_factory=dict)

    def neighbours(self, i: int) -> list[int]:
        return sorted({b if a == i else a for a, b in self.doors if i in (a, b)})


def polygon_parts(geom) -> list[Polygon]:
    """The non-empty polygons of any shapely geometry (collections and multi-parts flattened)."""
    if geom is None or geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    out: list[Polygon] = []
    for g in getattr(geom, "geoms", []):
        out.extend(polygon_parts(g))
    return out


def _rasterise(area: Polygon, res: float) -> tuple[np.ndarray, tuple[float, float]]:
    """Free mask (rows = y upward) of the pixels whose centres lie in ``area``, and the grid's
    lower-left corner; one pixel of margin all round."""
    x0, y0, x1, y1 = area.bounds
    ox, oy = x0 - res, y0 - res
    w = int(math.ceil((x1 - ox) / res)) + 1
    h = int(math.ceil((y1 - oy) / res)) + 1
    xs = ox + (np.arange(w) + 0.5) * res
    ys = oy + (np.arange(h) + 0.5) * res
    shapely.prepare(area)
    gx, gy = np.meshgrid(xs, ys)
    return shapely.contains_xy(area, gx, gy), (ox, oy)


def _seeds(dist: np.ndarray, res: float, door_width: float, max_door_width: float) -> tuple[np.ndarray, int]:
    """Room seeds: the pieces of the free space farther than half a door from walls; then, up to
    half ``max_door_width``, a seed that falls apart into two or more pieces of at least a door
    squared each (rooms behind wider doors) is replaced by those pieces (iterated erosion)."""
    from scipy import ndimage

    eight = np.ones((3, 3))
    seeds, n = ndimage.label(dist > door_width / 2.0, structure=eight)
    big = door_width**2 / (res * res)
    level = door_width / 2.0
    while level + 1e-9 < max_door_width / 2.0:
        level += 0.05 * door_width
        finer, m = ndimage.label(dist > level, structure=eight)
        if m < 2:
            continue
        sizes = np.bincount(finer.ravel(), minlength=m + 1)
        parent = np.zeros(m + 1, dtype=np.int64)
        parent[finer.ravel()] = seeds.ravel()  # every finer piece lies in one seed
        keep = (sizes >= big) & (np.arange(m + 1) > 0)
        counts = np.bincount(parent[keep], minlength=n + 1)
        split = np.flatnonzero(counts >= 2)
        split = split[split > 0]
        if not len(split):
            continue
        out = seeds.copy()
        out[np.isin(seeds, split)] = 0
        nxt = n
        for j in np.flatnonzero(keep & np.isin(parent, split)):
            nxt += 1
            out[finer == j] = nxt
        used = np.unique(out[out > 0])
        remap = np.zeros(nxt + 1, dtype=np.int32)
        remap[used] = np.arange(1, len(used) + 1)
        seeds, n = remap[out], len(used)
    return seeds.astype(np.int32), int(n)


def _watershed_labels(free: np.ndarray, res: float, door_width: float, min_seed_area: float,
                      max_door_width: float | None = None) -> np.ndarray:
    """Labels 1..n of the free pixels (0 elsewhere): seeds where the free space is wider than a door,
    grown back over the inverted distance transform; free pieces no seed reaches get labels of
    their own."""
    from scipy import ndimage

    # obstacles smaller than a door's half width squared (furniture specks) split no room
    solid, k = ndimage.label(~free)
    filled = free.copy()
    if k:
        sizes = np.bincount(solid.ravel()) * res * res
        small = sizes < 0.25 * door_width**2
        small[0] = False
        small[np.unique(np.concatenate([solid[0], solid[-1], solid[:, 0], solid[:, -1]]))] = False
        filled |= small[solid]
    dist = ndimage.distance_transform_edt(filled) * res
    max_door_width = door_width if max_door_width is None else max_door_width
    seeds, n = _seeds(dist, res, door_width, max_door_width)
    if n:
        sizes = np.bincount(seeds.ravel()) * res * res
        keep = sizes >= min_seed_area
        keep[0] = False
        remap = np.zeros(n + 1, dtype=np.int32)
        remap[keep] = np.arange(1, int(keep.sum()) + 1)
        seeds = remap[seeds]
        n = int(keep.sum())
    # a free piece no seed lies in (a corridor narrower than a door): seeded at its widest point
    comps, m = ndimage.label(free, structure=np.ones((3, 3)))
    if m:
        seeded = np.zeros(m + 1, dtype=bool)
        seeded[np.unique(comps[seeds > 0])] = True
        for c in np.flatnonzero(~seeded[1:]) + 1:
            sel = comps == c
            k = int(np.argmax(np.where(sel, dist, -1.0)))
            n += 1
            seeds.flat[k] = n
    # every free pixel to its nearest seed; pieces of a label cut off from its seed (the nearest
    # seed lay across a wall) are grown again from their neighbours through free space only
    idx = ndimage.distance_transform_edt(seeds == 0, return_distances=False, return_indices=True)
    lab = np.where(free, seeds[idx[0], idx[1]], 0).astype(np.int32)
    for k, sl in enumerate(ndimage.find_objects(lab), start=1):
        if sl is None:
            continue
        sub = lab[sl] == k
        cc, m = ndimage.label(sub, structure=np.ones((3, 3)))
        if m > 1:
            own = np.unique(cc[(seeds[sl] == k) & sub])
            cut = sub & ~np.isin(cc, own[own > 0])
            lab[sl][cut] = 0
    todo = free & (lab == 0)
    while todo.any():
        grown = ndimage.grey_dilation(lab, footprint=np.ones((3, 3), dtype=bool))
        take = todo & (grown > 0)
        if not take.any():
            break
        lab[take] = grown[take]
        todo &= ~take
    return lab


def _adjacency(lab: np.ndarray) -> dict[tuple[int, int], list[tuple[int, int, int]]]:
    """Pixel-edge contacts between different non-zero labels: (a, b) -> list of (row, col, axis)."""
    out: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
    for axis in (0, 1):
        a = lab[:-1, :] if axis == 0 else lab[:, :-1]
        b = lab[1:, :] if axis == 0 else lab[:, 1:]
        hit = (a != b) & (a > 0) & (b > 0)
        rows, cols = np.nonzero(hit)
        la, lb = a[hit], b[hit]
        lo, hi = np.minimum(la, lb), np.maximum(la, lb)
        for key in set(zip(lo.tolist(), hi.tolist(), strict=True)):
            sel = (lo == key[0]) & (hi == key[1])
            out.setdefault(key, []).extend(zip(rows[sel].tolist(), cols[sel].tolist(), [axis] * int(sel.sum()),
                                               strict=True))
    return out


def _merge_small(lab: np.ndarray, res: float, min_room_area: float) -> np.ndarray:
    """Labels whose region is under ``min_room_area`` joined to the neighbour they share the most
    boundary with (smallest first), then renumbered 1..n."""
    while True:
        n = int(lab.max())
        sizes = np.bincount(lab.ravel(), minlength=n + 1) * res * res
        adj = _adjacency(lab)
        contact: dict[int, dict[int, int]] = {}
        for (a, b), px in adj.items():
            contact.setdefault(a, {})[b] = len(px)
            contact.setdefault(b, {})[a] = len(px)
        small = [k for k in range(1, n + 1) if 0 < sizes[k] < min_room_area and contact.get(k)]
        if not small:
            break
        k = min(small, key=lambda s: sizes[s])
        other = max(contact[k], key=contact[k].get)
        lab[lab == k] = other
    used = np.unique(lab[lab > 0])
    remap = np.zeros(int(lab.max()) + 1, dtype=np.int32)
    remap[used] = np.arange(1, len(used) + 1)
    return remap[lab]


def _label_faces(lab: np.ndarray, origin: tuple[float, float], res: float, tol: float) -> list[tuple[int, Polygon]]:
    """A partition of the grid's rectangle into faces, each with the label (of every pixel, walls
    given their nearest free label) at its representative point: the pixel edges between labels,
    merged into chains between junctions and each straightened by Douglas-Peucker at ``tol``."""
    from scipy import ndimage

    ox, oy = origin
    h, w = lab.shape
    if lab.max() <= 1:
        box = shapely.box(ox, oy, ox + w * res, oy + h * res)
        return [(1, box)]
    idx = ndimage.distance_transform_edt(lab == 0, return_distances=False, return_indices=True)
    full = lab[idx[0], idx[1]]
    segs = []
    r, c = np.nonzero(full[:-1, :] != full[1:, :])  # horizontal edges at y = oy + (r + 1) res
    segs.append(np.stack([np.column_stack((ox + c * res, oy + (r + 1) * res)),
                          np.column_stack((ox + (c + 1) * res, oy + (r + 1) * res))], axis=1))
    r, c = np.nonzero(full[:, :-1] != full[:, 1:])  # vertical edges at x = ox + (c + 1) res
    segs.append(np.stack([np.column_stack((ox + (c + 1) * res, oy + r * res)),
                          np.column_stack((ox + (c + 1) * res, oy + (r + 1) * res))], axis=1))
    seg = np.concatenate(segs)
    box = shapely.box(ox, oy, ox + w * res, oy + h * res)
    merged = shapely.line_merge(shapely.union_all(shapely.linestrings(seg)))
    chains = [g for g in getattr(merged, "geoms", [merged]) if not g.is_empty]
    straight = shapely.simplify(np.array(chains, dtype=object), tol, preserve_topology=False)
    noded = shapely.union_all(np.concatenate([straight, [box.boundary]]))
    faces = polygon_parts(shapely.polygonize([noded]))
    out = []
    for f in faces:
        p = f.representative_point()
        j = min(max(int((p.x - ox) / res), 0), w - 1)
        i = min(max(int((p.y - oy) / res), 0), h - 1)
        out.append((int(full[i, j]), f))
    return out


def reassign_fragments(pieces: list[list[Polygon]], keep_parts: bool = False) -> list[Polygon | list[Polygon]]:
    """Every group's parts but its largest go to the group they share the most boundary with
    (a sliver beside a thin wall, a corner a cut left over). ``pieces[k]`` are group ``k``'s
    polygons; returns one polygon per group (or, with ``keep_parts``, the list of its parts
    where a union stays in pieces)."""
    main = [max(ps, key=lambda p: p.area) if ps else Polygon() for ps in pieces]
    groups: list[list[Polygon]] = [[m] if not m.is_empty else [] for m in main]
    loose = [(k, p) for k, ps in enumerate(pieces) for p in ps if p is not main[k]]
    if loose:
        tree = shapely.STRtree(main)
        for k, p in sorted(loose, key=lambda t: -t[1].area):
            best, best_len = k, 0.0
            for j in tree.query(p.buffer(1e-9)):
                if main[j].is_empty:
                    continue
                shared = p.boundary.intersection(main[j].buffer(1e-7)).length
                if shared > best_len:
                    best, best_len = int(j), shared
            groups[best].append(p)
    out: list[Polygon | list[Polygon]] = []
    for g in groups:
        if not g:
            out.append(Polygon())
            continue
        u = shapely.union_all(g) if len(g) > 1 else g[0]
        parts = polygon_parts(u)
        if len(parts) == 1:
            out.append(parts[0])
        else:
            out.append(parts if keep_parts else max(parts, key=lambda p: p.area))
    return out


def segment_rooms(
    area: Polygon,
    door_width: float = 1.0,
    resolution: float | None = None,
    min_room_area: float | None = None,
    max_door_width: float | None = None,
) -> RoomSegmentation:
    """Rooms and corridors of ``area`` split at passages narrower than ``door_width``.

    ``resolution`` (default a tenth of the door width, coarser for large areas so that the raster
    stays near a million pixels) only places the cuts; ``min_room_area`` (default two doors
    squared) joins smaller pieces to their neighbour. ``max_door_width`` (default 1.6 door widths)
    also splits at wider passages where both sides hold a door squared of space farther than
    half that passage from the walls (iterated erosion): doors come in several widths. The rooms partition ``area`` exactly (up to
    floating-point overlay), each a single polygon.
    """
    if resolution is None:
        x0, y0, x1, y1 = area.bounds
        resolution = max(door_width / 10.0, math.sqrt((x1 - x0) * (y1 - y0) / 1.5e6))
    if min_room_area is None:
        min_room_area = 2.0 * door_width**2
    if max_door_width is None:
        max_door_width = 1.6 * door_width
    free, origin = _rasterise(area, resolution)
    if free.sum() < 4:
        return RoomSegmentation([area], {})
    lab = _watershed_labels(free, resolution, door_width, 0.25 * door_width**2, max_door_width)
    lab = _merge_small(lab, resolution, min_room_area)
    n = int(lab.max())
    if n <= 1:
        return RoomSegmentation([area], {})
    faces = _label_faces(lab, origin, resolution, 1.5 * resolution)
    by_label: list[list[Polygon]] = [[] for _ in range(n)]
    for k, f in faces:
        if 1 <= k <= n:
            by_label[k - 1].append(f)
    regions = [shapely.union_all(fs) if fs else Polygon() for fs in by_label]
    pieces = [polygon_parts(area.intersection(r)) if not r.is_empty else [] for r in regions]
    # what no face covered (rounding at the overlay): to the room beside it
    rest = polygon_parts(area.difference(shapely.union_all([p for ps in pieces for p in ps])))
    rest = [p for p in rest if p.area > 1e-12 * area.area]
    if rest:
        pieces.append(rest)
    rooms = [r for r in reassign_fragments(pieces) if isinstance(r, Polygon) and not r.is_empty]
    return RoomSegmentation(rooms, _doors(rooms, resolution))


def _doors(rooms: list[Polygon], tol: float) -> dict[tuple[int, int], tuple[np.ndarray, float]]:
    """Shared boundaries of adjacent rooms: midpoint (of the shared lines' centroid snapped onto
    them) and length."""
    doors: dict[tuple[int, int], tuple[np.ndarray, float]] = {}
    if len(rooms) < 2:
        return doors
    tree = shapely.STRtree(rooms)
    for a, ra in enumerate(rooms):
        for b in tree.query(ra.buffer(tol)):
            b = int(b)
            if b <= a:
                continue
            shared = ra.boundary.intersection(rooms[b].buffer(1e-6 * max(1.0, tol)))
            length = float(shared.length)
            if length <= 1e-9:
                continue
            c = shared.centroid
            q = shapely.ops.nearest_points(shared, c)[0] if not shared.is_empty else c
            doors[(a, b)] = (np.array([q.x, q.y]), length)
    return doors


def dominant_direction(poly: Polygon, min_edge: float = 0.0) -> float:
    """The direction (radians, in [0, pi/2)) of the polygon's walls modulo a right angle: the
    length-weighted circular mean of its edge directions times four (a rectilinear outline gives
    its axis however jagged; edges shorter than ``min_edge`` weigh nothing)."""
    rings = [np.asarray(r.coords) for r in (poly.exterior, *poly.interiors)]
    d = np.concatenate([np.diff(r, axis=0) for r in rings])
    length = np.hypot(d[:, 0], d[:, 1])
    w = np.where(length >= min_edge, length, 0.0)
    if not w.sum() > 0:
        w = length
    a = np.arctan2(d[:, 1], d[:, 0])
    z = (w * np.exp(4j * a)).sum()
    return float((np.angle(z) / 4.0) % (math.pi / 2.0))


def regularise(poly: Polygon, tol: float) -> Polygon:
    """The outline a decomposition should cut: holes and notches narrower than ``2 tol`` closed,
    protrusions narrower than that opened away, then Douglas-Peucker at ``tol``. Mitred joins
    keep square corners square. May add or remove area near the walls: use it to place cuts, then
    cut the exact polygon."""
    if tol <= 0:
        return poly
    opts = {"join_style": "mitre", "mitre_limit": 2.0}
    closed = poly.buffer(tol, **opts).buffer(-tol, **opts)
    opened = closed.buffer(-tol, **opts).buffer(tol, **opts)
    parts = polygon_parts(overlay(opened, closed, "intersection")) or polygon_parts(closed) or [poly]
    big = max(parts, key=lambda p: p.area)
    out = shapely.simplify(big, tol, preserve_topology=True)
    parts = polygon_parts(shapely.make_valid(out)) if not out.is_valid else polygon_parts(out)
    return max(parts, key=lambda p: p.area) if parts else big


# ----- ordering ---------------------------------------------------------------------------


def _metric_closure(w: np.ndarray) -> np.ndarray:
    """Shortest-path distances (Floyd-Warshall) over a weight matrix with inf for no edge."""
    d = w.copy()
    np.fill_diagonal(d, 0.0)
    for k in range(len(d)):
        d = np.minimum(d, d[:, k:k + 1] + d[k:k + 1, :])
    return d


def room_distances(seg: RoomSegmentation) -> np.ndarray:
    """Distances between rooms along the door graph: centre to door to centre, summed over the
    doors passed (rooms with no door path between them: the straight distance times three)."""
    n = len(seg.rooms)
    cen = np.array([[p.representative_point().x, p.representative_point().y] for p in seg.rooms])
    w = np.full((n, n), np.inf)
    for (a, b), (mid, _) in seg.doors.items():
        c = float(np.linalg.norm(cen[a] - mid) + np.linalg.norm(mid - cen[b]))
        w[a, b] = w[b, a] = min(w[a, b], c)
    d = _metric_closure(w)
    far = ~np.isfinite(d)
    if far.any():
        straight = np.linalg.norm(cen[:, None] - cen[None, :], axis=2)
        d[far] = 3.0 * straight[far]
    return d


def order_rooms(d: np.ndarray, first: int, exact_limit: int = 9) -> list[int]:
    """An open path through every room from ``first`` with the least total ``d`` (a metric):
    exact (Held-Karp) up to ``exact_limit`` rooms, else nearest neighbour improved by 2-opt and
    Or-opt until no move helps."""
    n = len(d)
    if n <= 1:
        return list(range(n))
    others = [i for i in range(n) if i != first]
    if n <= exact_limit:
        return [first, *_held_karp_path(d, first, others)]
    order = [first]
    left = set(others)
    while left:
        nxt = min(left, key=lambda j: d[order[-1], j])
        order.append(nxt)
        left.remove(nxt)
    return _improve(order, d)


def _held_karp_path(d: np.ndarray, first: int, others: list[int]) -> list[int]:
    m = len(others)
    best: dict[tuple[int, int], tuple[float, int]] = {}
    for j in range(m):
        best[(1 << j, j)] = (float(d[first, others[j]]), -1)
    for size in range(2, m + 1):
        for subset in itertools.combinations(range(m), size):
            mask = sum(1 << j for j in subset)
            for j in subset:
                prev = mask & ~(1 << j)
                cands = [(best[(prev, k)][0] + d[others[k], others[j]], k) for k in subset if k != j]
                best[(mask, j)] = min(cands)
    full = (1 << m) - 1
    j = min(range(m), key=lambda k: best[(full, k)][0])
    path, mask = [], full
    while j >= 0:
        path.append(others[j])
        _, k = best[(mask, j)]
        mask &= ~(1 << j)
        j = k
    return path[::-1]


def path_cost(order: list[int], d: np.ndarray) -> float:
    return float(sum(d[a, b] for a, b in itertools.pairwise(order)))


def _improve(order: list[int], d: np.ndarray, budget: float = 120.0) -> list[int]:
    """2-opt (reversals) and Or-opt (moves of 1-3 consecutive nodes, either way round) on an open
    path with a fixed first node, best move per position, until no move helps (at most 20 rounds,
    so that the result does not depend on the machine's speed; ``budget`` seconds only guard);
    for a symmetric ``d``."""
    import time

    deadline = time.perf_counter() + budget
    t = list(order)
    n = len(t)

    def c(i: int, j: int) -> float:  # the edge between positions i and j (j may be past the end)
        return 0.0 if j >= n or i < 0 else float(d[t[i], t[j]])

    improved = True
    rounds = 0
    while improved and rounds < 20 and time.perf_counter() < deadline:
        improved = False
        rounds += 1
        for i in range(1, n - 1):
            # reverse t[i..j]: best j at once
            arr = np.asarray(t)
            j = np.arange(i + 1, n)
            nxt = np.where(j + 1 < n, arr[np.minimum(j + 1, n - 1)], -1)
            has = nxt >= 0
            gain = (d[arr[i - 1], arr[j]] + np.where(has, d[arr[i], np.where(has, nxt, 0)], 0.0)
                    - d[arr[i - 1], arr[i]] - np.where(has, d[arr[j], np.where(has, nxt, 0)], 0.0))
            k = int(np.argmin(gain))
            if gain[k] < -1e-9:
                jj = int(j[k])
                t[i:jj + 1] = t[i:jj + 1][::-1]
                improved = True
        for size in (1, 2, 3):
            i = 1
            while i + size <= n and time.perf_counter() < deadline:
                seg = t[i:i + size]
                nxt = t[i + size] if i + size < n else None
                removed = float(d[t[i - 1], seg[0]]) - (float(d[t[i - 1], nxt]) if nxt is not None else 0.0)
                if nxt is not None:
                    removed += float(d[seg[-1], nxt])
                rest = np.array(t[:i] + t[i + size:])
                prev, after = rest, np.append(rest[1:], -1)  # insert after position k of rest
                has = after >= 0
                bridged = np.where(has, d[prev, np.where(has, after, 0)], 0.0)
                best_delta, best = -1e-9, None
                for s in (seg, seg[::-1]):
                    ins = d[prev, s[0]] + np.where(has, d[s[-1], np.where(has, after, 0)], 0.0) - bridged
                    ins[i - 1] = np.inf  # where it came from
                    k = int(np.argmin(ins))
                    if ins[k] - removed < best_delta:
                        best_delta, best = float(ins[k] - removed), (k, s)
                if best is not None:
                    k, s = best
                    r = list(rest)
                    t = r[:k + 1] + list(s) + r[k + 1:]
                    improved = True
                i += 1
    return t


def geodesic_distances(area: Polygon, points: np.ndarray, resolution: float) -> np.ndarray:
    """Shortest distances through the free space between ``points`` (n, 2): Dijkstra over the
    8-connected raster of ``area`` at ``resolution`` (each point snapped to its nearest free
    pixel); pairs with no free path get three times their straight distance."""
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    free, (ox, oy) = _rasterise(area, resolution)
    straight = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    if free.sum() < 2:
        return straight
    h, w = free.shape
    ids = -np.ones(free.shape, dtype=np.int64)
    ids[free] = np.arange(int(free.sum()))
    rows, cols, vals = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        if dj < 0:
            a = ids[0:h - di, -dj:w]
            b = ids[di:h, 0:w + dj]
        elif dj > 0:
            a = ids[0:h - di, 0:w - dj]
            b = ids[di:h, dj:w]
        else:
            a = ids[0:h - di, :]
            b = ids[di:h, :]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
        vals.append(np.full(int(ok.sum()), resolution * math.hypot(di, dj)))
    m = int(free.sum())
    g = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, m)).tocsr()
    _, idx = ndimage.distance_transform_edt(~free, return_indices=True)
    pj = np.clip(((pts[:, 0] - ox) / resolution).astype(int), 0, w - 1)
    pi = np.clip(((pts[:, 1] - oy) / resolution).astype(int), 0, h - 1)
    src = ids[idx[0][pi, pj], idx[1][pi, pj]]
    dist = dijkstra(g, directed=False, indices=src)[:, src]
    far = ~np.isfinite(dist)
    dist[far] = 3.0 * straight[far]
    np.fill_diagonal(dist, 0.0)
    return np.maximum(dist, straight)


def room_of(seg: RoomSegmentation, p: np.ndarray) -> int:
    """The room holding ``p`` (the nearest one when none does)."""
    pt = Point(float(p[0]), float(p[1]))
    dist = [r.distance(pt) for r in seg.rooms]
    return int(np.argmin(dist))
