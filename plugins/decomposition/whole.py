"""The trivial decomposition: the area is one cell (right only for convex areas)."""

from __future__ import annotations

from shapely.geometry import Polygon

from covplan.interfaces import Decomposer, PlanContext


class Whole(Decomposer):
    """One cell, the whole area. A baseline: a non-convex area gets sweeps that skip parts of it."""

    name = "whole"
    description = "no decomposition: the area is a single cell (baseline for convex areas)"

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        return [area]
