"""Line pieces the free space cuts: chains swept in order, their joins driven round obstacles.

A cell that is not monotone across its sweeps (a room with furniture, a corridor round a pillar)
cuts a sweep line into several pieces. Keeping only the longest piece loses the rest; keeping
every piece needs an order: pieces of consecutive lines that overlap along the sweeps, one to
one, form a chain (a monotone run, swept as a plain boustrophedon); chains are visited nearest
entry first, each in the direction that brings its entry nearest. A join between two chains can
cross an obstacle: :func:`reroute_blocked` replaces such a straight join by the shortest way
through the free space (a visibility graph of the region's reflex corners near the join).

Pure functions over arrays and shapely geometry.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from covplan.types import Segment


def chains(lines: np.ndarray, offset_ids: np.ndarray, angle: float, tol: float = 1e-9) -> list[np.ndarray]:
    """Pieces (m, 2, 2) grouped into monotone chains, each an index array in sweep order.

    ``offset_ids`` (m,) says which sweep line each piece lies on (non-decreasing, pieces of one
    line in order along it). A piece continues the chain of a piece on the previous line when
    their extents along the sweeps (direction ``angle``) overlap and neither overlaps another
    piece of the other's line: where a line splits round an obstacle, or two pieces merge past
    it, the chains end and new ones start (the cells of a boustrophedon decomposition)."""
    if not len(lines):
        return []
    u = np.array([np.cos(angle), np.sin(angle)])
    x = lines @ u  # (m, 2) positions of both ends along the sweeps
    lo, hi = x.min(axis=1), x.max(axis=1)
    out: list[list[int]] = []
    prev: list[int] = []  # pieces of the previous line, each the end of chain owner[piece]
    owner: dict[int, int] = {}
    ids = np.asarray(offset_ids)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    for s, e in zip(starts, np.r_[starts[1:], len(ids)], strict=True):
        cur = list(range(int(s), int(e)))
        if prev:
            p, q = np.array(prev), np.array(cur)
            over = np.minimum(hi[p][:, None], hi[q][None, :]) - np.maximum(lo[p][:, None], lo[q][None, :]) > tol
        for k, j in enumerate(cur):
            c = None
            if prev:
                col = np.flatnonzero(over[:, k])
                if len(col) == 1 and over[col[0]].sum() == 1:
                    c = owner[prev[col[0]]]
            if c is None:
                out.append([j])
                c = len(out) - 1
            else:
                out[c].append(j)
            owner[j] = c
        prev = cur
    return [np.array(c, dtype=int) for c in out]


def order_chains(ends: list[tuple[np.ndarray, np.ndarray, int]], exact_up_to: int = 7, first: int | None = None,
                 last: int | None = None) -> list[tuple[int, bool]]:
    """The order to sweep chains in, and whether each is reversed, for the least straight-line
    length of the joins between them; starting with chain ``first`` and ending with ``last``
    where given (the chains holding a cell's outermost lines: the pattern then starts and ends at
    its sides, as the stitcher expects of a boustrophedon).

    ``ends[c]`` = (first line (2, 2), last line (2, 2), number of lines) of chain ``c`` in its
    own order. Lines are swept alternately forward and back over the whole pattern, so where a
    chain starts (its position's parity: the lines of the chains before it) fixes which end of
    its first line it is entered at. Exact (dynamic programming over subsets, which also fix the
    parity) for up to ``exact_up_to`` chains, else nearest entry first from the first chain."""
    n = len(ends)

    def entry_exit(c: int, rev: bool, pos: int) -> tuple[np.ndarray, np.ndarray]:
        first, last, k = ends[c]
        if rev:
            first, last = last, first
        a = first[0] if pos % 2 == 0 else first[1]
        b = last[1] if (pos + k - 1) % 2 == 0 else last[0]
        return a, b

    sizes = [e[2] for e in ends]
    if n <= exact_up_to:
        pos_of = [sum(sizes[i] for i in range(n) if m >> i & 1) for m in range(1 << n)]
        best: dict[tuple[int, int, bool], tuple[float, tuple[int, int, bool] | None]] = {}
        for c in range(n) if first is None else [first]:
            for r in (False, True):
                best[(1 << c, c, r)] = (0.0, None)
        for m in range(1, 1 << n):
            for c in range(n):
                for r in (False, True):
                    key = (m, c, r)
                    if key not in best:
                        continue
                    cost = best[key][0]
                    _, here = entry_exit(c, r, pos_of[m] - sizes[c])
                    for k in range(n):
                        if m >> k & 1 or (k == last and m | 1 << k != (1 << n) - 1 and n > 1):
                            continue
                        for rk in (False, True):
                            a, _ = entry_exit(k, rk, pos_of[m])
                            nk = (m | 1 << k, k, rk)
                            v = cost + float(np.hypot(*(a - here)))
                            if nk not in best or v < best[nk][0] - 1e-12:
                                best[nk] = (v, key)
        full = (1 << n) - 1
        ends_at = range(n) if last is None or n == 1 else [last]
        key = min(((full, c, r) for c in ends_at for r in (False, True) if (full, c, r) in best),
                  key=lambda k: best[k][0])
        out = []
        while key is not None:
            out.append((key[1], key[2]))
            key = best[key][1]
        return out[::-1]
    left = set(range(n))
    order: list[tuple[int, bool]] = []
    pos, c, rev = 0, 0 if first is None else first, False
    while True:
        left.discard(c)
        order.append((c, rev))
        _, here = entry_exit(c, rev, pos)
        pos += sizes[c]
        if not left:
            return order
        cand = [(float(np.hypot(*(entry_exit(k, r, pos)[0] - here))), k, r) for k in sorted(left) for r in (False, True)]
        _, c, rev = min(cand)


def reversed_chain(lines: np.ndarray, spurs: np.ndarray, cuts: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A chain's lines, spurs and cuts in the opposite order: the line before becomes the one
    after, so the spurs' and cuts' sides swap."""
    return lines[::-1].copy(), spurs[::-1, :, ::-1].copy(), cuts[::-1, :, ::-1].copy()


def _reflex_nodes(poly: Polygon) -> np.ndarray:
    """The vertices of ``poly`` where its free space turns round an obstacle (interior angle
    over 180 degrees): the only places a shortest path inside it bends."""
    out = []
    for ring in (poly.exterior, *poly.interiors):
        p = np.asarray(ring.coords)[:-1]
        if len(p) < 3:
            continue
        a, b = p - np.roll(p, 1, axis=0), np.roll(p, -1, axis=0) - p
        out.append(p[a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] < 0])
    return np.vstack(out) if out else np.zeros((0, 2))


def free_path(region, a: np.ndarray, b: np.ndarray, width: float, max_nodes: int = 48, tries: int = 4
              ) -> np.ndarray | None:
    """The shortest polyline from ``a`` to ``b`` inside ``region`` (a polygon, prepared or not),
    searched in growing windows round the two points: (k, 2) points, or None where no way is
    found (the points lie in separate pieces of the region).

    Visibility graph: ``a``, ``b`` and the window's reflex corners (of its outline simplified
    until at most ``max_nodes`` remain, six times as many where that finds no way), edges where
    the straight way lies in the window; ``tries``: how many of the growing windows to search."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if shapely.covers(region, shapely.linestrings([a, b])):
        return np.array([a, b])
    d = float(np.hypot(*(b - a)))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    pa, pb = shapely.points(a), shapely.points(b)
    for grow, budget in ((1.0, max_nodes), (3.0, max_nodes), (3.0, 6 * max_nodes), (10.0, 6 * max_nodes))[:tries]:
        m = grow * max(d, 4.0 * width)
        local = shapely.clip_by_rect(region, lo[0] - m, lo[1] - m, hi[0] + m, hi[1] + m)
        part = next((g for g in shapely.get_parts(local) if g.geom_type == "Polygon" and g.covers(pa)), None)
        if part is None or not part.covers(pb):
            continue
        part = orient(part, 1.0)
        tol, nodes = 0.0, _reflex_nodes(part)
        for _ in range(8):  # simplified up to 6.4 swaths; holes keep their corners whatever the tolerance
            if len(nodes) <= budget:
                break
            tol = 0.05 * width if tol == 0 else 2.0 * tol
            simple = part.simplify(tol, preserve_topology=True)
            if simple.geom_type == "Polygon":
                nodes = _reflex_nodes(orient(simple, 1.0))
        if len(nodes) > budget:  # the corners nearest the way
            near = shapely.distance(shapely.linestrings([a, b]), shapely.points(nodes))
            nodes = nodes[np.argsort(near, kind="stable")[:budget]]
        pts = np.vstack([a, b, nodes])
        i, j = np.triu_indices(len(pts), k=1)
        shapely.prepare(part)
        vis = shapely.covers(part, shapely.linestrings(np.stack([pts[i], pts[j]], axis=1)))
        i, j = i[vis], j[vis]
        w = np.hypot(*(pts[i] - pts[j]).T)
        graph = coo_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(len(pts), len(pts))).tocsr()
        dist, pred = dijkstra(graph, indices=0, return_predecessors=True)
        if not np.isfinite(dist[1]):
            continue
        way, k = [1], 1
        while k != 0:
            k = int(pred[k])
            way.append(k)
        return pts[way[::-1]]
    return None


def reroute_blocked(segments: list[Segment], check, regions: list, width: float) -> list[Segment]:
    """The route with every non-transit edge that leaves ``check`` (a join between two chains
    across an obstacle) replaced by a transit through the first of ``regions`` that links its
    ends (:func:`free_path`); an edge no region links stays as it is."""
    edges = [(k, j) for k, seg in enumerate(segments) if seg.kind != "transit" and len(seg.points) >= 2
             for j in range(len(seg.points) - 1)]
    if not edges:
        return segments
    ks, js = np.array(edges).T
    a = np.array([segments[k].points[j] for k, j in edges], dtype=float)
    b = np.array([segments[k].points[j + 1] for k, j in edges], dtype=float)
    moved = np.hypot(*(b - a).T) > 1e-9
    bad = np.zeros(len(edges), dtype=bool)
    bad[moved] = ~shapely.covers(check, shapely.linestrings(np.stack([a[moved], b[moved]], axis=1)))
    if not bad.any():
        return segments
    ways: dict[tuple[int, int], np.ndarray] = {}
    for e in np.flatnonzero(bad):
        for region in regions:
            way = free_path(region, a[e], b[e], width)
            if way is not None:
                ways[(int(ks[e]), int(js[e]))] = way
                break
    out: list[Segment] = []
    for k, seg in enumerate(segments):
        cut = sorted(j for (kk, j) in ways if kk == k)
        if not cut:
            out.append(seg)
            continue
        p, s = np.asarray(seg.points, dtype=float), 0
        for j in cut:
            if j > s:
                out.append(Segment(seg.kind, p[s: j + 1], seg.cell))
            out.append(Segment("transit", ways[(k, j)]))
            s = j + 1
        if s < len(p) - 1:
            out.append(Segment(seg.kind, p[s:], seg.cell))
    return out


def ordered_chains(done: list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]
                   ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A cell's finished chains (lines, spurs or None, corner cuts or None; empty ones left out)
    in boustrophedon order (:func:`order_chains`, each reversed where that brings its entry
    nearer), with full spur and cut arrays and no corner cut at a chain's first and last ends:
    the joins between chains are no turns to cut a corner along."""
    full = []
    for ln, sp, ct in done:
        if len(ln):
            n = len(ln)
            full.append((ln, np.full((n, 2, 2, 2), np.nan) if sp is None else sp,
                         np.zeros((n, 2, 2)) if ct is None else ct))
    if not full:
        return []
    parts = []
    for c, rev in order_chains([(ln[0], ln[-1], len(ln)) for ln, _, _ in full], first=0, last=len(full) - 1):
        ln, sp, ct = reversed_chain(*full[c]) if rev else full[c]
        ct = ct.copy()
        ct[0, :, 0] = 0.0
        ct[-1, :, 1] = 0.0
        parts.append((ln, sp, ct))
    return parts


def join_detour(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], lines: np.ndarray, line_ids: np.ndarray,
                clear, region, width: float) -> float | None:
    """What the joins between ordered chains (``parts``) cost where one crosses an obstacle:
    None where every join lies inside ``clear``; else the length of the ways round through
    ``region`` (:func:`free_path`, the nearest window only: a join that needs a longer search
    costs more than it saves), the mean of a join's two variants, or inf where a way is not found
    or where the straight ways alone cost more than the pieces of ``lines`` (with their sweep
    line ``line_ids``) sweep beyond each line's longest."""
    # a join links the same ends of two lines (which, depends on the variant): both must be clear
    a = np.stack([p[0][-1] for p in parts[:-1]])
    b = np.stack([p[0][0] for p in parts[1:]])
    joins = shapely.linestrings(np.concatenate([np.stack([a[:, 0], b[:, 0]], axis=1),
                                                np.stack([a[:, 1], b[:, 1]], axis=1)]))
    blocked = ~shapely.covers(clear, joins)
    if not blocked.any():
        return None
    ends = shapely.get_coordinates(joins).reshape(-1, 2, 2)
    cost = np.where(blocked, np.hypot(*(ends[:, 1] - ends[:, 0]).T), 0.0)
    size = np.hypot(*(lines[:, 1] - lines[:, 0]).T)
    longest = np.zeros(int(line_ids.max()) + 1)
    np.maximum.at(longest, line_ids, size)
    extra = float(size.sum() - longest.sum())  # what the pieces sweep beyond each line's longest
    if cost.reshape(2, -1).mean(axis=0).sum() > extra:
        return math.inf  # the straight ways alone cost more than the pieces could save
    ways = [free_path(region, e[0], e[1], width, tries=1) for e in ends[blocked]]
    if any(w is None for w in ways):
        return math.inf
    cost[blocked] = [float(np.hypot(*np.diff(w, axis=0).T).sum()) for w in ways]
    return float(cost.reshape(2, -1).mean(axis=0).sum())


def joined_chains(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
                  ) -> tuple[list[np.ndarray], np.ndarray | None, np.ndarray | None]:
    """Ordered chains as one cell pattern's (lines, spurs or None, corner cuts or None)."""
    all_lines = np.concatenate([p[0] for p in parts])
    spurs = np.concatenate([p[1] for p in parts])
    cuts = np.concatenate([p[2] for p in parts])
    return ([ln.copy() for ln in all_lines], spurs if np.isfinite(spurs).any() else None,
            cuts if (cuts > 0).any() else None)
