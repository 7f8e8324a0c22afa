"""The paper's convex decomposition (Algorithm 1): ear clipping from the start, merging by MSA cost.

Ear clipping starts at the vertex nearest the start point. Each clipped ear (a triangle) is merged
into the current cell when the merged cell is convex and the MSA cost of Eq. 4,
``E = l_m(C) + l_m(T) - l_m(C u T)`` (``l_m``: the length of the cell's MSA coverage path, from the
pattern plugin's :meth:`~covplan.interfaces.PatternPlanner.cost`), says merging does not lengthen
the coverage (``E >= 0``); otherwise the ear starts a new current cell. The next ear is always one
of the two next to the current cell's open diagonal, as in the paper, so the cells grow outward
from the start; where neither is an ear the nearest ear along the boundary starts a new cell.

Holes are joined to the outer ring by bridge edges before clipping, as earcut does (each hole,
taken by its leftmost vertex, is joined to the nearest ring vertex it sees), which gives one
weakly simple ring. After clipping, a greedy pass merges adjacent convex cells (also across
bridges) under the same criterion, best saving first (Hertel-Mehlhorn style). Beyond the paper,
``merge_concavity`` > 0 (off by default) merges further while the union stays nearly convex (see
:func:`~covplan_plugins.decomposition._polygon_utils.greedy_merge`): for jagged walls.

Robustness: point ids are by exact coordinates, so bridge copies of a vertex are one point;
collinear and repeated vertices are clipped as zero-area ears; an ear must be strictly convex
and hold no other vertex, boundary included (relaxed to the open triangle if no ear is left).
Should clipping still fail (it has not on any test or real area), GEOS's constrained Delaunay
triangulation of the area is merged instead. Cost: O(n^2) vectorised in the worst case of the
ear tests (numpy over the vertices), O(n) pattern-cost evaluations.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable

import numpy as np
import shapely
from pydantic import Field
from shapely.geometry import Polygon

from covplan.interfaces import Decomposer, Options, PlanContext
from covplan_plugins.decomposition._polygon_utils import (
    clean_cycle,
    convex_at,
    cycle_area,
    finish_cells,
    greedy_merge,
    oriented_rings,
)

log = logging.getLogger(__name__)

_EAR, _NOT, _DEGENERATE = 0, 1, 2


class _Stuck(Exception):
    """Ear clipping found no ear (only on numerically broken input): use the CDT fallback."""


class MSAEarClipParams(Options):
    post_merge: bool = Field(
        True, description="after clipping, merge adjacent convex cells under the same MSA criterion"
    )
    merge_slack_m: float = Field(
        0.0, ge=0, description="merge also when it lengthens the coverage path by at most this many metres"
    )
    merge_concavity: float = Field(
        0.0,
        ge=0,
        le=0.5,
        description=(
            "beyond the paper: after the post-merge, also merge neighbours whose union is nearly convex, its "
            "boundary within this fraction of the coverage width of its convex hull, with two sweep spacings "
            "of slack on the MSA criterion (the cell change a merge saves); 0, the default: the paper's convex cells"
        ),
    )


def point_table(rings: list[np.ndarray]) -> tuple[np.ndarray, list[list[int]]]:
    """(points (m, 2), each ring as point ids): one id per distinct coordinate."""
    ids: dict[tuple[float, float], int] = {}
    out = []
    for r in rings:
        out.append([ids.setdefault((float(x), float(y)), len(ids)) for x, y in r])
    pts = np.array(list(ids), dtype=float).reshape(-1, 2)
    return pts, out


def _orient(ax, ay, bx, by, px, py):
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def _wedge_contains(p: np.ndarray, prv: np.ndarray, nxt: np.ndarray, q: np.ndarray) -> bool:
    """Does the direction p -> q lie strictly inside the interior wedge at p (from p->nxt CCW to p->prv)?"""
    d1, d2, d = nxt - p, prv - p, q - p
    c1 = d1[0] * d[1] - d1[1] * d[0]
    c2 = d[0] * d2[1] - d[1] * d2[0]
    turn = d1[0] * d2[1] - d1[1] * d2[0]
    if turn > 0:
        return c1 > 0 and c2 > 0
    if turn < 0:
        return c1 > 0 or c2 > 0
    return c1 > 0 if np.dot(d1, d2) < 0 else (c1 > 0 or c2 > 0)


def _segment_blocked(a: np.ndarray, b: np.ndarray, e0: np.ndarray, e1: np.ndarray) -> bool:
    """Does segment a-b touch any of the segments e0[i]-e1[i] (endpoints included)?"""
    if not len(e0):
        return False
    o1 = _orient(a[0], a[1], b[0], b[1], e0[:, 0], e0[:, 1])
    o2 = _orient(a[0], a[1], b[0], b[1], e1[:, 0], e1[:, 1])
    o3 = _orient(e0[:, 0], e0[:, 1], e1[:, 0], e1[:, 1], a[0], a[1])
    o4 = _orient(e0[:, 0], e0[:, 1], e1[:, 0], e1[:, 1], b[0], b[1])
    hit = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    col = (o1 == 0) & (o2 == 0)
    if col.any():
        lo = np.minimum(a, b)
        hi = np.maximum(a, b)
        elo = np.minimum(e0[col], e1[col])
        ehi = np.maximum(e0[col], e1[col])
        hit[col] = np.all((elo <= hi) & (ehi >= lo), axis=1)
    return bool(hit.any())


def bridge_holes(pts: np.ndarray, outer: list[int], holes: list[list[int]]) -> list[int]:
    """One weakly simple ring of point ids: each hole joined to the ring by a two-way bridge edge.

    Holes are taken by increasing x of their leftmost vertex; each is joined from that vertex to
    the nearest vertex of the ring built so far that it sees (the segment touches no edge of the
    ring, of any hole or of an earlier bridge, and leaves both vertices into the area). Such a
    vertex at or left of the hole exists (earcut's argument), so the search ends.
    """
    ring = list(outer)
    pending = sorted(holes, key=lambda h: (pts[h, 0].min(), pts[h, 1][np.argmin(pts[h, 0])]))
    for n_done, hole in enumerate(pending):
        hx = pts[hole]
        k = int(np.lexsort((hx[:, 1], hx[:, 0]))[0])
        h = hole[k]
        ph = pts[h]
        h_prev, h_next = pts[hole[k - 1]], pts[hole[(k + 1) % len(hole)]]
        r = np.asarray(ring)
        e_ids = [(r, np.roll(r, -1))] + [(np.asarray(o), np.roll(np.asarray(o), -1)) for o in pending[n_done:]]
        ea = np.concatenate([e[0] for e in e_ids])
        eb = np.concatenate([e[1] for e in e_ids])
        rp = pts[r]
        d = np.hypot(rp[:, 0] - ph[0], rp[:, 1] - ph[1])
        left = rp[:, 0] <= ph[0]
        order = np.lexsort((d, ~left))
        chosen = -1
        for pos in order:
            v = int(r[pos])
            pv = pts[v]
            if not _wedge_contains(pv, pts[r[pos - 1]], pts[r[(pos + 1) % len(r)]], ph):
                continue
            if v != h and not _wedge_contains(ph, h_prev, h_next, pv):
                continue
            keep = (ea != v) & (eb != v) & (ea != h) & (eb != h)
            if _segment_blocked(pv, ph, pts[ea[keep]], pts[eb[keep]]):
                continue
            chosen = int(pos)
            break
        if chosen < 0:
            raise _Stuck(f"no bridge found for the hole with leftmost vertex ({ph[0]:g}, {ph[1]:g})")
        loop = hole[k:] + hole[:k]
        ring = ring[: chosen + 1] + loop + [h, ring[chosen]] + ring[chosen + 1 :]
    # zero-length bridges (a hole touching the ring) leave repeated ids side by side
    out = [v for i, v in enumerate(ring) if v != ring[i - 1]]
    return out


class _Cell:
    """The current cell: point ids, CCW; its open diagonal is ids[-1] -> ids[0], i.e. ring c -> a."""

    def __init__(self, ids: list[int], a: int, c: int) -> None:
        self.ids = deque(ids)
        self.a = a  # ring positions of the diagonal's ends (ring: a -> c)
        self.c = c
        self.cost: float | None = None  # l_m of the cell, computed when a merge is first weighed


class _EarClipper:
    def __init__(self, pts: np.ndarray, ring: list[int], cost: Callable[[list[int]], float], start: np.ndarray):
        self.pts = pts
        self.cost = cost
        self.uid = np.asarray(ring, dtype=np.int64)
        n = len(ring)
        self.n = n
        self.X = pts[self.uid, 0].copy()
        self.Y = pts[self.uid, 1].copy()
        self.prev = [(i - 1) % n for i in range(n)]
        self.next = [(i + 1) % n for i in range(n)]
        self.alive = np.ones(n, dtype=bool)
        self.count = n
        span = float(np.ptp(pts[:, 0]) + np.ptp(pts[:, 1])) if len(pts) else 1.0
        self.tol = 1e-12 * max(span, 1e-300)
        self.strict = False
        d = np.hypot(self.X - start[0], self.Y - start[1])
        self.anchor = int(np.argmin(d))
        self.cells: list[list[int]] = []

    # ----- ring operations ----------------------------------------------------------------

    def _remove(self, b: int) -> None:
        a, c = self.prev[b], self.next[b]
        self.next[a] = c
        self.prev[c] = a
        self.alive[b] = False
        self.count -= 1

    def _ear_status(self, b: int) -> int:
        a, c = self.prev[b], self.next[b]
        ua, ub, uc = self.uid[a], self.uid[b], self.uid[c]
        if ua in (ub, uc) or ub == uc:
            return _DEGENERATE
        xs, ys = self.X, self.Y
        ax, ay, bx, by, cx, cy = xs[a], ys[a], xs[b], ys[b], xs[c], ys[c]
        l1 = math.hypot(bx - ax, by - ay)
        l2 = math.hypot(cx - bx, cy - by)
        cr = _orient(ax, ay, bx, by, cx, cy)
        if abs(cr) <= 1e-14 * l1 * l2:
            return _DEGENERATE
        if cr < 0:
            return _NOT
        if self.count <= 3:
            return _EAR
        # every other vertex must lie outside the closed triangle (signed distances to its sides)
        t = -self.tol if not self.strict else self.tol
        lo_x, hi_x = min(ax, bx, cx) + t, max(ax, bx, cx) - t
        lo_y, hi_y = min(ay, by, cy) + t, max(ay, by, cy) - t
        k = np.flatnonzero((xs >= lo_x) & (xs <= hi_x) & (ys >= lo_y) & (ys <= hi_y) & self.alive)
        if len(k) <= 3:  # a, b and c themselves
            u = self.uid[k]
            if not np.any((u != ua) & (u != ub) & (u != uc)):
                return _EAR
        u = self.uid[k]
        k = k[(u != ua) & (u != ub) & (u != uc)]
        if not len(k):
            return _EAR
        px, py = xs[k], ys[k]
        lca = math.hypot(ax - cx, ay - cy)
        inside = (
            (_orient(ax, ay, bx, by, px, py) >= t * l1)
            & (_orient(bx, by, cx, cy, px, py) >= t * l2)
            & (_orient(cx, cy, ax, ay, px, py) >= t * lca)
        )
        return _NOT if inside.any() else _EAR

    def _tri_area(self, a: int, b: int, c: int) -> float:
        X, Y = self.X, self.Y
        return 0.5 * _orient(X[a], Y[a], X[b], Y[b], X[c], Y[c])

    # ----- the algorithm ------------------------------------------------------------------

    def run(self) -> list[list[int]]:
        cur: _Cell | None = None
        while self.count >= 3:
            if cur is not None and not (self.alive[cur.a] and self.alive[cur.c] and self.next[cur.a] == cur.c):
                cur = self._close(cur)
            if cur is None:
                cur = self._new_cell_near(self.anchor)
                continue
            cur = self._grow(cur)
        if cur is not None:
            self._close(cur)
        return self.cells

    def _close(self, cur: _Cell) -> None:
        ids = clean_cycle(list(cur.ids), self.pts)
        if len(ids) >= 3 and cycle_area(ids, self.pts) > 0:
            self.cells.append(ids)
        return None

    def _degenerate_at_diagonal(self, cur: _Cell, b: int) -> _Cell | None:
        """Drop a zero-area vertex at an end of the current diagonal.

        A repeated point (a bridge's two copies meeting) just goes. A collinear one changes the
        diagonal's length, so the current cell is closed: gluing ears onto a cell whose side has
        grown along a straight line needs junction tests at vertices that are no longer its ends.
        """
        nb = self.next[b] if b == cur.c else self.prev[b]
        if self.uid[nb] == self.uid[b]:
            self._remove(nb)
            return cur
        self._remove(b)
        self.anchor = nb
        return self._close(cur)

    def _grow(self, cur: _Cell) -> _Cell | None:
        """One step of Algorithm 1: clip one of the ears next to the current cell's diagonal."""
        pts, uid = self.pts, self.uid
        options = []
        for b in (cur.a, cur.c) if self.count > 3 else (cur.a,):
            st = self._ear_status(b)
            if st == _DEGENERATE:
                return self._degenerate_at_diagonal(cur, b)
            if st == _EAR:
                options.append(b)
        if not options:
            self.anchor = cur.c
            self._close(cur)
            return None
        best = None  # (saving, ear vertex, merged ids, merged cost)
        tris = []
        for b in options:
            pa, nb = self.prev[b], self.next[b]
            tri = [int(uid[pa]), int(uid[b]), int(uid[nb])]
            tris.append((b, tri))
            ids = cur.ids
            if b == cur.a:  # prepend pa: junctions at the cell's last vertex (c) and at a
                ok = convex_at(pts, ids[-2], ids[-1], tri[0]) and convex_at(pts, tri[0], ids[0], ids[1])
                merged = [tri[0], *ids] if ok else None
            else:  # append nc: junctions at c and at the cell's first vertex (a)
                ok = convex_at(pts, ids[-2], ids[-1], tri[2]) and convex_at(pts, tri[2], ids[0], ids[1])
                merged = [*ids, tri[2]] if ok else None
            if merged is None:
                continue
            if cur.cost is None:
                cur.cost = self.cost(list(ids))
            lt = self.cost(tri)
            lm = self.cost(merged)
            saving = cur.cost + lt - lm
            if saving >= -(1e-9 * (cur.cost + lt) + 1e-12) and (best is None or saving > best[0]):
                best = (saving, b, merged, lm)
        if best is not None:
            _, b, merged, lm = best
            if b == cur.a:
                cur.ids.appendleft(merged[0])
                cur.a = self.prev[b]
            else:
                cur.ids.append(merged[-1])
                cur.c = self.next[b]
            cur.cost = lm
            self._remove(b)
            return cur
        # no merge: the larger ear starts the new current cell
        b, tri = max(tris, key=lambda t: self._tri_area(self.prev[t[0]], t[0], self.next[t[0]]))
        self._close(cur)
        return self._start(b, tri)

    def _start(self, b: int, tri: list[int]) -> _Cell:
        a, c = self.prev[b], self.next[b]
        self._remove(b)
        self.anchor = c
        return _Cell(tri, a, c)

    def _new_cell_near(self, anchor: int) -> _Cell | None:
        """Clip the ear nearest ``anchor`` along the ring as a new cell (zero-area ones on the way go)."""
        for strict in (False, True):
            self.strict = strict
            if not self.alive[anchor]:
                anchor = int(np.flatnonzero(self.alive)[0])
            fwd, bwd = anchor, self.prev[anchor]
            for _ in range(self.count + 1):
                for b in (fwd, bwd):
                    if not self.alive[b]:
                        continue
                    st = self._ear_status(b)
                    if st == _DEGENERATE:
                        self._remove(b)
                        self.strict = False
                        return None
                    if st == _EAR:
                        self.strict = False
                        return self._start(b, [int(self.uid[self.prev[b]]), int(self.uid[b]), int(self.uid[self.next[b]])])
                fwd, bwd = self.next[fwd], self.prev[bwd]
        raise _Stuck(f"no ear among the {self.count} remaining vertices")


def cdt_cells(area: Polygon, pts: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """The area's constrained Delaunay triangles (GEOS) as CCW cycles of point ids."""
    ids = {(float(x), float(y)): i for i, (x, y) in enumerate(pts)}
    extra: list[tuple[float, float]] = []
    cells = []
    for tri in shapely.get_parts(shapely.constrained_delaunay_triangles(area)):
        c = np.asarray(tri.exterior.coords)[:-1]
        cyc = []
        for x, y in c:
            key = (float(x), float(y))
            if key not in ids:
                ids[key] = len(pts) + len(extra)
                extra.append(key)
            cyc.append(ids[key])
        if len(set(cyc)) < 3:
            continue
        p = np.vstack([pts, np.asarray(extra).reshape(-1, 2)]) if extra else pts
        a = cycle_area(cyc, p)
        if a < 0:
            cyc.reverse()
        if a != 0:
            cells.append(cyc)
    if extra:
        pts = np.vstack([pts, np.asarray(extra)])
    return pts, cells


class MSAEarClip(Decomposer):
    """Convex cells by the paper's Algorithm 1: ear clipping started at the vertex nearest the start
    point, each ear merged into the current cell when the result is convex and the MSA cost (Eq. 4)
    does not grow; holes bridged to the outer ring first; then adjacent convex cells merged greedily
    under the same criterion. Every cell is convex; the cells partition the area exactly."""

    name = "msa_ear_clip"
    description = "the paper's convex decomposition: ear clipping from the start point with MSA-cost merging"
    Params = MSAEarClipParams

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        rings = oriented_rings(area)
        if not rings:
            return []
        pts, ring_ids = point_table(rings)
        pattern, spacing, width = context.pattern, context.spacing, context.coverage_width

        memo: dict[tuple[int, ...], float] = {}

        def cost(ids) -> float:
            key = tuple(ids)
            if key not in memo:
                memo[key] = float(pattern.cost(Polygon(pts[list(key)]), spacing, width))
            return memo[key]

        start = np.asarray(context.start, dtype=float).reshape(2)
        try:
            ring = bridge_holes(pts, ring_ids[0], ring_ids[1:])
            cells = _EarClipper(pts, ring, cost, start).run()
        except _Stuck as exc:
            log.warning("msa_ear_clip: ear clipping failed (%s); merging a constrained Delaunay triangulation", exc)
            pts, cells = cdt_cells(area, pts)
            c0 = np.array([pts[c].mean(axis=0) for c in cells])
            order = np.argsort(np.hypot(c0[:, 0] - start[0], c0[:, 1] - start[1]))
            cells = [cells[i] for i in order]
        cells = finish_cells(cells, pts)
        if self.params.post_merge:
            cells = greedy_merge(cells, pts, cost, self.params.merge_slack_m)
        if self.params.merge_concavity > 0:
            tol = self.params.merge_concavity * width
            cells = greedy_merge(cells, pts, cost, self.params.merge_slack_m + 2 * spacing, max_concavity=tol)
        return [Polygon(pts[c]) for c in cells]
