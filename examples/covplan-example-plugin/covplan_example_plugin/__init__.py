"""covplan-example-plugin: a stitching plugin from outside the covplan tree."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydantic import Field

from covplan import hookimpl
from covplan.interfaces import Options, Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit


class SortedSweepParams(Options):
    axis_deg: float = Field(0.0, description="cells are visited in increasing order along this direction")


class SortedSweep(Stitcher):
    """Visit cells by their centroid's position along ``axis_deg``; enter each at the cheapest start."""

    name = "sorted_sweep"
    description = "cells in order along a direction (example third-party plugin)"
    Params = SortedSweepParams

    def stitch(self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner) -> list[Visit]:
        a = math.radians(self.params.axis_deg)
        axis = np.array([math.cos(a), math.sin(a)])
        order = sorted(range(len(patterns)), key=lambda i: float(patterns[i].centroid @ axis))
        visits, current = [], np.asarray(start, dtype=float)
        for i in order:
            starts = np.array([patterns[i].endpoints(k)[0] for k in range(4)])
            k = int(np.argmin(transit.cost_matrix(current.reshape(1, 2), starts)[0]))
            visits.append(Visit(i, k))
            current = patterns[i].endpoints(k)[1]
        return visits


@hookimpl
def covplan_register(registry):
    registry.add("stitching", SortedSweep)
