"""``auto``: the decomposition whose whole plan is best, chosen by planning the candidates."""

from __future__ import annotations

import dataclasses

import shapely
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
        300.0, gt=0, description="candidates after the first always_planned are skipped once this many seconds "
        "have passed (a guard: a plan that depends on the machine's speed is not reproducible, so the "
        "candidates are bounded by max_vertices first)",
    )
    always_planned: int = Field(
        2, ge=1, description="the first this many installed candidates are planned whatever the time budget "
        "(the default's first two: msa_ear_clip, whose plan auto never loses to, and rooms)",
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
        self.always_planned = self.params.always_planned

    def candidates(self, area: Polygon) -> list[tuple[str, Decomposer, dict, Stitcher | None]]:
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

    def narrowed(self, chosen: str) -> Auto:
        """This decomposer with only the candidate ``chosen`` (a plan's label, ``a=b`` for
        candidates that gave the same cells): for re-plans, which must be quick and sweep what
        is left of the same floor; the offline plan already compared the candidates."""
        first = chosen.split("=")[0]
        if first not in self.params.candidates:
            return self
        return type(self)(self.params.model_copy(update={"candidates": [first], "always_planned": 1}))

    def alternatives(self, area: Polygon, context: PlanContext | None) -> list[tuple[str, Decomposer, dict, Stitcher | None]]:
        """The candidates to plan: each decomposed first (with its own pattern options), and one
        that gives the same cells in the same order, with the same pattern options and stitcher,
        as an earlier one is not planned again (its label joins the earlier one's, ``a=b``): the
        plan would be the same. A candidate whose decomposition fails is left for the planner to
        report. Without a context, :meth:`candidates` as they are."""
        raw = self.candidates(area)
        if context is None:
            return raw
        out: list[tuple[str, Decomposer, dict, Stitcher | None]] = []
        seen: dict[tuple, int] = {}
        for label, dec, pattern_opts, own in raw:
            ctx = context
            if pattern_opts and context.pattern is not None:
                pat = context.pattern
                fields = type(pat.params).model_fields
                update = {k: v for k, v in pattern_opts.items() if k in fields}
                ctx = dataclasses.replace(context, pattern=type(pat)(pat.params.model_copy(update=update)))
            try:
                cells = [c for c in dec.decompose(area, ctx) if c.area > 0]
            except Exception:  # noqa: BLE001 - the planner plans it again and reports the failure
                out.append((label, dec, pattern_opts, own))
                continue
            key = (tuple(shapely.normalize(c).wkb for c in cells), tuple(sorted(pattern_opts.items())),
                   None if own is None else own.name)
            if key in seen:
                k = seen[key]
                out[k] = (f"{out[k][0]}={label}", *out[k][1:])
                continue
            seen[key] = len(out)
            out.append((label, Fixed(cells, dec), pattern_opts, own))
        return out

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        """The first candidate's cells (where a caller decomposes without planning)."""
        alts = self.candidates(area)
        if not alts:
            return [area]
        return alts[0][1].decompose(area, context)


class Fixed(Decomposer):
    """Cells decomposed already (by ``source``), handed to the planner as they are."""

    name = "fixed"

    def __init__(self, cells: list[Polygon], source: Decomposer) -> None:
        super().__init__(source.params)
        self.cells = list(cells)
        self.source = source

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        return list(self.cells)


@hookimpl
def covplan_register(registry):
    registry.add("decomposition", Auto)
