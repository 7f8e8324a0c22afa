"""The simplest stitching: cells in decomposition order, each entered at its nearest start."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from covplan.interfaces import Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit
from covplan_plugins.stitching._tsp import lazy_argmin


class InOrder(Stitcher):
    """Cells in the order the decomposition produced them; per cell the variant whose start is
    cheapest to reach from the previous exit. A baseline for the TSP stitchers."""

    name = "in_order"
    description = "cells in decomposition order, nearest pattern start each time"

    def stitch(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
        visits = []
        current = np.asarray(start, dtype=float)
        for i, pat in enumerate(patterns):
            starts = np.array([pat.endpoints(k)[0] for k in range(4)])
            k, _ = lazy_argmin(transit, current, starts, np.ones(len(starts), dtype=bool))
            visits.append(Visit(i, k))
            current = pat.endpoints(k)[1]
        return visits
