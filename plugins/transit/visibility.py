"""Exact shortest transit links for a point robot: a visibility graph over the area's reflex vertices.

Why this is the default transit: for a holonomic/point robot in polygonal free space the
shortest path is a polyline bending only at reflex vertices, so the graph is both exact
(optimal length, links exactly collision-free) and cheaper than a sampling-based planner, whose
shortcutting cannot change homotopy and whose discrete validity checks can cut hole corners
(docs/results.md compares them). Use ``ompl`` for car-like (Dubins / Reeds-Shepp) robots.

Construction (once per area in :meth:`Visibility.prepare`): the graph vertices are the reflex
vertices of free space (outer-ring vertices with an interior angle > 180 deg and hole vertices
convex seen from the hole). An edge joins two vertices when the segment lies in the area
(vectorised ``shapely.covers`` on a prepared, 1e-7-scaled buffer of the area) and is tangent at
both ends (a shortest path never turns into an obstacle's cone, which prunes most pairs before
the exact test). A query adds its points as a source (outgoing edges only) and as sinks
(incoming edges only), plus direct source-target edges where the segment is free, then runs one
multi-source ``scipy.sparse.csgraph.dijkstra``: the whole 4n x 4n cost matrix of a stitching
problem is one call.
"""

from __future__ import annotations

import numpy as np
import shapely
from pydantic import Field
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon

from covplan.errors import PlanningError
from covplan.interfaces import Options, TransitPlanner
from covplan_plugins.transit._blocked import OutsideRaster

_CHUNK = 200_000  # segments per vectorised covers() call (bounds memory)
_BLOCK = 1 << 20  # pair-matrix elements per block of the vectorised tangent tests
_RASTER_MIN_SEGMENTS = 50_000  # a batch this large builds the raster's quick "no" (~25 ms) ...
_RASTER_USE_SEGMENTS = 256  # ... which then serves batches of at least this many


class VisibilityParams(Options):
    tolerance: float = Field(
        1e-7, gt=0, description="buffer of the area for the segment tests, as a fraction of its coordinate scale"
    )
    raster: bool = Field(
        True,
        description="once a batch of 50 000 segments is tested, reject segments through a pixel wholly "
        "outside the area before the exact test (the same graph, far fewer GEOS calls on large maps)",
    )


def reflex_vertices(area: Polygon) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, previous, next) of every free-space reflex vertex, each (m, 2).

    Rings are oriented so free space lies on their left (outer CCW, holes CW); a vertex is reflex
    for free space where the ring turns right.
    """
    pts, prv, nxt = [], [], []
    rings = [(area.exterior, True)] + [(r, False) for r in area.interiors]
    for ring, outer in rings:
        p = np.asarray(ring.coords, dtype=float)[:-1]
        if len(p) < 3:
            continue
        if ring.is_ccw != outer:
            p = p[::-1]
        a, b = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
        d1, d2 = p - a, b - p
        cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
        scale = np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1)
        r = cross < -1e-12 * scale
        pts.append(p[r])
        prv.append(a[r])
        nxt.append(b[r])
    if not pts:
        z = np.zeros((0, 2))
        return z, z, z
    return np.vstack(pts), np.vstack(prv), np.vstack(nxt)


def _separates(dx: np.ndarray, dy: np.ndarray, u: np.ndarray, eps: float) -> np.ndarray:
    """True where the line along (dx, dy) through a reflex vertex separates its two ring
    neighbours, given as offsets ``u`` (k, 4) = (prev - v, next - v) broadcast along the rows of
    dx, dy: a shortest path can bend at a vertex only along a line that does not (it would turn
    into the obstacle's cone). ``eps`` is the slack of the two cross products."""
    s1 = dx * u[:, 1:2] - dy * u[:, 0:1]
    s2 = dx * u[:, 3:4] - dy * u[:, 2:3]
    return (np.minimum(s1, s2) < -eps) & (np.maximum(s1, s2) > eps)


def tangent_pairs(v: np.ndarray, prv: np.ndarray, nxt: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """(i, j), i < j: the reflex-vertex pairs whose joining line is tangent at both ends.

    :func:`_separates` at both ends, evaluated in row blocks of the upper triangle: memory is
    bounded by the block, not by the m^2 / 2 pairs, and only survivors are materialised (a
    2562-vertex free space: 3.3 M pairs, 0.2 s instead of 1.9 s with index arrays of all pairs).
    """
    m = len(v)
    u = np.hstack([prv - v, nxt - v])
    out_i, out_j = [], []
    block = max(1, _BLOCK // max(m, 1))
    for r0 in range(0, m - 1, block):
        r1 = min(m - 1, r0 + block)
        c0 = r0 + 1
        dx = v[None, c0:, 0] - v[r0:r1, 0:1]
        dy = v[None, c0:, 1] - v[r0:r1, 1:2]
        bad = _separates(dx, dy, u[r0:r1], eps)
        bad |= _separates(dx.T, dy.T, u[c0:], eps).T
        rows = np.arange(r0, r1)[:, None]
        cols = np.arange(c0, m)[None, :]
        ii, jj = np.nonzero(~bad & (cols > rows))
        out_i.append(ii + r0)
        out_j.append(jj + c0)
    if not out_i:
        return np.zeros(0, int), np.zeros(0, int)
    return np.concatenate(out_i), np.concatenate(out_j)


class ReflexGraph:
    """The visibility graph of an area's reflex vertices, and the visibility tests of points
    against them: segments inside the (slightly buffered) area, tangent at their vertex ends. A
    point's visible vertices are cached, as stitching asks about the same cell corners again."""

    def __init__(self, area: Polygon, tolerance: float, raster: bool) -> None:
        self.area, self.use_raster = area, raster
        scale = max(1.0, max(abs(c) for c in area.bounds))
        self.free = area.buffer(tolerance * scale, join_style="mitre")
        shapely.prepare(self.free)
        self.raster: OutsideRaster | None = None
        self.v, self.prv, self.nxt = reflex_vertices(area)
        m = len(self.v)
        x0, y0, x1, y1 = area.bounds
        self.eps = 1e-12 * (abs(x1 - x0) + abs(y1 - y0) + 1.0) ** 2  # cross-product slack of the tangent tests
        self.u = np.hstack([self.prv - self.v, self.nxt - self.v])
        rows, cols, w = np.zeros(0, int), np.zeros(0, int), np.zeros(0)
        if m > 1:
            i, j = tangent_pairs(self.v, self.prv, self.nxt, self.eps)
            vis = self.segments_free(self.v[i], self.v[j])
            i, j = i[vis], j[vis]
            d = np.linalg.norm(self.v[i] - self.v[j], axis=1)
            rows, cols, w = np.concatenate([i, j]), np.concatenate([j, i]), np.concatenate([d, d])
        self.graph = (rows, cols, w)
        self.pv_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def segments_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Vectorised: does each segment a[i]-b[i] lie in the (buffered) area? Segments through a
        pixel wholly outside it (:class:`OutsideRaster`, on large areas) are not; the rest get
        the exact test."""
        out = np.zeros(len(a), dtype=bool)
        todo = np.arange(len(a))
        if self.raster is None and self.use_raster and len(a) >= _RASTER_MIN_SEGMENTS:
            self.raster = OutsideRaster(self.area)  # built once a batch is worth it (~25 ms)
        if self.raster is not None and len(a) >= _RASTER_USE_SEGMENTS:
            todo = todo[~self.raster.blocked(a, b)]
        for s in range(0, len(todo), _CHUNK):
            k = todo[s : s + _CHUNK]
            out[k] = shapely.covers(self.free, shapely.linestrings(np.stack([a[k], b[k]], axis=1)))
        return out

    def points_to_vertices(
        self, pts: np.ndarray, restrict: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(point index, vertex index, length) of every free, tangent point-vertex segment.

        Per point the answer is cached (stitching asks about the same cell corners again and
        again); the uncached points are tested together, in blocks, vectorised."""
        m = len(self.v)
        if m == 0 or len(pts) == 0:
            return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
        keys = [q.tobytes() for q in np.ascontiguousarray(pts, dtype=float)]
        todo = [k for k, key in enumerate(keys) if key not in self.pv_cache]
        if todo:
            new = pts[todo]
            block = max(1, _BLOCK // m)
            pp, vv = [], []
            for r0 in range(0, len(new), block):
                q = new[r0 : r0 + block]
                dx = q[:, 0][:, None] - self.v[None, :, 0]  # vertex -> point, per vertex column
                dy = q[:, 1][:, None] - self.v[None, :, 1]
                bad = _separates(dx.T, dy.T, self.u, self.eps).T
                a, b = np.nonzero(~bad)
                pp.append(a + r0)
                vv.append(b)
            p, v = np.concatenate(pp), np.concatenate(vv)
            d = np.linalg.norm(new[p] - self.v[v], axis=1)
            same = d <= 1e-12
            free = np.ones(len(p), dtype=bool)
            free[~same] = self.segments_free(new[p[~same]], self.v[v[~same]])
            p, v, d = p[free], v[free], d[free]
            lo = np.searchsorted(p, np.arange(len(new)))
            hi = np.searchsorted(p, np.arange(len(new)), side="right")
            for k, a, b in zip(todo, lo, hi, strict=True):
                self.pv_cache[keys[k]] = (v[a:b], d[a:b])
        if len(self.pv_cache) > 200_000:  # bound memory on very long sessions
            self.pv_cache.clear()
            return self.points_to_vertices(pts)
        got = [self.pv_cache[key] for key in keys]
        if restrict is not None:
            allowed = np.zeros(m, dtype=bool)
            allowed[restrict] = True
            got = [(gv[allowed[gv]], gd[allowed[gv]]) for gv, gd in got]
        counts = np.array([len(g[0]) for g in got], dtype=int)
        p = np.repeat(np.arange(len(pts)), counts)
        v = np.concatenate([g[0] for g in got]) if got else np.zeros(0, int)
        d = np.concatenate([g[1] for g in got]) if got else np.zeros(0)
        return p, v.astype(int, copy=False), d

    def check_points(self, pts: np.ndarray) -> None:
        inside = shapely.covers(self.free, shapely.points(pts))
        if not inside.all():
            q = pts[np.argmin(inside)]
            raise PlanningError(
                f"transit point ({q[0]:.3f}, {q[1]:.3f}) is outside the area; links must start and end inside it"
            )

    def visible(self, pts: np.ndarray, sub: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(point index, vertex index, length) of free, tangent segments from each point to the
        vertices ``sub``: from the cache where the point is in it, else tested now (not cached)."""
        keys = [q.tobytes() for q in np.ascontiguousarray(pts, dtype=float)]
        if all(k in self.pv_cache for k in keys):
            return self.points_to_vertices(pts, restrict=sub)
        p, v = np.nonzero(np.ones((len(pts), len(sub)), dtype=bool))
        v = sub[v]
        dx, dy = pts[p, 0] - self.v[v, 0], pts[p, 1] - self.v[v, 1]
        ok = ~_separates(dx[:, None], dy[:, None], self.u[v], self.eps)[:, 0]
        p, v = p[ok], v[ok]
        d = np.linalg.norm(pts[p] - self.v[v], axis=1)
        same = d <= 1e-12
        free = np.ones(len(p), dtype=bool)
        free[~same] = self.segments_free(pts[p[~same]], self.v[v[~same]])
        return p[free], v[free], d[free]


class Visibility(TransitPlanner):
    """Shortest collision-free polyline for a point robot (exact), via a reflex-vertex
    visibility graph built once per area and multi-source Dijkstra per query batch."""

    name = "visibility"
    description = "exact shortest links around holes (reflex-vertex visibility graph + Dijkstra); the default"
    Params = VisibilityParams

    # ----- preparation --------------------------------------------------------------------

    def prepare(self, area: Polygon, seed: int) -> None:
        super().prepare(area, seed)
        self.reflex = ReflexGraph(area, self.params.tolerance, self.params.raster)
        self._cache: dict[bytes, np.ndarray] = {}

    @property
    def n_graph_vertices(self) -> int:
        return len(self.reflex.v)

    @property
    def n_graph_edges(self) -> int:
        return len(self.reflex.graph[0]) // 2

    # ----- queries ------------------------------------------------------------------------

    def _solve(self, sources: np.ndarray, targets: np.ndarray, predecessors: bool = False):
        """Dijkstra from every source over graph + sources (out-edges) + targets (in-edges).

        Visibility is symmetric, so point-vertex and point-point segments are tested once over
        the union of the source and target points (stitching passes the same cell corners as
        both), each unordered pair once.
        """
        sources = np.asarray(sources, dtype=float).reshape(-1, 2)
        targets = np.asarray(targets, dtype=float).reshape(-1, 2)
        self.reflex.check_points(np.vstack([sources, targets]))
        m, ns, nt = len(self.reflex.v), len(sources), len(targets)
        pts, inv = np.unique(np.vstack([sources, targets]), axis=0, return_inverse=True)
        inv = inv.ravel()
        s_u, t_u = inv[:ns], inv[ns:]
        nu = len(pts)
        r0, c0, w0 = self.reflex.graph
        pp, pv, pd = self.reflex.points_to_vertices(pts)
        # point -> vertex edges of each source / target node, through its union index
        order = np.argsort(pp, kind="stable")
        pp, pv, pd = pp[order], pv[order], pd[order]
        lo = np.searchsorted(pp, np.arange(nu))
        hi = np.searchsorted(pp, np.arange(nu), side="right")

        def expand(u_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            counts = hi[u_idx] - lo[u_idx]
            node = np.repeat(np.arange(len(u_idx)), counts)
            pos = np.concatenate([np.arange(lo[u], hi[u]) for u in u_idx]) if len(u_idx) else np.zeros(0, int)
            return node, pv[pos], pd[pos]

        sp, sv, sd = expand(s_u)
        tp, tv, td = expand(t_u)
        # direct point-point visibility over the needed unordered union pairs
        need = np.zeros((nu, nu), dtype=bool)
        need[np.minimum.outer(s_u, t_u), np.maximum.outer(s_u, t_u)] = True
        i, j = np.nonzero(np.triu(need, 1))
        vis = np.eye(nu, dtype=bool)
        free = self.reflex.segments_free(pts[i], pts[j])
        vis[i[free], j[free]] = True
        vis[j[free], i[free]] = True
        si, ti = np.nonzero(vis[np.ix_(s_u, t_u)])
        dd = np.linalg.norm(sources[si] - targets[ti], axis=1)
        # zero-length edges vanish in a sparse matrix: lift them to a tiny positive weight
        tiny = 1e-300
        rows = np.concatenate([r0, m + sp, tv, m + si])
        cols = np.concatenate([c0, sv, m + ns + tp, m + ns + ti])
        w = np.maximum(np.concatenate([w0, sd, td, dd]), tiny)
        n = m + ns + nt
        g = coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
        res = dijkstra(g, directed=True, indices=m + np.arange(ns), return_predecessors=predecessors)
        return res, m, ns

    def cost_matrix(self, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
        sources = np.asarray(sources, dtype=float).reshape(-1, 2)
        targets = np.asarray(targets, dtype=float).reshape(-1, 2)
        us, inv_s = np.unique(sources, axis=0, return_inverse=True)
        ut, inv_t = np.unique(targets, axis=0, return_inverse=True)
        dist, m, ns = self._solve(us, ut)
        c = dist[:, m + ns :]
        c[c < 1e-200] = 0.0
        if np.isinf(c).any():
            raise PlanningError("some transit points cannot be connected inside the area (disconnected free space)")
        return c[inv_s.ravel()][:, inv_t.ravel()]

    def segments_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Vectorised: is the straight segment a[i]-b[i] inside the area (an exact transit)?"""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        out = np.all(a == b, axis=1)
        if (~out).any():
            out[~out] = self.reflex.segments_free(a[~out], b[~out])
        return out

    def pair_costs(self, a: np.ndarray, b: np.ndarray, bound: np.ndarray | float | None = None) -> np.ndarray:
        """Exact transit cost of every pair a[i] -> b[i] (elementwise, not a matrix).

        A free segment costs its length; a blocked one bends at reflex vertices: one multi-source
        Dijkstra from the distinct blocked sources over graph + source out-edges, then per pair
        the cheapest of the target's visible vertices. Equal to :meth:`cost_matrix` entries, at a
        cost that grows with the number of pairs rather than sources x targets.

        With ``bound`` (per pair or one number), a blocked pair whose cost is not below it may
        come back as ``inf`` ("at least the bound"): only reflex vertices inside the ellipse
        |a v| + |v b| < bound can be on such a path, so only those are tested (a nearest-first
        search that already holds a cheaper candidate asks exactly this).
        """
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        out = np.linalg.norm(a - b, axis=1)
        if not len(a):
            return out
        self.reflex.check_points(np.vstack([a, b]))
        free = self.segments_free(a, b)
        blocked = np.flatnonzero(~free)
        if not len(blocked):
            return out
        if bound is not None:
            lim = np.broadcast_to(np.asarray(bound, dtype=float), (len(a),))[blocked]
            if np.isfinite(lim).all():
                out[blocked] = self._bounded(a[blocked], b[blocked], lim)
                return out
        else:
            # most detours are short: try the ellipse of 1.5 x the straight distance first (exact
            # where the path is shorter), the full graph only for the rest
            got = self._bounded(a[blocked], b[blocked], 1.5 * out[blocked] + 1e-9)
            done = np.isfinite(got)
            out[blocked[done]] = got[done]
            blocked = blocked[~done]
            if not len(blocked):
                return out
        us, s_of = np.unique(a[blocked], axis=0, return_inverse=True)
        ut, t_of = np.unique(b[blocked], axis=0, return_inverse=True)
        s_of, t_of = s_of.ravel(), t_of.ravel()
        m, ns = len(self.reflex.v), len(us)
        r0, c0, w0 = self.reflex.graph
        sp, sv, sd = self.reflex.points_to_vertices(us)
        g = coo_matrix(
            (np.maximum(np.concatenate([w0, sd]), 1e-300), (np.concatenate([r0, m + sp]), np.concatenate([c0, sv]))),
            shape=(m + ns, m + ns),
        ).tocsr()
        dist = dijkstra(g, directed=True, indices=m + np.arange(ns))[:, :m]  # (ns, m)
        tp, tv, td = self.reflex.points_to_vertices(ut)
        # per blocked pair: every visible vertex of its target
        order = np.argsort(tp, kind="stable")
        tp, tv, td = tp[order], tv[order], td[order]
        lo = np.searchsorted(tp, np.arange(len(ut)))
        cnt = np.searchsorted(tp, np.arange(len(ut)), side="right") - lo
        k = cnt[t_of]
        pair = np.repeat(np.arange(len(blocked)), k)
        start = np.repeat(lo[t_of] - np.cumsum(k) + k, k) + np.arange(k.sum())
        cand = dist[s_of[pair], tv[start]] + td[start]
        best = np.full(len(blocked), np.inf)
        np.minimum.at(best, pair, cand)
        if np.isinf(best).any():
            raise PlanningError("some transit points cannot be connected inside the area (disconnected free space)")
        out[blocked] = best
        return out

    def _bounded(self, a: np.ndarray, b: np.ndarray, lim: np.ndarray) -> np.ndarray:
        """Costs of blocked pairs, exact where below ``lim``, else inf; per distinct source, over
        the reflex vertices inside the pairs' ellipses only (uncached visibility tests)."""
        out = np.full(len(a), np.inf)
        m = len(self.reflex.v)
        if m == 0:
            return out
        r0, c0, w0 = self.reflex.graph
        us, s_of = np.unique(a, axis=0, return_inverse=True)
        for si in range(len(us)):
            rows = np.flatnonzero(s_of.ravel() == si)
            s, t, u = us[si], b[rows], lim[rows] * (1 + 1e-12) + 1e-12
            ds = np.hypot(self.reflex.v[:, 0] - s[0], self.reflex.v[:, 1] - s[1])
            dt = np.hypot(self.reflex.v[None, :, 0] - t[:, 0:1], self.reflex.v[None, :, 1] - t[:, 1:2])  # (k, m)
            inside = (ds[None, :] + dt) < u[:, None]
            sub = np.flatnonzero(inside.any(axis=0))
            if not len(sub):
                continue
            sp, sv, sd = self.reflex.visible(s[None, :], sub)
            if not len(sv):
                continue
            keep = np.zeros(m, dtype=bool)
            keep[sub] = True
            e = keep[r0] & keep[c0]
            g = coo_matrix((np.maximum(np.concatenate([w0[e], sd]), 1e-300),
                            (np.concatenate([r0[e], np.full(len(sv), m)]), np.concatenate([c0[e], sv]))),
                           shape=(m + 1, m + 1)).tocsr()
            dist = dijkstra(g, directed=True, indices=m, limit=float(u.max()))[:m]
            tp, tv, td = self.reflex.visible(t, sub)
            best = np.full(len(rows), np.inf)
            np.minimum.at(best, tp, dist[tv] + td)
            best[best >= u] = np.inf
            out[rows] = best
        return out

    def cost(self, a: np.ndarray, b: np.ndarray) -> float:
        return float(self.cost_matrix(np.asarray(a).reshape(1, 2), np.asarray(b).reshape(1, 2))[0, 0])

    def link(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float).reshape(2)
        b = np.asarray(b, dtype=float).reshape(2)
        key = np.concatenate([a, b]).tobytes()
        if key in self._cache:
            return self._cache[key].copy()
        seg = np.array([a, b])
        if np.allclose(a, b, atol=1e-12) or self.reflex.segments_free(a.reshape(1, 2), b.reshape(1, 2))[0]:
            self.reflex.check_points(seg)
            return seg
        (dist, pred), m, _ = self._solve(a.reshape(1, 2), b.reshape(1, 2), predecessors=True)
        goal = m + 1
        if np.isinf(dist[0, goal]):
            raise PlanningError(
                f"no transit inside the area from ({a[0]:.3f}, {a[1]:.3f}) to ({b[0]:.3f}, {b[1]:.3f})"
            )
        chain = [goal]
        while chain[-1] != m:
            chain.append(int(pred[0, chain[-1]]))
        nodes = chain[::-1]
        pts = [a] + [self.reflex.v[k] for k in nodes[1:-1]] + [b]
        path = np.asarray(pts, dtype=float)
        self._cache[key] = path
        return path.copy()
