"""Beyond the paper: the best cell order and the best of the four patterns per cell, jointly."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import Field

from covplan.interfaces import Options, Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit
from covplan_plugins.stitching._tsp import (
    held_karp,
    local_search,
    nearest_neighbour,
    route_cost,
    to_visits,
    transit_blocks,
    variant_lengths,
    viterbi,
)
from covplan_plugins.stitching.modified_tsp import modified_tsp_visits


class OptimalParams(Options):
    exact_limit: int = Field(12, ge=1, le=13, description="exact Held-Karp up to this many cells")
    time_budget: float = Field(10.0, gt=0, description="seconds of local search above exact_limit")


class Optimal(Stitcher):
    """A generalised TSP over (cell, variant) minimising the route length: transits (around
    holes) plus each variant's own sweep-and-turn length. Exact Held-Karp with the variant in the
    state up to ``exact_limit`` cells; above, nearest neighbour and the paper's modified-TSP order
    improved by 2-opt/Or-opt with the variants re-solved exactly (DP) for every order. The
    result is never longer than modified_tsp's (it is kept as a candidate)."""

    name = "optimal"
    description = "joint best order and pattern variant (exact Held-Karp <= 12 cells, 2-opt/Or-opt above)"
    Params = OptimalParams

    def stitch(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
        if not patterns:
            return []
        s0, a = transit_blocks(patterns, start, transit)
        w = variant_lengths(patterns)
        v0, e = s0 + w, a + w[None, None, :, :]
        n = len(patterns)
        guard = modified_tsp_visits(s0, a)  # the paper's greedy on pure transit costs
        candidates = [guard]
        if n <= self.params.exact_limit:
            order, variants, _ = held_karp(v0, e)
            candidates.append(to_visits(order, variants))
        else:
            budget = self.params.time_budget / 2
            for init in (nearest_neighbour(v0, e), [v.cell for v in guard]):
                order = local_search(init, v0, e, budget)
                candidates.append(to_visits(order, viterbi(order, v0, e)[0]))
        return min(candidates, key=lambda vs: route_cost(vs, v0, e))
