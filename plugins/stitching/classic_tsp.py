"""The paper's baseline stitching: a TSP over cell centres, then the nearest entry per cell."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import Field

from covplan.interfaces import Options, Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit
from covplan_plugins.stitching._tsp import (
    INF,
    endpoint_table,
    held_karp,
    local_search,
    nearest_neighbour,
    point_costs,
    representative_points,
)


class ClassicTspParams(Options):
    exact_limit: int = Field(12, ge=1, le=14, description="Held-Karp up to this many cells, heuristic above")
    time_budget: float = Field(10.0, gt=0, description="seconds for 2-opt/Or-opt above exact_limit")


class ClassicTsp(Stitcher):
    """Open TSP over the cells' centres (transit costs, so around holes), starting at the cell
    whose centre is cheapest to reach from the start point: exact Held-Karp up to
    ``exact_limit`` cells, nearest neighbour + 2-opt/Or-opt above. Each cell is then entered at
    the variant whose start point is cheapest to reach from the previous exit."""

    name = "classic_tsp"
    description = "the paper's baseline: TSP over cell centres, each cell entered at its nearest start"
    Params = ClassicTspParams

    def order(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[int]:
        """The centre tour (cell indices), first cell fixed by the start point."""
        n = len(patterns)
        centres = representative_points(patterns, getattr(transit, "area", None))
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
        for cell in order:
            costs = point_costs(transit, current.reshape(1, 2), st[cell])[0]
            k = int(np.argmin(costs))
            visits.append(Visit(int(cell), k))
            current = en[cell, k]
        return visits
