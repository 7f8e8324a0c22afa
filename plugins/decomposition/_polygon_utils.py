"""Helpers shared by the decompositions: oriented rings, a vertex table, convexity at a junction,
and a greedy merge of adjacent convex cells under the MSA cost (Hertel-Mehlhorn style).

Cells are handled as cycles of integer *point ids* into one coordinate table, so two cells share an
edge exactly when one has ``u -> v`` and the other ``v -> u``, and every output vertex is an exact
copy of an input coordinate (or of one computed point shared by both sides of a cut): the union of
the cells is the area up to the last floating-point bit of the computed points.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np
import shapely
from shapely.geometry import Polygon

#: sine of the largest angle by which a cell vertex may turn the wrong way and still count as convex
CONVEX_SIN_TOL = 1e-10


def oriented_rings(area: Polygon) -> list[np.ndarray]:
    """[outer CCW, hole CW, ...] as (n, 2) arrays without the closing point or repeated vertices.

    Interior is on the left of every ring. Rings left with fewer than 3 vertices are dropped.
    """
    rings = []
    for k, ring in enumerate([area.exterior, *area.interiors]):
        p = np.asarray(ring.coords, dtype=float)[:-1]
        if len(p) and np.array_equal(p[0], p[-1]):
            p = p[:-1]
        if len(p) > 1:
            keep = np.any(p != np.roll(p, 1, axis=0), axis=1)
            p = p[keep]
        if len(p) < 3:
            continue
        ccw = _signed_area(p) > 0
        if ccw != (k == 0):
            p = p[::-1].copy()
        rings.append(p)
    return rings


def _signed_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(y[:-1], x[1:]) + x[-1] * y[0] - y[-1] * x[0])


def exact_rotation(angle: float) -> tuple[float, float]:
    """(cos, sin) of ``angle``, exact for multiples of 90 degrees (so axis-aligned areas stay exact)."""
    q = angle / (math.pi / 2.0)
    k = round(q)
    if abs(q - k) < 1e-12:
        return [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][k % 4]
    return math.cos(angle), math.sin(angle)


def to_frame(p: np.ndarray, c: float, s: float) -> np.ndarray:
    """Points rotated by minus the angle whose (cos, sin) is (c, s): that direction becomes +x."""
    return np.column_stack((p[:, 0] * c + p[:, 1] * s, -p[:, 0] * s + p[:, 1] * c))


def from_frame(p: np.ndarray, c: float, s: float) -> np.ndarray:
    """The inverse of :func:`to_frame`."""
    return np.column_stack((p[:, 0] * c - p[:, 1] * s, p[:, 0] * s + p[:, 1] * c))


def convex_at(pts: np.ndarray, a: int, b: int, c: int) -> bool:
    """True when the path a -> b -> c turns left or goes straight on (not back) at b."""
    pa, pb, pc = pts[a], pts[b], pts[c]
    e1 = pb - pa
    e2 = pc - pb
    l1 = math.hypot(e1[0], e1[1])
    l2 = math.hypot(e2[0], e2[1])
    if l1 == 0.0 or l2 == 0.0:
        return False
    cr = e1[0] * e2[1] - e1[1] * e2[0]
    if cr >= -CONVEX_SIN_TOL * l1 * l2:
        # nearly straight: forward is fine, a spike (going back) is not
        return cr > CONVEX_SIN_TOL * l1 * l2 or e1[0] * e2[0] + e1[1] * e2[1] > 0
    return False


def clean_cycle(cycle: list[int], pts: np.ndarray, rel_tol: float = 1e-12) -> list[int]:
    """A cell cycle without repeated (or nearly coincident) consecutive points and without
    zero-width spikes, i.e. vertices where the boundary turns straight back. "Nearly" is
    ``rel_tol`` times the cycle's extent; collinear vertices on a straight run are kept."""
    out = list(cycle)
    if len(out) < 3:
        return []
    xy = {v: (float(pts[v, 0]), float(pts[v, 1])) for v in out}
    xs = [p[0] for p in xy.values()]
    ys = [p[1] for p in xy.values()]
    eps = rel_tol * max(max(xs) - min(xs), max(ys) - min(ys), 1e-300)
    i = 0
    while len(out) >= 3 and i < len(out) + 1:
        n = len(out)
        a, b, c = out[(i - 1) % n], out[i % n], out[(i + 1) % n]
        (ax, ay), (bx, by), (cx, cy) = xy[a], xy[b], xy[c]
        e1x, e1y, e2x, e2y = bx - ax, by - ay, cx - bx, cy - by
        drop = a == b or (abs(e1x) <= eps and abs(e1y) <= eps)
        if not drop and e1x * e2x + e1y * e2y <= 0:
            # turning back: a spike when b lies on the line through a and c
            dx, dy = cx - ax, cy - ay
            d = math.hypot(dx, dy)
            drop = d <= eps or abs(dx * (by - ay) - dy * (bx - ax)) <= eps * d
        if drop:
            del out[i % n]
            i = max(i - 1, 0)
            continue
        i += 1
    return out if len(out) >= 3 else []


def split_pinches(cycle: list[int], pts: np.ndarray) -> list[list[int]]:
    """A cycle that passes a point twice (rings touching there) as the simple cycles it is made of."""
    seen: dict[tuple[float, float], int] = {}
    for k, v in enumerate(cycle):
        key = (float(pts[v, 0]), float(pts[v, 1]))
        if key in seen:
            j = seen[key]
            inner = cycle[j:k]
            outer = cycle[:j] + cycle[k:]
            return split_pinches(inner, pts) + split_pinches(outer, pts)
        seen[key] = k
    return [cycle]


def finish_cells(cycles: list[list[int]], pts: np.ndarray, min_area: float = 0.0) -> list[list[int]]:
    """Cleaned, pinch-free cycles of positive area (``> min_area``).

    Most cycles need no cleaning: one vectorised pass over all their vertices finds those where
    :func:`clean_cycle` would drop a vertex (a repeat, a near-coincident point, a spike) or
    :func:`split_pinches` would split (a coordinate met twice); only those take the per-vertex
    Python path, the rest are kept as they are when their area exceeds ``min_area``."""
    if not cycles:
        return []
    if sum(len(c) for c in cycles) < 400:  # the vectorised pass costs more than it saves
        simple = (np.zeros(len(cycles), dtype=bool), np.zeros(len(cycles)))
    else:
        simple = _clean_already(cycles, pts)
    out = []
    for cyc, ok, area in zip(cycles, *simple, strict=True):
        if ok:
            if area > min_area:
                out.append(list(cyc))
            continue
        for part in split_pinches(clean_cycle(cyc, pts), pts):
            part = clean_cycle(part, pts)
            if len(part) >= 3 and cycle_area(part, pts) > min_area:
                out.append(part)
    return out


def _clean_already(cycles: list[list[int]], pts: np.ndarray, rel_tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """(ok, area) per cycle: ok where neither :func:`clean_cycle` nor :func:`split_pinches`
    would change it (the same tests, vectorised over every vertex of every cycle)."""
    lens = np.array([len(c) for c in cycles], dtype=np.int64)
    ok = lens >= 3
    area = np.zeros(len(cycles))
    if not ok.any():
        return ok, area
    flat = np.fromiter((v for c in cycles for v in c), dtype=np.int64, count=int(lens.sum()))
    first = np.concatenate([[0], np.cumsum(lens)[:-1]])
    cyc = np.repeat(np.arange(len(cycles)), lens)
    k = np.arange(len(flat)) - first[cyc]
    nxt = first[cyc] + (k + 1) % np.maximum(lens[cyc], 1)
    prv = first[cyc] + (k - 1) % np.maximum(lens[cyc], 1)
    b = pts[flat]
    a = pts[flat[prv]]
    c = pts[flat[nxt]]
    safe = np.minimum(first, len(flat) - 1)  # reduceat starts (empty cycles are never ok)
    ext = np.maximum(np.maximum.reduceat(b[:, 0], safe) - np.minimum.reduceat(b[:, 0], safe),
                     np.maximum.reduceat(b[:, 1], safe) - np.minimum.reduceat(b[:, 1], safe))
    eps = rel_tol * np.maximum(ext, 1e-300)[cyc]
    e1, e2 = b - a, c - b
    drop = (flat[prv] == flat) | ((np.abs(e1[:, 0]) <= eps) & (np.abs(e1[:, 1]) <= eps))
    back = (e1[:, 0] * e2[:, 0] + e1[:, 1] * e2[:, 1]) <= 0
    ac = c - a
    dac = np.hypot(ac[:, 0], ac[:, 1])
    cross = np.abs(ac[:, 0] * e1[:, 1] - ac[:, 1] * e1[:, 0])
    drop |= back & ((dac <= eps) | (cross <= eps * dac))
    bad = np.zeros(len(cycles), dtype=bool)
    np.logical_or.at(bad, cyc, drop)
    # a coordinate met twice in one cycle (same id, or two ids at one place): a pinch
    _, key = np.unique(b, axis=0, return_inverse=True)
    pair = np.unique(np.column_stack((cyc, key.ravel())), axis=0)
    counts = np.bincount(pair[:, 0], minlength=len(cycles))
    bad |= counts != lens
    ok &= ~bad
    cross_sum = b[:, 0] * c[:, 1] - c[:, 0] * b[:, 1]
    area = 0.5 * np.add.reduceat(cross_sum, safe)
    area[lens == 0] = 0.0
    return ok, area


def hull_widths(parts: list[np.ndarray]) -> np.ndarray:
    """The minimum width of each point set (the MSA span of its convex hull, paper Eq. 3):
    for every hull edge the farthest hull vertex from its line, minimised over the edges.
    Vectorised over all sets at once (O(sum of squared hull sizes) array work)."""
    out = np.zeros(len(parts))
    if not parts:
        return out
    sizes = np.array([len(q) for q in parts])
    hulls = shapely.convex_hull(
        shapely.multipoints(np.vstack(parts), indices=np.repeat(np.arange(len(parts)), sizes))
    )
    poly = shapely.get_type_id(hulls) == 3
    which = np.flatnonzero(poly)
    if not len(which):
        return out
    h, hi = shapely.get_coordinates(hulls[which], return_index=True)
    closing = np.r_[hi[1:] != hi[:-1], True]  # each ring repeats its first point last
    h, hi = h[~closing], hi[~closing]
    first = np.r_[0, np.flatnonzero(hi[1:] != hi[:-1]) + 1]
    count = np.diff(np.r_[first, len(hi)])
    nxt = np.arange(len(h)) + 1
    nxt[first + count - 1] = first
    e = h[nxt] - h
    le = np.hypot(e[:, 0], e[:, 1])
    rep = count[hi]
    ej = np.repeat(np.arange(len(h)), rep)
    group = np.cumsum(rep) - rep
    vk = first[hi[ej]] + (np.arange(len(ej)) - np.repeat(group, rep))
    q = h[vk] - h[ej]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.abs(e[ej, 0] * q[:, 1] - e[ej, 1] * q[:, 0]) / le[ej]
    span = np.maximum.reduceat(d, group)
    span[le == 0] = np.inf
    out[which] = np.minimum.reduceat(span, first)
    return out


def cycle_area(cycle: list[int], pts: np.ndarray) -> float:
    if len(cycle) < 3:
        return 0.0
    return _signed_area(pts[cycle])


def merge_cycles(a: list[int], b: list[int], u: int, v: int) -> list[int] | None:
    """The cycle of cells ``a`` (with edge u -> v) and ``b`` (with v -> u) glued along that edge."""
    ia, ib = a.index(u), b.index(v)
    if a[(ia + 1) % len(a)] != v or b[(ib + 1) % len(b)] != u:
        return None
    ra = a[ia + 1 :] + a[: ia + 1]  # v ... u
    rb = b[ib + 1 :] + b[: ib + 1]  # u ... v
    merged = ra + rb[1:-1]
    if len(set(merged)) != len(merged):
        return None  # the cells touch elsewhere too: the union would not be a simple polygon
    return merged


def merged_convex(a: list[int], b: list[int], u: int, v: int, pts: np.ndarray) -> list[int] | None:
    """The merged cycle when gluing convex cells ``a`` and ``b`` along u-v keeps it convex, else None.

    Only the two junction vertices change their angle, so the test is O(1) plus the gluing.
    """
    ia, ib = a.index(u), b.index(v)
    na, nb = len(a), len(b)
    if a[(ia + 1) % na] != v or b[(ib + 1) % nb] != u:
        return None
    # at u: previous of u in a, u, next of u in b;  at v: previous of v in b, v, next of v in a
    if not convex_at(pts, a[ia - 1], u, b[(ib + 2) % nb]):
        return None
    if not convex_at(pts, b[ib - 1], v, a[(ia + 2) % na]):
        return None
    return merge_cycles(a, b, u, v)


def glue(a: list[int], b: list[int], u: int, v: int) -> list[int] | None:
    """The cycle of cells ``a`` (with edge u -> v) and ``b`` (with v -> u) glued along the whole
    chain of edges they share around u-v (collinear pieces of one cut, or a run of cuts), or None
    when the union would not be a simple polygon (the cells touch elsewhere too)."""
    na, nb = len(a), len(b)
    ia = a.index(u)
    if a[(ia + 1) % na] != v:
        return None
    pos_b = {x: k for k, x in enumerate(b)}

    def shared(k: int) -> bool:  # edge a[k] -> a[k+1] is b's a[k+1] -> a[k]
        x, y = a[k % na], a[(k + 1) % na]
        j = pos_b.get(y)
        return j is not None and b[(j + 1) % nb] == x

    if not shared(ia):
        return None
    s, e = ia, ia + 1  # the shared chain runs a[s] -> ... -> a[e]
    while e - s < na and shared(e):
        e += 1
    while e - s < na and shared(s - 1):
        s -= 1
    if e - s >= na:
        return None
    ra = [a[k % na] for k in range(e, s + na + 1)]  # a[e] ... a[s], around a outside the chain
    jb = pos_b[a[s % na]]
    rb = b[jb:] + b[:jb]  # a[s] ... a[e] ... (chain back to a[s])
    je = rb.index(a[e % na])
    merged = ra + rb[1:je]
    if len(set(merged)) != len(merged):
        return None
    return merged


def concavity(cycle: list[int], pts: np.ndarray) -> float:
    """How far the cell is from convex: the largest distance of its boundary from its convex
    hull's (attained at a vertex: inside a convex polygon that distance is a minimum of linear
    functions, so concave along every edge). 0 for a convex cell."""
    p = pts[cycle]
    hull = shapely.convex_hull(shapely.multipoints(p))
    if shapely.get_type_id(hull) != 3:
        return 0.0
    return float(shapely.distance(shapely.get_exterior_ring(hull), shapely.points(p)).max())


def greedy_merge(
    cells: list[list[int]],
    pts: np.ndarray,
    cost: Callable[[list[int]], float],
    slack: float = 0.0,
    max_concavity: float = 0.0,
    accept: Callable[[list[int], list[int], list[int]], bool] | None = None,
) -> list[list[int]]:
    """Merge adjacent convex cells while the union is convex and the MSA criterion (paper Eq. 4)
    says it does not lengthen the coverage: l(A) + l(B) - l(A u B) >= -slack. Best saving first.

    ``max_concavity`` > 0 (metres) also merges cells whose union is only *nearly* convex: its
    boundary within that distance of its convex hull (an approximate convex decomposition, after
    Lien & Amato). A jagged wall (a scanned room, a noisy map) otherwise forces a cut at every
    reflex vertex and hundreds of cells thinner than a swath, each swept by a line of its own.
    Such cells are still exact pieces of the partition; a pattern over the hull clipped to the
    cell loses at most that depth at the walls.

    ``accept`` (a test of the glued cycle and its two parts) replaces the convexity tests: any two neighbours whose
    union it accepts may merge (BCD's monotone cells: the union stays monotone across the slices).

    ``cells`` are CCW cycles of point ids; the result keeps the creation order (a merged cell takes
    the place of the earlier of its two parts).
    """
    return _Merger(cells, cost, slack, _joiner(pts, max_concavity, accept)).run()


def _joiner(pts: np.ndarray, max_concavity: float,
            accept: Callable[[list[int], list[int], list[int]], bool] | None
            ) -> Callable[[list[int], list[int], int, int], list[int] | None]:
    """The merge test of :func:`greedy_merge`: the glued cycle of two cells sharing edge (u, v), or
    None where they may not merge (``accept``, else convexity, else near-convexity)."""

    def joined(a: list[int], b: list[int], u: int, v: int) -> list[int] | None:
        if accept is not None:
            m = glue(a, b, u, v)
            return m if m is not None and accept(m, a, b) else None
        if max_concavity <= 0:
            return merged_convex(a, b, u, v, pts)
        # nearly convex parts: the union's hull grows, so its depth is measured afresh
        m = glue(a, b, u, v)
        if m is None or concavity(m, pts) > max_concavity:
            return None
        return m

    return joined


class _Merger:
    """The state of one greedy merge: live cells by id (a merge makes a new id), their costs, their
    creation ranks, the owner of each directed edge and a heap of candidate merges, best first."""

    def __init__(self, cells: list[list[int]], cost: Callable[[list[int]], float], slack: float,
                 joined: Callable[[list[int], list[int], int, int], list[int] | None]) -> None:
        self.cost, self.slack, self.joined = cost, slack, joined
        self.alive: dict[int, list[int]] = dict(enumerate(cells))
        self.cst: dict[int, float] = {}
        self.rank: dict[int, int] = {i: i for i in self.alive}
        self.owner: dict[tuple[int, int], int] = {}
        for i, c in self.alive.items():
            self._own(i, c)
        self.heap: list[tuple[float, int, int, int]] = []
        self.seen: set[tuple[int, int]] = set()
        self.new = len(cells)

    def _own(self, i: int, c: list[int]) -> None:
        for k in range(len(c)):
            self.owner[(c[k], c[(k + 1) % len(c)])] = i

    def _cost_of(self, i: int) -> float:
        if i not in self.cst:
            self.cst[i] = self.cost(self.alive[i])
        return self.cst[i]

    def consider(self, i: int) -> None:
        """Push every merge of cell ``i`` with a neighbour that does not lengthen the coverage."""
        c = self.alive[i]
        for k in range(len(c)):
            u, v = c[k], c[(k + 1) % len(c)]
            j = self.owner.get((v, u))
            if j is None or j == i or (min(i, j), max(i, j)) in self.seen:
                continue
            self.seen.add((min(i, j), max(i, j)))
            m = self.joined(c, self.alive[j], u, v)
            if m is None:
                continue
            li, lj = self._cost_of(i), self._cost_of(j)
            saving = li + lj - self.cost(m)
            if saving >= -(self.slack + 1e-9 * (li + lj) + 1e-12):
                heapq.heappush(self.heap, (-saving, i, j, u))

    def merge(self, i: int, j: int, u: int) -> None:
        """Replace cells ``i`` and ``j`` (sharing the edge from ``u``) by their union, a new id."""
        a, b = self.alive[i], self.alive[j]
        v = a[(a.index(u) + 1) % len(a)]
        m = self.joined(a, b, u, v)
        if m is None:  # pragma: no cover - cells only change by merging, which makes new ids
            return
        for c in (a, b):
            for k in range(len(c)):
                self.owner.pop((c[k], c[(k + 1) % len(c)]), None)
        new = self.new
        self.rank[new] = min(self.rank[i], self.rank[j])
        for old in (i, j):
            del self.alive[old]
            self.cst.pop(old, None)
        self.alive[new] = m
        self._own(new, m)
        self.consider(new)
        self.new += 1

    def run(self) -> list[list[int]]:
        for i in list(self.alive):
            self.consider(i)
        while self.heap:
            _, i, j, u = heapq.heappop(self.heap)
            if i in self.alive and j in self.alive:
                self.merge(i, j, u)
        return [self.alive[i] for i in sorted(self.alive, key=lambda i: self.rank[i])]


def order_cells(cells: list[list[int]], pts: np.ndarray, start: np.ndarray) -> list[list[int]]:
    """The cells in a depth-first walk of their adjacency graph (cells sharing an edge), from the
    cell nearest ``start``, nearest neighbour first (Choset's exhaustive walk of the cell graph).
    Cells the walk cannot reach (touching only at points) follow, nearest first."""
    if len(cells) <= 1:
        return list(cells)
    owner: dict[tuple[int, int], int] = {}
    for i, c in enumerate(cells):
        for k in range(len(c)):
            owner[(c[k], c[(k + 1) % len(c)])] = i
    adj: list[set[int]] = [set() for _ in cells]
    for (u, v), i in owner.items():
        j = owner.get((v, u))
        if j is not None and j != i:
            adj[i].add(j)
    cen = np.array([pts[c].mean(axis=0) for c in cells])
    polys = [Polygon(pts[c]) for c in cells]
    dist = shapely.distance(np.array(polys, dtype=object), shapely.Point(float(start[0]), float(start[1])))
    seen = np.zeros(len(cells), dtype=bool)
    out: list[int] = []
    current = int(np.argmin(dist))
    while True:
        stack = [current]
        while stack:
            i = stack.pop()
            if seen[i]:
                continue
            seen[i] = True
            out.append(i)
            nb = [j for j in adj[i] if not seen[j]]
            nb.sort(key=lambda j: -float(np.hypot(*(cen[j] - cen[i]))))  # nearest popped first
            stack.extend(nb)
        if seen.all():
            break
        rest = np.flatnonzero(~seen)
        last = cen[out[-1]]
        current = int(rest[np.argmin(np.hypot(cen[rest, 0] - last[0], cen[rest, 1] - last[1]))])
    return [cells[i] for i in out]
