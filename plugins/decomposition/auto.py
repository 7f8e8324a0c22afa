"""``auto``: the decomposition whose whole plan is best, chosen by planning the candidates."""

from __future__ import annotations

from pydantic import Field
from shapely.geometry import Polygon

from covplan import hookimpl
from covplan.interfaces import Decomposer, Options, PlanContext, Stitcher


class AutoParams(Options):
    candidates: list[str] = Field(
        default_factory=lambda: ["msa_ear_clip", "rooms", "bcd", "bcd+shared_grid", "bcd+monotone_merged",
                                 "rooms+shared_grid"],
        description="decompositions to plan, by registry name; 'bcd+shared_grid' is bcd with the "
        "pattern's shared line grid, 'bcd+monotone_merged' bcd's merged monotone cells on it, 'rooms+shared_grid' the rooms' "
        "cells on it; 'rooms' is stitched in its own room order (stitching room_order, where installed); "
        "names not installed are skipped",
    )
    max_vertices: int = Field(
        1500, ge=0, description="above this many vertices only the first installed candidate and the "
        "rooms candidates are planned (the others cost seconds each on such areas)",
    )
    time_budget_s: float = Field(
        60.0, gt=0, description="candidates after the first are skipped once this many seconds have passed",
    )


#: the variants auto knows beyond plain registry names: (decomposition, its options, the pattern's)
VARIANTS = {
    "bcd+shared_grid": ("bcd", {}, {"line_grid": "shared"}),
    "bcd+monotone_merged": ("bcd", {"cells": "monotone_merged"}, {"line_grid": "shared"}),
    "rooms+shared_grid": ("rooms", {}, {"line_grid": "shared"}),
}


#: decompositions whose cells come in a visiting order of their own, and the stitcher keeping it
OWN_ORDER = {"rooms": "room_order"}


def own_stitcher(decomposition: str, registry) -> Stitcher | None:
    """The stitcher a candidate is planned with instead of the mission's: the one that keeps the
    order its decomposition emits (a TSP stitcher would mix the rooms), None for the mission's."""
    name = OWN_ORDER.get(decomposition)
    if name is None or name not in registry.names("stitching"):
        return None
    cls = registry.get("stitching", name).cls
    return cls(cls.Params())


class Auto(Decomposer):
    """Plans each candidate decomposition with the mission's pattern, stitcher and transit, and
    keeps the shortest plan that meets the coverage target (else the one covering the most). The
    planner does the planning (:meth:`alternatives`); the plan's notes name the choice and every
    candidate's figures. Costs the sum of the candidates' planning times, bounded by
    ``max_vertices`` and ``time_budget_s``."""

    name = "auto"
    description = "plans the candidate decompositions and keeps the shortest plan that meets the coverage target"
    Params = AutoParams

    def __init__(self, params: AutoParams | None = None) -> None:
        super().__init__(params)
        self.time_budget_s = self.params.time_budget_s

    def alternatives(self, area: Polygon, context: PlanContext) -> list[tuple[str, Decomposer, dict, Stitcher | None]]:
        """(label, decomposer, pattern option overrides, its own stitcher or None for the
        mission's) of each installed candidate."""
        from covplan.plugins import default_registry

        registry = default_registry()
        names = set(registry.names("decomposition")) - {self.name}
        n_vertices = len(area.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in area.interiors)
        out: list[tuple[str, Decomposer, dict, Stitcher | None]] = []
        for label in self.params.candidates:
            base, opts, pattern_opts = VARIANTS.get(label, (label, {}, {}))
            if base not in names:
                continue
            if out and n_vertices > self.params.max_vertices and base != "rooms":
                continue
            cls = registry.get("decomposition", base).cls
            out.append((label, cls(cls.Params(**opts)), pattern_opts, own_stitcher(base, registry)))
        return out

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        """The first candidate's cells (where a caller decomposes without planning)."""
        alts = self.alternatives(area, context)
        if not alts:
            return [area]
        return alts[0][1].decompose(area, context)


@hookimpl
def covplan_register(registry):
    registry.add("decomposition", Auto)
