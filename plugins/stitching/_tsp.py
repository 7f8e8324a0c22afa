"""Shared machinery of the TSP stitchers: cost tables and a generalised-TSP solver.

A stitching problem is an open *generalised* TSP: ``n`` cells, each swept in one of ``K``
variants (K = 4 boustrophedon start/end pairs, or K = 1 for a plain TSP over cell centres).
With ``v0[c, k]`` the cost of entering cell ``c`` in variant ``k`` first (transit from the start
point plus the variant's own length) and ``E[c, k, d, l]`` the cost of going on from cell ``c``
left in variant ``k`` to cell ``d`` swept in variant ``l`` (transit plus ``d``'s own length),
a route's cost is ``v0[o0, k0] + sum E[o_i, k_i, o_i+1, k_i+1]``.

* :func:`held_karp` is exact: DP over (visited set, last cell, its variant), vectorised per
  popcount layer with numpy; 2^n * n * K states (12 cells x 4 variants: 196 608, ~0.1 s).
* :func:`local_search` improves an order: 2-opt moves are evaluated *exactly with the variants
  re-optimised* in one vectorised sweep per segment length (min-plus products of the 4 x 4
  blocks over every window), Or-opt moves (segments of 1-3 cells moved next to one of their
  nearest cells, either way round) by batched Viterbi; variants come from :func:`viterbi`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from shapely.geometry import Point

from covplan.interfaces import TransitPlanner
from covplan.types import CellPattern, Visit

INF = np.inf


# ----- cost tables ----------------------------------------------------------------------------


def endpoint_table(patterns: Sequence[CellPattern]) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends), each (n, 4, 2): the start and end point of every cell's four variants."""
    st = np.array([[p.endpoints(k)[0] for k in range(4)] for p in patterns], dtype=float).reshape(-1, 4, 2)
    en = np.array([[p.endpoints(k)[1] for k in range(4)] for p in patterns], dtype=float).reshape(-1, 4, 2)
    return st, en


def variant_lengths(patterns: Sequence[CellPattern]) -> np.ndarray:
    """(n, 4) length of every variant's own polyline (sweeps, turns, spurs)."""
    out = np.zeros((len(patterns), 4))
    for c, p in enumerate(patterns):
        for k in range(4):
            v = p.variant(k)
            out[c, k] = float(np.linalg.norm(np.diff(v, axis=0), axis=1).sum()) if len(v) > 1 else 0.0
    return out


def point_costs(transit: TransitPlanner, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Transit costs (around holes) between point sets, computed once over their unique points."""
    s = np.asarray(sources, dtype=float).reshape(-1, 2)
    t = np.asarray(targets, dtype=float).reshape(-1, 2)
    us, inv_s = np.unique(s, axis=0, return_inverse=True)
    ut, inv_t = np.unique(t, axis=0, return_inverse=True)
    c = np.asarray(transit.cost_matrix(us, ut), dtype=float)
    return c[inv_s.ravel()][:, inv_t.ravel()]


def transit_blocks(
    patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner
) -> tuple[np.ndarray, np.ndarray]:
    """(s0, A): s0[c, k] start point -> start of (c, k); A[c, k, d, l] end of (c, k) -> start
    of (d, l): the paper's 4n x 4n matrix as (n, 4, n, 4) blocks, diagonal blocks infinite."""
    st, en = endpoint_table(patterns)
    n = len(patterns)
    src = np.vstack([np.asarray(start, dtype=float).reshape(1, 2), en.reshape(-1, 2)])
    c = point_costs(transit, src, st.reshape(-1, 2))
    s0 = c[0].reshape(n, 4)
    a = c[1:].reshape(n, 4, n, 4).copy()
    a[np.arange(n), :, np.arange(n), :] = INF
    return s0, a


def gtsp_tables(
    patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner
) -> tuple[np.ndarray, np.ndarray]:
    """(v0, E) of the route-length objective (transits plus each variant's own length)."""
    s0, a = transit_blocks(patterns, start, transit)
    w = variant_lengths(patterns)
    return s0 + w, a + w[None, None, :, :]


def route_cost(visits: Sequence[Visit], v0: np.ndarray, e: np.ndarray) -> float:
    """The objective value of a list of visits."""
    if not visits:
        return 0.0
    total = float(v0[visits[0].cell, visits[0].variant])
    for p, q in zip(visits[:-1], visits[1:], strict=True):
        total += float(e[p.cell, p.variant, q.cell, q.variant])
    return total


def representative_points(patterns: Sequence[CellPattern], free=None) -> np.ndarray:
    """A point inside each cell: its centroid, or shapely's representative point when the
    centroid falls outside (non-convex cell). With ``free`` (the transit planner's space, which
    may be the area shrunk by the robot's clearance), a centre outside it is replaced by the
    middle of the cell's middle sweep line, or where that is outside it too, by the pattern's
    first start point (transit space always holds the pattern ends)."""
    out = []
    for p in patterns:
        c = p.cell.centroid
        if not p.cell.covers(c):
            c = p.cell.representative_point()
        xy = (c.x, c.y)
        if free is not None and p.lines and not free.covers(c):
            mid = p.lines[len(p.lines) // 2]
            xy = tuple((mid[0] + mid[1]) / 2.0)
            if not free.covers(Point(xy)):  # a line passing a hole closer than the transit clearance
                xy = tuple(p.endpoints(0)[0])  # pattern ends always lie in the transit space
        out.append(xy)
    return np.asarray(out, dtype=float).reshape(-1, 2)


# ----- lazy exact costs (many cells) -----------------------------------------------------------


def pair_costs(transit: TransitPlanner, a: np.ndarray, b: np.ndarray, bound: float | None = None) -> np.ndarray:
    """Exact transit cost of every pair a[i] -> b[i]: the transit's own elementwise query when it
    has one (the visibility transit: free segments cost their length, only blocked ones run
    Dijkstra), else entries of its cost matrix over the distinct points. With ``bound``, costs
    not below it may be returned as inf (the caller only needs to know they are not below)."""
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if not len(a):
        return np.zeros(0)
    fast = getattr(transit, "pair_costs", None)
    if fast is not None:
        if bound is not None and np.isfinite(bound):
            return np.asarray(fast(a, b, bound=bound), dtype=float)
        return np.asarray(fast(a, b), dtype=float)
    us, inv_a = np.unique(a, axis=0, return_inverse=True)
    ut, inv_b = np.unique(b, axis=0, return_inverse=True)
    c = np.asarray(transit.cost_matrix(us, ut), dtype=float)
    return c[inv_a.ravel(), inv_b.ravel()]


def lazy_argmin(
    transit: TransitPlanner, origin: np.ndarray, targets: np.ndarray, alive: np.ndarray, block: int = 16
) -> tuple[int, float]:
    """(index, cost) of the cheapest alive target from ``origin`` by exact transit cost, ties to
    the lowest index, exactly as an argmin over a full cost row would pick it.

    Euclidean distance is a lower bound of every transit cost (a path is never shorter than the
    straight segment) and equals it when the segment is free, so targets are tried nearest first,
    ``block`` at a time, until the next lower bound exceeds the best exact cost found."""
    d = np.linalg.norm(targets - np.asarray(origin, dtype=float).reshape(1, 2), axis=1)
    d[~alive] = INF
    order = np.argsort(d, kind="stable")
    n_alive = int(alive.sum())
    best_cost, best_idx = INF, -1
    pos = 0
    free_of = getattr(transit, "segments_free", None)
    o = np.asarray(origin, dtype=float).reshape(1, 2)
    while pos < n_alive and d[order[pos]] <= best_cost:
        cand = order[pos : min(pos + block, n_alive)]
        cand = cand[d[cand] <= best_cost]
        c = d[cand].copy()
        if free_of is not None:
            # free segments cost their length: only blocked ones still below the best need a path
            blocked = ~np.asarray(free_of(np.repeat(o, len(cand), axis=0), targets[cand]), dtype=bool)
            free_best = min(best_cost, float(c[~blocked].min()) if (~blocked).any() else INF)
            need = blocked & (c <= free_best)
            c[blocked & ~need] = INF
            if need.any():
                # a blocked target matters only if it beats the best so far: a bounded query
                c[need] = pair_costs(transit, np.repeat(o, int(need.sum()), axis=0), targets[cand[need]],
                                     bound=free_best)
        else:
            c = pair_costs(transit, np.repeat(o, len(cand), axis=0), targets[cand])
        low = float(c.min()) if len(c) else INF
        if low < best_cost:
            best_cost, best_idx = low, int(cand[c == low].min())
        elif low == best_cost and low < INF:
            best_idx = min(best_idx, int(cand[c == low].min()))
        pos += block
        block *= 2
    return best_idx, best_cost


def lazy_greedy(
    starts: np.ndarray, ends: np.ndarray, origin: np.ndarray, transit: TransitPlanner
) -> list[Visit]:
    """The nearest-start greedy over (cell, variant) of :func:`modified_tsp_visits`, exact, without
    the full matrix: from the origin the cheapest start of any cell, then from that variant's end
    the cheapest start of an unvisited cell, ... ``starts``/``ends`` are (n, K, 2)."""
    n, k = starts.shape[:2]
    flat = starts.reshape(-1, 2)
    alive = np.ones(n * k, dtype=bool)
    current = np.asarray(origin, dtype=float).reshape(2)
    visits: list[Visit] = []
    for _ in range(n):
        idx, _ = lazy_argmin(transit, current, flat, alive)
        c, v = divmod(idx, k)
        visits.append(Visit(c, v))
        alive[c * k : (c + 1) * k] = False
        current = ends[c, v]
    return visits


class LazyCosts:
    """A symmetric cost table over points whose entries start as lower bounds (Euclidean) and
    become exact transit costs on demand, batched: local search evaluates moves on it and only
    accepts one after the links it adds are exact (lazy correction of the chosen links)."""

    def __init__(self, transit: TransitPlanner, pts: np.ndarray) -> None:
        self.transit = transit
        self.pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        diff = self.pts[:, None, :] - self.pts[None, :, :]
        self.d = np.sqrt((diff**2).sum(axis=2))
        self.exact = np.eye(len(self.pts), dtype=bool)

    def ensure(self, i: np.ndarray, j: np.ndarray) -> bool:
        """Make entries (i, j) exact; True when any of them changed (was only a bound)."""
        i, j = np.asarray(i, dtype=int).ravel(), np.asarray(j, dtype=int).ravel()
        todo = ~self.exact[i, j]
        if not todo.any():
            return False
        key = np.unique(np.column_stack((np.minimum(i[todo], j[todo]), np.maximum(i[todo], j[todo]))), axis=0)
        c = pair_costs(self.transit, self.pts[key[:, 0]], self.pts[key[:, 1]])
        changed = bool(np.any(c > self.d[key[:, 0], key[:, 1]] + 1e-12))
        self.d[key[:, 0], key[:, 1]] = c
        self.d[key[:, 1], key[:, 0]] = c
        self.exact[key[:, 0], key[:, 1]] = True
        self.exact[key[:, 1], key[:, 0]] = True
        return changed

    def neighbours(self, k: int) -> np.ndarray:
        """(n, k) each point's k nearest others by the current table (made exact first)."""
        n = len(self.pts)
        k = min(k, n - 1)
        dd = self.d.copy()
        np.fill_diagonal(dd, INF)
        near = np.argpartition(dd, k - 1, axis=1)[:, :k] if k > 0 else np.zeros((n, 0), int)
        self.ensure(np.repeat(np.arange(n), k), near.ravel())
        dd = self.d.copy()
        np.fill_diagonal(dd, INF)
        return np.take_along_axis(near, np.argsort(np.take_along_axis(dd, near, axis=1), axis=1), axis=1)


def _two_opt_moves(t: np.ndarray, pos: np.ndarray, near: np.ndarray, d: np.ndarray):
    """Every neighbour-list 2-opt move of an open path with t[0] fixed: (gain, i, j, a, b, c, e)
    arrays; reversing t[i+1..j] replaces links (t[i], t[i+1]), (t[j], t[j+1]) by (a, b), (c, e)
    (c, e = -1 when j is the last position: that link does not exist)."""
    n = len(t)
    x = np.repeat(np.arange(n), near.shape[1])
    y = near.ravel()
    px, py = pos[x], pos[y]
    lo, hi = np.minimum(px, py), np.maximum(px, py)
    ok = hi > lo + 1
    out = []
    for shift in (0, 1):  # the new neighbour link joins t[i], t[j] or t[i+1], t[j+1]
        i, j = lo - shift, hi - shift
        m = ok & (i >= 0)
        i, j = i[m], j[m]
        tail = j < n - 1
        ti, ti1, tj = t[i], t[i + 1], t[j]
        tj1 = np.where(tail, t[np.minimum(j + 1, n - 1)], -1)
        old = d[ti, ti1] + np.where(tail, d[tj, np.maximum(tj1, 0)], 0.0)
        new = d[ti, tj] + np.where(tail, d[ti1, np.maximum(tj1, 0)], 0.0)
        out.append((old - new, i, j, ti, tj, np.where(tail, ti1, -1), tj1))
    return tuple(np.concatenate([o[k] for o in out]) for k in range(7))


def _or_opt_moves(t: np.ndarray, pos: np.ndarray, near: np.ndarray, d: np.ndarray):
    """Neighbour-list Or-opt moves of an open path with t[0] fixed: a segment of 1-3 cells moved
    next to a near cell of its first or last one (after or before it), either way round, all
    scored in one broadcast per segment length. Returns (gain, i, s, p, rev, links): the segment
    t[i..i+s-1] goes after position p of the path without it, reversed when ``rev``; ``links``
    (k, 3, 2) are the links the move adds (-1 where a link does not exist)."""
    n, kn = len(t), near.shape[1]
    res = []
    for s in (1, 2, 3):
        if s >= n - 1:
            break
        i = np.arange(1, n - s + 1)[None, :, None, None, None]  # axes: end, i, neighbour, side, rev
        f, last, prev = t[i], t[i + s - 1], t[i - 1]
        has_next = i + s < n
        nxt = np.where(has_next, t[np.minimum(i + s, n - 1)], -1)
        nx0 = np.maximum(nxt, 0)
        removed = d[prev, f] + np.where(has_next, d[last, nx0] - d[prev, nx0], 0.0)
        anchor = np.where(np.arange(2)[:, None, None, None, None] == 0, f, last)  # (2, L, 1, 1, 1)
        b = near[anchor[:, :, 0, 0, 0], :][..., None, None]  # (2, L, K, 1, 1)
        pb = pos[b]
        side = np.arange(2)[None, None, None, :, None]
        px = pb - side  # insert on the link (t[px], t[px + 1])
        valid = ~((pb >= i) & (pb < i + s)) & (px >= 0) & ~((px >= i - 1) & (px <= i + s - 1))
        has_y = px + 1 < n
        x = t[np.clip(px, 0, n - 1)]
        y = np.where(has_y, t[np.clip(px + 1, 0, n - 1)], -1)
        y0 = np.maximum(y, 0)
        rev = np.arange(2, dtype=bool)[None, None, None, None, :]
        head = np.where(rev, last, f)  # joins x
        tail = np.where(rev, f, last)  # joins y
        added = d[x, head] + np.where(has_y, d[tail, y0] - d[x, y0], 0.0)
        shape = (2, len(i[0, :, 0, 0, 0]), kn, 2, 2)
        gain = np.broadcast_to(removed - added, shape)
        valid = np.broadcast_to(valid, shape)
        bc = [np.broadcast_to(q, shape)[valid] for q in (i, x, head, tail, y, prev, nxt, has_y, has_next, px, rev)]
        ii, xx, hh, tt, yy, pv, nx, hy, hn, pxx, rr = bc
        links = np.stack([np.stack([xx, hh], 1), np.stack([np.where(hy, tt, -1), yy], 1),
                          np.stack([np.where(hn, pv, -1), nx], 1)], axis=1)
        p_new = np.where(pxx < ii, pxx, pxx - s)
        res.append((gain[valid], ii, np.full(len(ii), s), p_new, rr, links))
    if not res:
        z = np.zeros(0, dtype=int)
        return np.zeros(0), z, z, z, z.astype(bool), np.zeros((0, 3, 2), int)
    return tuple(np.concatenate([r[k] for r in res]) for k in range(6))


def sparse_local_search(
    order: Sequence[int], costs: LazyCosts, time_budget: float = 10.0, n_near: int = 10
) -> list[int]:
    """2-opt and Or-opt on an open path (first node fixed) over ``n_near`` nearest-neighbour
    candidate lists, O(n k) numpy work per move instead of O(n^2). Moves are scored on the lazy
    table (exact on candidate pairs, lower bounds elsewhere); the best one is accepted only once
    every link it adds is exact and it still gains, so the result's links are all exact."""
    t = np.asarray(order, dtype=int).copy()
    n = len(t)
    if n < 3:
        return list(t)
    deadline = time.perf_counter() + time_budget
    near = costs.neighbours(n_near)
    costs.ensure(t[:-1], t[1:])
    pos = np.empty(n, dtype=int)
    while time.perf_counter() < deadline:
        pos[t] = np.arange(n)
        total = float(costs.d[t[:-1], t[1:]].sum())
        tol = 1e-9 * max(1.0, total)
        g2, i2, j2, a2, b2, c2, e2 = _two_opt_moves(t, pos, near, costs.d)
        k2 = int(np.argmax(g2)) if len(g2) else -1
        if k2 >= 0 and g2[k2] > tol:
            li = np.array([a2[k2], c2[k2]])
            lj = np.array([b2[k2], e2[k2]])
            keep = li >= 0
            if costs.ensure(li[keep], lj[keep]):
                continue  # a bound was too optimistic: score again
            i, j = int(i2[k2]), int(j2[k2])
            t[i + 1 : j + 1] = t[i + 1 : j + 1][::-1].copy()
            continue
        g3, i3, s3, p3, r3, l3 = _or_opt_moves(t, pos, near, costs.d)
        k3 = int(np.argmax(g3)) if len(g3) else -1
        if k3 < 0 or g3[k3] <= tol:
            break
        links = l3[k3]
        keep = links[:, 0] >= 0
        if costs.ensure(links[keep, 0], links[keep, 1]):
            continue
        i, s, p = int(i3[k3]), int(s3[k3]), int(p3[k3])
        seg = t[i : i + s][::-1] if r3[k3] else t[i : i + s]
        rest = np.concatenate([t[:i], t[i + s :]])
        t = np.concatenate([rest[: p + 1], seg, rest[p + 1 :]])
    return list(t)


# ----- exact: Held-Karp -----------------------------------------------------------------------


def held_karp(v0: np.ndarray, e: np.ndarray) -> tuple[list[int], list[int], float]:
    """Exact open generalised TSP: (order, variants, cost). O(2^n n^2 K^2), vectorised per layer."""
    n, k = v0.shape
    if n == 0:
        return [], [], 0.0
    full = (1 << n) - 1
    dp = np.full((1 << n, n, k), INF)
    parent = np.full((1 << n, n, k), -1, dtype=np.int32)
    for c in range(n):
        dp[1 << c, c] = v0[c]
    masks = np.arange(1 << n)
    pop = np.array([bin(m).count("1") for m in range(1 << n)])
    flat_e = e.reshape(n * k, n, k)
    for size in range(2, n + 1):
        layer = masks[pop == size]
        for c in range(n):
            sel = layer[(layer >> c) & 1 == 1]
            prev = dp[sel ^ (1 << c)].reshape(len(sel), n * k)  # (m, nK)
            cand = prev[:, :, None] + flat_e[None, :, c, :]  # (m, nK, K)
            best = np.argmin(cand, axis=1)
            dp[sel, c] = np.take_along_axis(cand, best[:, None, :], axis=1)[:, 0, :]
            parent[sel, c] = best
    last = int(np.argmin(dp[full].ravel()))
    cost = float(dp[full].ravel()[last])
    order, variants = [], []
    mask, node = full, last
    while node >= 0:
        c, v = divmod(node, k)
        order.append(c)
        variants.append(v)
        nxt = int(parent[mask, c, v])
        mask ^= 1 << c
        node = nxt if mask else -1
    return order[::-1], variants[::-1], cost


# ----- per-order variant DP -------------------------------------------------------------------


def viterbi(order: Sequence[int], v0: np.ndarray, e: np.ndarray) -> tuple[list[int], float]:
    """Best variants for a fixed order (exact): (variants, cost)."""
    order = list(order)
    n = len(order)
    if n == 0:
        return [], 0.0
    f = v0[order[0]].copy()
    back = []
    for i in range(1, n):
        cand = f[:, None] + e[order[i - 1], :, order[i], :]
        back.append(np.argmin(cand, axis=0))
        f = cand.min(axis=0)
    kk = [int(np.argmin(f))]
    for b in reversed(back):
        kk.append(int(b[kk[-1]]))
    return kk[::-1], float(f.min())


def batch_cost(orders: np.ndarray, v0: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Exact cost (variants optimised) of every order in a (B, n) array."""
    f = v0[orders[:, 0]]
    for i in range(1, orders.shape[1]):
        blk = e[orders[:, i - 1], :, orders[:, i], :]  # (B, K, K)
        f = (f[:, :, None] + blk).min(axis=1)
    return f.min(axis=1)


def _forward_backward(order: np.ndarray, v0: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, k = len(order), v0.shape[1]
    f = np.empty((n, k))
    b = np.zeros((n, k))
    f[0] = v0[order[0]]
    for i in range(1, n):
        f[i] = (f[i - 1][:, None] + e[order[i - 1], :, order[i], :]).min(axis=0)
    for i in range(n - 2, -1, -1):
        b[i] = (e[order[i], :, order[i + 1], :] + b[i + 1][None, :]).min(axis=1)
    return f, b


# ----- heuristics -----------------------------------------------------------------------------


def nearest_neighbour(v0: np.ndarray, e: np.ndarray) -> list[int]:
    """Greedy order: cheapest first node, then cheapest unvisited node from the last one."""
    n, k = v0.shape
    c, v = divmod(int(np.argmin(v0)), k)
    order, seen = [c], np.zeros(n, dtype=bool)
    seen[c] = True
    for _ in range(n - 1):
        row = e[c, v].copy()
        row[seen] = INF
        c, v = divmod(int(np.argmin(row)), k)
        order.append(c)
        seen[c] = True
    return order


def _best_two_opt(order: np.ndarray, v0: np.ndarray, e: np.ndarray) -> tuple[float, int, int]:
    """The best reversal (gain, i, j) of positions i..j, variants re-optimised exactly."""
    n, k = len(order), v0.shape[1]
    f, b = _forward_backward(order, v0, e)
    base = float(f[-1].min())
    best = (0.0, -1, -1)
    ident = np.full((k, k), INF)
    np.fill_diagonal(ident, 0.0)
    r = np.broadcast_to(ident, (n, k, k)).copy()  # R_0(i): windows of length 0
    for length in range(1, n):
        m = n - length
        i = np.arange(m)
        j = i + length
        step = e[order[j], :, order[j - 1], :]  # (m, K, K): variant at pi_j -> pi_{j-1}
        r = (step[:, :, :, None] + r[:m][:, None, :, :]).min(axis=2)  # (m, K, K): pi_j -> pi_i
        left = np.empty((m, k))
        left[i == 0] = v0[order[j[i == 0]]]
        ii = i[i > 0]
        if len(ii):
            left[i > 0] = (f[ii - 1][:, :, None] + e[order[ii - 1], :, order[ii + length], :]).min(axis=1)
        vec = (left[:, :, None] + r).min(axis=1)  # (m, K) at pi_i
        cost = np.empty(m)
        tail = j < n - 1
        cost[~tail] = vec[~tail].min(axis=1)
        if tail.any():
            it, jt = i[tail], j[tail]
            t = (e[order[it], :, order[jt + 1], :] + b[jt + 1][:, None, :]).min(axis=2)
            cost[tail] = (vec[tail] + t).min(axis=1)
        q = int(np.argmin(cost))
        gain = base - float(cost[q])
        if gain > best[0]:
            best = (gain, int(i[q]), int(j[q]))
    return best


def _or_opt_candidates(order: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Orders obtained by moving 1-3 consecutive cells next to one of their nearest cells."""
    n = len(order)
    pos = np.empty(n, dtype=int)
    pos[order] = np.arange(n)
    out = []
    for s in (1, 2, 3):
        if s >= n:
            break
        for i in range(n - s + 1):
            seg = order[i : i + s]
            rest = np.concatenate([order[:i], order[i + s :]])
            rpos = np.empty(n, dtype=int)
            rpos[rest] = np.arange(len(rest))
            targets = set()
            for c in (seg[0], seg[-1]):
                for d in near[c]:
                    if d in seg:
                        continue
                    p = rpos[d]
                    targets.update((p, p + 1))  # insert before or after d
            targets.add(0)
            for t in targets:
                if t == i:
                    continue
                for sg in (seg, seg[::-1]):
                    out.append(np.concatenate([rest[:t], sg, rest[t:]]))
    return np.array(out, dtype=int) if out else np.zeros((0, n), dtype=int)


def local_search(
    order: Sequence[int], v0: np.ndarray, e: np.ndarray, time_budget: float = 10.0, n_near: int = 8
) -> list[int]:
    """2-opt (exact, vectorised) and Or-opt until no move improves or the time budget is spent."""
    order = np.asarray(order, dtype=int)
    n = len(order)
    if n < 3:
        return list(order)
    deadline = time.perf_counter() + time_budget
    closeness = e.min(axis=3).min(axis=1)  # (n, n) cheapest hop c -> d
    closeness = np.minimum(closeness, closeness.T)
    np.fill_diagonal(closeness, INF)
    near = np.argsort(closeness, axis=1)[:, : min(n_near, n - 1)]
    current = float(batch_cost(order[None, :], v0, e)[0])
    while time.perf_counter() < deadline:
        gain, i, j = _best_two_opt(order, v0, e)
        if gain > 1e-9 * max(1.0, abs(current)):
            order[i : j + 1] = order[i : j + 1][::-1].copy()
            current -= gain
            continue
        cand = _or_opt_candidates(order, near)
        if not len(cand):
            break
        costs = batch_cost(cand, v0, e)
        q = int(np.argmin(costs))
        if costs[q] < current - 1e-9 * max(1.0, abs(current)):
            order = cand[q].copy()
            current = float(costs[q])
            continue
        break
    return list(order)


def to_visits(order: Sequence[int], variants: Sequence[int]) -> list[Visit]:
    return [Visit(int(c), int(k)) for c, k in zip(order, variants, strict=True)]
