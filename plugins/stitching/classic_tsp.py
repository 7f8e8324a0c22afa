"""The paper's baseline stitching: a TSP over cell centres, then the nearest entry per cell."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import Field

from covplan.interfaces import Options, Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit
from covplan_plugins.stitching._tsp import (
    INF,
    LazyCosts,
    endpoint_table,
    held_karp,
    lazy_argmin,
    lazy_greedy,
    local_search,
    nearest_neighbour,
    point_costs,
    representative_points,
    sparse_local_search,
)


class ClassicTspParams(Options):
    exact_limit: int = Field(12, ge=1, le=14, description="Held-Karp up to this many cells, heuristic above")
    time_budget: float = Field(10.0, gt=0, description="seconds for 2-opt/Or-opt above exact_limit")
    dense_limit: int = Field(
        100,
        ge=1,
        description="up to this many cells the heuristic works on the full centre cost matrix (2-opt over "
        "all pairs); above, on k-nearest candidate lists with exact costs computed lazily",
    )
    n_near: int = Field(10, ge=2, description="candidate-list length above dense_limit")


class ClassicTsp(Stitcher):
    """Open TSP over the cells' centres (transit costs, so around holes), starting at the cell
    whose centre is cheapest to reach from the start point: exact Held-Karp up to
    ``exact_limit`` cells, nearest neighbour + 2-opt/Or-opt above (over all pairs up to
    ``dense_limit`` cells; above, over ``n_near`` nearest-neighbour candidate lists, as LKH does,
    with exact transit costs only for candidates and for the links a move would add). Each cell
    is then entered at the variant whose start point is cheapest to reach from the previous exit."""

    name = "classic_tsp"
    description = "the paper's baseline: TSP over cell centres, each cell entered at its nearest start"
    Params = ClassicTspParams

    def order(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[int]:
        """The centre tour (cell indices), first cell fixed by the start point."""
        n = len(patterns)
        centres = representative_points(patterns, getattr(transit, "area", None))
        if n > max(self.params.dense_limit, self.params.exact_limit):
            # nearest neighbour from the start point (its first pick is the cheapest centre)
            first = [v.cell for v in lazy_greedy(centres[:, None, :], centres[:, None, :], start, transit)]
            return sparse_local_search(first, LazyCosts(transit, centres), self.params.time_budget,
                                       self.params.n_near)
        c = point_costs(transit, np.vstack([np.asarray(start, dtype=float).reshape(1, 2), centres]), centres)
        first = int(np.argmin(c[0]))
        v0 = np.full((n, 1), INF)
        v0[first, 0] = 0.0
        d = c[1:].copy()
        np.fill_diagonal(d, INF)
        e = d[:, None, :, None]
        if n <= self.params.exact_limit:
            order, _, _ = held_karp(v0, e)
            return order
        return local_search(nearest_neighbour(v0, e), v0, e, self.params.time_budget)

    def stitch(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
        if not patterns:
            return []
        order = self.order(patterns, start, transit)
        st, en = endpoint_table(patterns)
        visits: list[Visit] = []
        current = np.asarray(start, dtype=float)
        everyone = np.ones(st.shape[1], dtype=bool)
        for cell in order:
            k, _ = lazy_argmin(transit, current, st[cell], everyone)  # = argmin of the exact costs
            visits.append(Visit(int(cell), k))
            current = en[cell, k]
        return visits
