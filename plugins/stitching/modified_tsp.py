"""The paper's stitching (Section IV-B): greedy over the 4n x 4n matrix of start/end transits."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from pydantic import Field

from covplan.interfaces import Options, Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit
from covplan_plugins.stitching._tsp import INF, endpoint_table, lazy_greedy, transit_blocks


def modified_tsp_visits(s0: np.ndarray, a: np.ndarray) -> list[Visit]:
    """The paper's rule on precomputed blocks: the start point picks the nearest (cell, start);
    that start fixes the cell's end; from the end, the nearest unvisited start; repeat."""
    n, k = s0.shape
    c, v = divmod(int(np.argmin(s0)), k)
    visits = [Visit(c, v)]
    seen = np.zeros(n, dtype=bool)
    seen[c] = True
    for _ in range(n - 1):
        row = a[c, v].copy()
        row[seen] = INF
        c, v = divmod(int(np.argmin(row)), k)
        visits.append(Visit(c, v))
        seen[c] = True
    return visits


class ModifiedTspParams(Options):
    matrix: Literal["lazy", "full"] = Field(
        "lazy",
        description="'lazy' (default): only the matrix entries the greedy rule must compare are computed "
        "(Euclidean lower bounds first, exact transit costs nearest first), same choices as 'full', "
        "which computes all (4n)^2 transit costs first",
    )


class ModifiedTsp(Stitcher):
    """The paper's modified TSP: the 4n x 4n matrix of transit costs between every cell's four
    start/end points (n x n blocks of 4 x 4). The user's start point chooses the first cell and
    its start point; that start fixes the cell's end point (MSA pattern pairs); the next cell is
    the nearest unvisited start point from that end, and so on. Costs are transit costs (around
    holes) from the transit planner; the variants' own lengths are not counted (as in the paper).

    The rule reads one row of the matrix per step and takes its minimum, so by default the rows
    are evaluated lazily: a transit is never shorter than the straight segment, and equal to it
    when the segment is free, so candidates are tried nearest first and exact costs are computed
    only until the next straight distance exceeds the best cost found (ties to the lower index,
    as an argmin over the full row). 600 cells: ~0.1 s instead of ~15 s for the whole matrix."""

    name = "modified_tsp"
    description = "the paper's method: greedy nearest start point over the 4n x 4n start/end transit matrix"
    Params = ModifiedTspParams

    def stitch(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
        if not patterns:
            return []
        if self.params.matrix == "full":
            s0, a = transit_blocks(patterns, start, transit)
            return modified_tsp_visits(s0, a)
        st, en = endpoint_table(patterns)
        return lazy_greedy(st, en, start, transit)
