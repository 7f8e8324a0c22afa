"""Cells in the decomposition's order (a room-wise decomposition's), each cell's variant chosen
jointly for the shortest route."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely

from covplan.interfaces import Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit
from covplan_plugins.stitching._tsp import endpoint_table, point_costs, variant_lengths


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


def order_variants(patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
    """Every cell in the given order, with the variants (one of four per cell) that make the
    shortest route: transits between consecutive cells plus each variant's own length, solved
    exactly by dynamic programming over the chain (16 transit costs per consecutive pair)."""
    n = len(patterns)
    if n == 0:
        return []
    st, en = endpoint_table(patterns)
    w = variant_lengths(patterns)
    cost = hop_costs(transit, np.asarray(start, dtype=float)[None, :], st[0])[0] + w[0]
    back = np.zeros((n, 4), dtype=int)
    for i in range(1, n):
        hop = hop_costs(transit, en[i - 1], st[i])  # (4 previous variants, 4 variants)
        total = cost[:, None] + hop
        back[i] = np.argmin(total, axis=0)
        cost = total[back[i], np.arange(4)] + w[i]
    k = int(np.argmin(cost))
    variants = [k]
    for i in range(n - 1, 0, -1):
        k = int(back[i, k])
        variants.append(k)
    return [Visit(i, v) for i, v in enumerate(variants[::-1])]


class RoomOrder(Stitcher):
    """Keeps the decomposition's cell order, which the ``rooms`` decomposition makes one open path
    through the rooms (each room's cells together, from its entry door toward its exit door), and
    picks each cell's pattern variant for the shortest route (exact over that order). The order is
    not improved across cells: a decomposition that emits cells in no particular order is better
    served by ``optimal`` or ``modified_tsp``."""

    name = "room_order"
    description = "cells in decomposition order (rooms: room by room), variants jointly best for that order"

    def stitch(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
        return order_variants(patterns, start, transit)
