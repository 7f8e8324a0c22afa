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
        default_factory=lambda: [*BASE_CANDIDATES, *(f"{c}+spurs" for c in BASE_CANDIDATES)],
        description="decompositions to plan, by registry name with modifiers: '+shared_grid' plans the cells "
        "on the pattern's shared line grid, '+monotone_merged' (bcd) merges its monotone cells on that grid, "
        "'+spurs' sweeps with the pattern's walls: spurs instead of its perimeter pass; 'rooms' is stitched "
        "in its own room order (stitching room_order, where installed); names not installed are skipped",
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
    turn_cost_m: float = Field(
        1.0, ge=0, description="metres of path one revolution turned counts for when plans are compared: a robot "
        "stops to turn in place at each corner, so of two plans of about one length the one turning less is "
        "driven sooner; 0 keeps the shortest",
    )
    finished_candidates: int = Field(
        3, ge=0, description="of the candidates' stitched routes, only the this many that promise the least "
        "drive cost once their gaps are filled are touched up and fitted to the free space (most of a plan's "
        "time); 0 finishes every candidate, slower, where the promise misleads",
    )
    workers: int = Field(
        0, ge=0, description="processes planning the candidates side by side: the same choice, sooner; 0 one per "
        "core the process may use, 1 in the planner's own process (forked only from a single-threaded process)",
    )
    always_planned: int = Field(
        2, ge=1, description="the first this many installed candidates are planned whatever the time budget "
        "(the default's first two: msa_ear_clip, whose plan auto never loses to, and rooms)",
    )


#: the candidates' decompositions, each planned with the pattern's perimeter pass and with spurs
BASE_CANDIDATES = ("msa_ear_clip", "rooms", "bcd", "bcd+shared_grid", "bcd+monotone_merged", "rooms+shared_grid")

#: the modifiers a candidate's label may add to a registry name: (the decomposition's options, the
#: pattern's)
MODIFIERS = {
    "shared_grid": ({}, {"line_grid": "shared"}),
    "monotone_merged": ({"cells": "monotone_merged"}, {"line_grid": "shared"}),
    "spurs": ({}, {"walls": "spurs"}),
}


def parse_candidate(label: str) -> tuple[str, dict, dict]:
    """(decomposition, its options, the pattern's) of a candidate's label, ``name+modifier+...``;
    a modifier auto does not know is a ValueError."""
    base, *mods = label.split("+")
    opts: dict = {}
    pattern_opts: dict = {}
    for m in mods:
        if m not in MODIFIERS:
            raise ValueError(f"unknown modifier '+{m}' in candidate '{label}' (known: {', '.join(MODIFIERS)})")
        opts.update(MODIFIERS[m][0])
        pattern_opts.update(MODIFIERS[m][1])
    return base, opts, pattern_opts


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
    keeps the plan that meets the coverage target for the least length plus turning
    (``turn_cost_m``; where none does, the same among those covering about the most). The
    planner does the planning (:meth:`alternatives`); the plan's notes name the choice and every
    candidate's figures. Costs the sum of the candidates' stitched routes and the finishing of
    ``finished_candidates`` of them, bounded by ``max_vertices`` and ``time_budget_s``."""

    name = "auto"
    description = "plans the candidate decompositions and keeps the best plan that meets the coverage target"
    Params = AutoParams

    def __init__(self, params: AutoParams | None = None) -> None:
        super().__init__(params)
        self.time_budget_s = self.params.time_budget_s
        self.always_planned = self.params.always_planned
        self.turn_cost_m = self.params.turn_cost_m
        self.finished_candidates = self.params.finished_candidates
        self.workers = self.params.workers

    def candidates(self, area: Polygon) -> list[tuple[str, Decomposer, dict, Stitcher | None]]:
        """(label, decomposer, pattern option overrides, its own stitcher or None for the
        mission's) of each installed candidate."""
        from covplan.plugins import default_registry

        registry = default_registry()
        names = set(registry.names("decomposition")) - {self.name}
        n_vertices = len(area.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in area.interiors)
        out: list[tuple[str, Decomposer, dict, Stitcher | None]] = []
        for label in self.params.candidates:
            base, opts, pattern_opts = parse_candidate(label)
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
        from covplan.parallel import fork_map

        contexts = [_with_pattern_options(context, opts) for _, _, opts, _ in raw]
        decomposed = fork_map(_decompose, range(len(raw)), (raw, area, contexts), self.workers)
        out: list[tuple[str, Decomposer, dict, Stitcher | None]] = []
        seen: dict[tuple, int] = {}
        for (label, dec, pattern_opts, own), ctx, cells in zip(raw, contexts, decomposed, strict=True):
            if cells is None:  # its decomposition failed: the planner plans it again and reports it
                out.append((label, dec, pattern_opts, own))
                continue
            effective = (tuple(sorted(ctx.pattern.params.model_dump().items())) if ctx.pattern is not None
                         else tuple(sorted(pattern_opts.items())))
            key = (tuple(shapely.normalize(c).wkb for c in cells), effective, None if own is None else own.name)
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


def _with_pattern_options(context: PlanContext, pattern_opts: dict) -> PlanContext:
    """``context`` with its pattern given a candidate's pattern options."""
    if not pattern_opts or context.pattern is None:
        return context
    pat = context.pattern
    fields = type(pat.params).model_fields
    update = {k: v for k, v in pattern_opts.items() if k in fields}
    return dataclasses.replace(context, pattern=type(pat)(pat.params.model_copy(update=update)))


def _decompose(state: tuple[list, Polygon, list[PlanContext]], k: int) -> list[Polygon] | None:
    """Candidate ``k``'s cells (of positive area); None where its decomposition fails (a job of
    :func:`~covplan.parallel.fork_map`: the candidates are decomposed side by side)."""
    raw, area, contexts = state
    try:
        return [c for c in raw[k][1].decompose(area, contexts[k]) if c.area > 0]
    except Exception:  # noqa: BLE001 - the planner plans it again and reports the failure
        return None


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
