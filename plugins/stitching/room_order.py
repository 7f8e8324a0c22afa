"""Cells in the decomposition's order (a room-wise decomposition's), each cell's variant chosen
jointly for the shortest route."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from pydantic import Field

from covplan.interfaces import Options, Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit
from covplan_plugins.stitching._tsp import endpoint_table, pair_costs, point_costs, variant_lengths


def hop_costs(transit: TransitPlanner, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Transit costs from every point of ``a`` to every point of ``b``: the straight distance
    where the segment lies in the transit's space (a transit is never shorter, and is that
    segment there), the transit planner's cost for the rest."""
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    straight = np.linalg.norm(a[:, None] - b[None, :], axis=2)
    space = getattr(transit, "area", None)
    if space is None:
        return point_costs(transit, a, b)
    segs = np.stack([np.broadcast_to(a[:, None], (len(a), len(b), 2)), np.broadcast_to(b[None, :], (len(a), len(b), 2))],
                    axis=2).reshape(-1, 2, 2)
    shapely.prepare(space)
    free = shapely.covers(space, shapely.linestrings(segs)).reshape(len(a), len(b)) | (straight <= 1e-12)
    if free.all():
        return straight
    out = straight.copy()
    rows = np.flatnonzero(~free.all(axis=1))
    cols = np.flatnonzero(~free.all(axis=0))
    sub = point_costs(transit, a[rows], b[cols])
    out[np.ix_(rows, cols)] = np.where(free[np.ix_(rows, cols)], straight[np.ix_(rows, cols)], sub)
    return out


def chain_hops(patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner,
               pairs: Sequence[tuple[int, int]]) -> dict[tuple[int, int], np.ndarray]:
    """Transit costs (4 x 4: the first cell's variants' ends to the second's starts) of every pair
    of consecutive cells in ``pairs`` (-1 standing for the start point: its row repeated), asked
    of the transit in one elementwise batch where it answers such queries (the visibility
    transit: free segments cost their length, the blocked ones share one search), else pair by
    pair (:func:`hop_costs`)."""
    pairs = list(dict.fromkeys(pairs))
    if not pairs:
        return {}
    st, en = endpoint_table(patterns)
    s0 = np.broadcast_to(np.asarray(start, dtype=float).reshape(1, 2), (4, 2))
    ends = np.stack([s0 if a < 0 else en[a] for a, _ in pairs])  # (P, 4, 2)
    starts = np.stack([st[b] for _, b in pairs])
    if getattr(transit, "pair_costs", None) is None:
        return {pair: hop_costs(transit, ends[k], starts[k]) for k, pair in enumerate(pairs)}
    a = np.repeat(ends, 4, axis=1).reshape(-1, 2)  # row i of each block: end i to every start
    b = np.tile(starts, (1, 4, 1)).reshape(-1, 2)
    c = pair_costs(transit, a, b).reshape(len(pairs), 4, 4)
    return {pair: c[k] for k, pair in enumerate(pairs)}


def order_variants(patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner,
                   order: Sequence[int] | None = None,
                   hops: dict[tuple[int, int], np.ndarray] | None = None) -> tuple[list[Visit], float]:
    """Every cell in ``order`` (default as given), with the variants (one of four per cell) that
    make the shortest route: transits between consecutive cells plus each variant's own length,
    solved exactly by dynamic programming over the chain (16 transit costs per consecutive pair,
    taken from ``hops`` where given, see :func:`chain_hops`). Also that route's cost."""
    order = list(range(len(patterns))) if order is None else list(order)
    n = len(order)
    if n == 0:
        return [], 0.0
    need = [(-1, order[0])] + list(zip(order[:-1], order[1:], strict=True))
    hops = dict(hops or {})
    missing = [q for q in need if q not in hops]
    if missing:
        hops.update(chain_hops(patterns, start, transit, missing))
    w = variant_lengths(patterns)
    cost = hops[(-1, order[0])][0] + w[order[0]]
    back = np.zeros((n, 4), dtype=int)
    for i in range(1, n):
        a, b = order[i - 1], order[i]
        total = cost[:, None] + hops[(a, b)]  # (4 previous variants, 4 variants)
        back[i] = np.argmin(total, axis=0)
        cost = total[back[i], np.arange(4)] + w[b]
    k = int(np.argmin(cost))
    best = float(cost[k])
    variants = [k]
    for i in range(n - 1, 0, -1):
        k = int(back[i, k])
        variants.append(k)
    return [Visit(c, v) for c, v in zip(order, variants[::-1], strict=True)], best


def local_reorder(patterns: Sequence[CellPattern], start: np.ndarray, window: int = 6,
                  passes: int = 5, budget: float = 120.0) -> list[int]:
    """The given order improved by moving single cells at most ``window`` places (within a room's
    run of cells, as a room-wise decomposition emits them), each move judged by the route's
    length over the best variants with straight hops (forward and backward dynamic programmes:
    a move costs only the few cells it touches). At most ``passes`` sweeps over the cells, so
    that the result does not depend on the machine's speed; ``budget`` seconds only guard."""
    import time

    n = len(patterns)
    order = list(range(n))
    if n < 3:
        return order
    st, en = endpoint_table(patterns)
    w = variant_lengths(patterns)
    s0 = np.asarray(start, dtype=float)

    def hop(a: int, b: int) -> np.ndarray:
        return np.linalg.norm(en[a][:, None] - st[b][None, :], axis=2)

    def first(c: int) -> np.ndarray:
        return np.linalg.norm(st[c] - s0, axis=1) + w[c]

    def tables(t: list[int]) -> tuple[np.ndarray, np.ndarray]:
        f = np.zeros((n, 4))
        f[0] = first(t[0])
        for i in range(1, n):
            f[i] = (f[i - 1][:, None] + hop(t[i - 1], t[i])).min(axis=0) + w[t[i]]
        b = np.zeros((n, 4))
        b[-1] = w[t[-1]]
        for i in range(n - 2, -1, -1):
            b[i] = w[t[i]] + (hop(t[i], t[i + 1]) + b[i + 1][None, :]).min(axis=1)
        return f, b

    def through(f_prev: np.ndarray | None, prev_cell: int, seq: list[int], b_next: np.ndarray | None,
                nxt: int | None) -> float:
        cur = first(seq[0]) if f_prev is None else (f_prev[:, None] + hop(prev_cell, seq[0])).min(axis=0) + w[seq[0]]
        for a, c in zip(seq[:-1], seq[1:], strict=True):
            cur = (cur[:, None] + hop(a, c)).min(axis=0) + w[c]
        if b_next is None:
            return float(cur.min())
        return float((cur[:, None] + hop(seq[-1], nxt) + b_next[None, :]).min())

    deadline = time.perf_counter() + budget
    f, b = tables(order)
    total = float(f[-1].min())
    improved, sweeps = True, 0
    while improved and sweeps < passes and time.perf_counter() < deadline:
        improved, sweeps = False, sweeps + 1
        for i in range(n):
            for j in range(max(0, i - window), min(n, i + window + 1)):
                if j == i:
                    continue
                lo, hi = min(i, j), max(i, j)
                seg = order[lo:hi + 1]
                new = seg[1:] + seg[:1] if j > i else seg[-1:] + seg[:-1]
                prev_cell = order[lo - 1] if lo > 0 else -1
                cost = through(f[lo - 1] if lo > 0 else None, prev_cell, new, b[hi + 1] if hi + 1 < n else None,
                               order[hi + 1] if hi + 1 < n else None)
                if cost < total - 1e-9:
                    order[lo:hi + 1] = new
                    f, b = tables(order)
                    total = float(f[-1].min())
                    improved = True
                    break
            if time.perf_counter() > deadline:
                break
    return order


def _dp_tables(order: list[int], hops: dict, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward f[i, k] (the best route from the start through order[i] left in variant k) and
    backward b[i, k] (order[i] entered in variant k, on to the end) over real hop costs."""
    n = len(order)
    f = np.zeros((n, 4))
    f[0] = hops[(-1, order[0])][0] + w[order[0]]
    for i in range(1, n):
        f[i] = (f[i - 1][:, None] + hops[(order[i - 1], order[i])]).min(axis=0) + w[order[i]]
    b = np.zeros((n, 4))
    b[-1] = w[order[-1]]
    for i in range(n - 2, -1, -1):
        b[i] = w[order[i]] + (hops[(order[i], order[i + 1])] + b[i + 1][None, :]).min(axis=1)
    return f, b


def _through(seg: list[int], prev: int | None, f_prev: np.ndarray | None, nxt: int | None,
             b_next: np.ndarray | None, hops: dict, w: np.ndarray) -> float:
    """The route's cost with ``seg`` between a fixed prefix (ending at cell ``prev`` with forward
    costs ``f_prev``; None: the start) and suffix (from ``nxt`` with backward costs ``b_next``)."""
    cur = hops[(-1, seg[0])][0] + w[seg[0]] if prev is None else (
        (f_prev[:, None] + hops[(prev, seg[0])]).min(axis=0) + w[seg[0]])
    for a, c in zip(seg[:-1], seg[1:], strict=True):
        cur = (cur[:, None] + hops[(a, c)]).min(axis=0) + w[c]
    if nxt is None:
        return float(cur.min())
    return float((cur[:, None] + hops[(seg[-1], nxt)] + b_next[None, :]).min())


def window_improve(patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner,
                   order: list[int], hops: dict, window: int = 7, passes: int = 2,
                   budget: float = 240.0) -> list[int]:
    """``order`` improved window by window: the ``window`` consecutive cells of each window are
    re-ordered, with their variants, by exact Held-Karp between the fixed route before and after
    them (on straight hops, which never exceed the transits), and a new order is kept where the
    route with the real transits (asked of ``transit`` for the new pairs only) is shorter; at most
    ``passes`` sweeps over the windows (the result does not depend on the machine's speed), and
    none begun after ``budget`` seconds. ``hops`` (real 4 x 4 hop costs by cell pair) is filled
    in as pairs are asked."""
    import time

    from covplan_plugins.stitching._tsp import INF, held_karp

    n = len(order)
    if n < 3 or window < 3:
        return order
    order = list(order)
    st, en = endpoint_table(patterns)
    w = variant_lengths(patterns)
    s0 = np.asarray(start, dtype=float).reshape(1, 2)
    deadline = time.perf_counter() + budget
    f, b = _dp_tables(order, hops, w)
    stride = max(1, window // 2)
    improved, sweeps = True, 0
    while improved and sweeps < passes and time.perf_counter() < deadline:
        improved, sweeps = False, sweeps + 1
        for lo in range(0, n - 2, stride):
            if time.perf_counter() > deadline:
                break
            hi = min(n, lo + window)
            seg = order[lo:hi]
            k = len(seg)
            prev = order[lo - 1] if lo > 0 else None
            nxt = order[hi] if hi < n else None
            ends = en[seg]  # (k, 4, 2)
            starts = st[seg]
            # straight-hop tables of the window plus a dummy last node carrying the way on
            e = np.full((k + 1, 4, k + 1, 4), INF)
            d = np.linalg.norm(ends[:, :, None, None, :] - starts[None, None, :, :, :], axis=-1)
            e[:k, :, :k, :] = d + w[seg][None, None, :, :]
            e[np.arange(k), :, np.arange(k), :] = INF
            if nxt is None:
                e[:k, :, k, 0] = 0.0
            else:
                out = np.linalg.norm(ends[:, :, None, :] - st[nxt][None, None, :, :], axis=-1)
                e[:k, :, k, 0] = (out + b[hi][None, None, :]).min(axis=2)
            v0 = np.full((k + 1, 4), INF)
            if prev is None:
                v0[:k] = np.linalg.norm(starts - s0[None], axis=-1) + w[seg]
            else:
                into = np.linalg.norm(en[prev][:, None, None, :] - starts[None], axis=-1)  # (4, k, 4)
                v0[:k] = (f[lo - 1][:, None, None] + into).min(axis=0) + w[seg]
            got, _, _ = held_karp(v0, e)
            new = [seg[i] for i in got if i < k]
            if new == seg:
                continue
            need = [(-1 if prev is None else prev, new[0]), *zip(new[:-1], new[1:], strict=True)]
            if nxt is not None:
                need.append((new[-1], nxt))
            missing = [q for q in need if q not in hops]
            if missing:
                hops.update(chain_hops(patterns, start, transit, missing))
            args = (prev, f[lo - 1] if lo > 0 else None, nxt, b[hi] if hi < n else None, hops, w)
            if _through(new, *args) < _through(seg, *args) - 1e-9:
                order[lo:hi] = new
                f, b = _dp_tables(order, hops, w)
                improved = True
    return order


class RoomOrderParams(Options):
    window: int = Field(
        6, ge=0, le=50, description="a cell may move this many places from where the decomposition put it "
        "(0: the decomposition's order exactly); the moved order is kept only where its route is shorter"
    )
    exact_window: int = Field(
        7, ge=0, le=11, description="then each run of this many consecutive cells is re-ordered exactly "
        "(Held-Karp with the variants) where the real route gets shorter; 0: off"
    )
    passes: int = Field(2, ge=1, le=20, description="sweeps of the exact windows over the order")


class RoomOrder(Stitcher):
    """Keeps the decomposition's cell order, which the ``rooms`` decomposition makes one open path
    through the rooms (each room's cells together), up to local moves: a cell may move ``window``
    places where the route over the best variants (straight hops) gets shorter, the moved order
    kept only if its route with real transits is. Each cell's pattern variant is chosen for the
    shortest route (exact over the order). A decomposition that emits cells in no particular order
    is better served by ``optimal`` or ``modified_tsp``."""

    Params = RoomOrderParams
    name = "room_order"
    description = "cells in decomposition order (rooms: room by room), variants jointly best for that order"

    def stitch(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
        n = len(patterns)
        if n == 0:
            return []
        given = list(range(n))
        moved = local_reorder(patterns, start, self.params.window)
        # the hops of both orders in one batch (they share most pairs)
        pairs = [(-1, 0), (-1, moved[0]), *zip(given[:-1], given[1:], strict=True),
                 *zip(moved[:-1], moved[1:], strict=True)]
        hops = chain_hops(patterns, start, transit, pairs)
        visits, cost = order_variants(patterns, start, transit, given, hops)
        if moved != given:
            other, other_cost = order_variants(patterns, start, transit, moved, hops)
            if other_cost < cost:
                visits, cost = other, other_cost
        if self.params.exact_window >= 3 and n >= 3:
            order = window_improve(patterns, start, transit, [v.cell for v in visits], hops,
                                   self.params.exact_window, self.params.passes)
            better, better_cost = order_variants(patterns, start, transit, order, hops)
            if better_cost < cost - 1e-9:
                visits = better
        return visits
