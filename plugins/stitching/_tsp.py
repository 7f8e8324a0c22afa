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
    middle of the cell's middle sweep line, which always lies in it."""
    out = []
    for p in patterns:
        c = p.cell.centroid
        if not p.cell.covers(c):
            c = p.cell.representative_point()
        xy = (c.x, c.y)
        if free is not None and p.lines and not free.covers(c):
            mid = p.lines[len(p.lines) // 2]
            xy = tuple((mid[0] + mid[1]) / 2.0)
        out.append(xy)
    return np.asarray(out, dtype=float).reshape(-1, 2)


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
