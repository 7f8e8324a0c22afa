"""The offline pipeline: area -> decomposition -> sweep patterns -> stitching -> route."""

from __future__ import annotations

import dataclasses
import math
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.ops import polylabel

from covplan.area import PreparedArea, prepare_area, simplified_excess_depth
from covplan.coverage import coverage_target, reachable_region
from covplan.errors import GeometryError, MissionError, NothingToCover, PlanningError
from covplan.geometry import nearest_inside, partition_mismatch
from covplan.interfaces import PlanContext, Plugin, TransitPlanner
from covplan.metrics import plan_metrics, swath
from covplan.mission import Mission, load_mission
from covplan.registry import Registry
from covplan.types import CellPattern, PassPattern, Plan, Segment, Visit


def instantiate(mission: Mission, stage: str, registry: Registry) -> Plugin:
    """The plugin object chosen for ``stage``, built with its validated options."""
    from covplan.mission import STAGE_KINDS

    entry = registry.get(STAGE_KINDS[stage], mission.stage(stage).plugin)
    return entry.cls(mission.params(stage))


def _as_mission(mission: Mission | str | Path | dict[str, Any], registry: Registry | None) -> tuple[Mission, Registry]:
    if registry is None:
        from covplan.plugins import default_registry

        registry = default_registry()
    if not isinstance(mission, Mission):
        mission = load_mission(mission, registry)
    return mission, registry


def start_point(mission: Mission, area: Polygon) -> np.ndarray:
    if mission.start is not None:
        return np.array(mission.start, dtype=float)
    return np.asarray(area.exterior.coords[0], dtype=float)


def check_partition(area: Polygon, cells: list[Polygon], rel_tol: float = 1e-9) -> None:
    """Raise PlanningError unless the cells' union is the area and their interiors are disjoint."""
    total = sum(c.area for c in cells)
    a = area.area
    diff = partition_mismatch(area, cells, rel_tol)
    if diff > max(rel_tol * a, 1e-12) * 10 or abs(total - a) > 1e-6 * a:
        raise PlanningError(
            f"the decomposition does not partition the area: cells sum to {total:.6f} m^2, "
            f"union differs from the area by {diff:.3g} m^2 (area {a:.6f})"
        )


def plan_area(
    area: Polygon,
    start: np.ndarray,
    *,
    decomposer,
    pattern,
    stitcher,
    transit: TransitPlanner,
    spacing: float,
    width: float,
    seed: int = 0,
    clearance: float = 0.0,
    check: bool = True,
    keep_cell=None,
    score: bool = True,
    start_fixed: bool = True,
    given: Polygon | None = None,
    keep: float | None = None,
    walls: Polygon | None = None,
    draft: bool = False,
) -> Plan:
    """Plan over an already prepared polygon; the pure core of :func:`plan_mission`.

    ``clearance`` (the robot's radius) keeps the path's centre line that far from walls and holes:
    sweeps are trimmed by the pattern, transits are planned in the area shrunk by it.
    ``keep_cell`` (optional predicate) drops cells after decomposition, e.g. those already covered.
    ``score=False`` skips the metrics but the timings (the swath buffers of a long route cost as
    much as planning it): for benchmarks that time the planning alone. Where a passage narrower
    than the robot (``clearance``) splits the space it can drive in, the plan sweeps the piece
    the start is in (``start_fixed``: the mission or the robot's pose chose it), else the piece
    holding the most to sweep (a default start, the area's first vertex), and leaves the rest out.
    ``given`` (the area as given, unsimplified, with the obstacles too small to make cells) is
    where the route finally keeps ``keep`` (default ``clearance``) from the walls
    (:func:`fit_to_free_space`). ``walls`` (a map's exact free space, its specks filled) is what
    the pattern's passes round the walls follow, ``keep`` off them: the simplified outline's chords
    leave a wall's jags and corners beyond the pass's swath (default ``area``, at ``clearance``).
    ``draft``: a :class:`Draft` instead (see :func:`draft_area`).
    """
    t0 = time.perf_counter()
    context = PlanContext(start=start, spacing=spacing, coverage_width=width, seed=seed, pattern=pattern,
                          clearance=clearance)
    alternatives = getattr(decomposer, "alternatives", None)
    if callable(alternatives):
        # a decomposer offering candidates (``auto``): plan each, keep the best
        kwargs = dict(stitcher=stitcher, transit=transit, spacing=spacing, width=width, seed=seed,
                      clearance=clearance, check=check, keep_cell=keep_cell, start_fixed=start_fixed,
                      given=given, keep=keep, walls=walls)
        return best_of(alternatives(area, context), area, start, pattern, t0,
                       getattr(decomposer, "time_budget_s", None), getattr(decomposer, "always_planned", 1),
                       turn_cost_m=getattr(decomposer, "turn_cost_m", 0.0),
                       finished=getattr(decomposer, "finished_candidates", 0),
                       workers=getattr(decomposer, "workers", 1), **kwargs)
    cells = [c for c in decomposer.decompose(area, context) if c.area > 0]
    if check:
        check_partition(area, cells)
    if keep_cell is not None:  # e.g. an online re-plan: only cells still worth sweeping
        cells = [c for c in cells if keep_cell(c)]
        if not cells:
            raise NothingToCover("no cell is left to cover")
    patterns, kept, unswept = _cell_patterns(cells, pattern, spacing, width, area, clearance)
    one_pass: list[str] = []
    if area.buffer(-max(0.5 * width, clearance), quad_segs=4).is_empty:
        patterns = []  # narrower than a swath everywhere: no sweep keeps its swath inside; one pass
    else:  # the pattern's passes besides the cells' (round the walls)
        at = clearance if keep is None or walls is None or walls.is_empty else keep
        passes = pattern.wall_passes(_pass_walls(area, walls, clearance, at), width, at,
                                     None if keep_cell is None else shapely.union_all(cells), len(patterns))
        patterns, kept = patterns + passes, kept + [p.cell for p in passes]
    if not patterns:
        patterns, kept, unswept, one_pass = _one_pass(area, cells, clearance, width)
    space = _route_space(area, patterns, kept, clearance, width, start if start_fixed else None,
                         one_line=bool(one_pass))
    if given is not None and not space.separate and not one_pass:
        space = _given_pieces(space, given, clearance if keep is None else keep, start if start_fixed else None,
                              width)
    patterns, kept, free = space.patterns, space.kept, space.free
    transit.prepare(free, seed)
    pre, entry = _entry_hop(area, free, start, transit, seed, space.separate)
    visits = stitcher.stitch(patterns, entry, transit)
    _check_visits(visits, len(patterns))
    segments = pre + _route_segments(patterns, visits, entry, transit)
    # what the route is to cover: a re-plan's kept cells, else the area; less the cells left out
    # beyond passages the robot cannot pass (fills there would be spurs through a wall's gap)
    region = area if keep_cell is None else shapely.union_all(cells)
    if space.beyond:
        region = region.difference(shapely.union_all(space.beyond))
    finishing = Finishing(pattern, segments, area, np.asarray(start, dtype=float), width, spacing, clearance, region,
                          given, keep, keep_cell is None, type(transit), transit.params, seed, kept, patterns, visits,
                          unswept, one_pass, space, score, t0)
    if draft:
        rough = Plan(area, np.asarray(start, dtype=float), kept, patterns, visits, segments)
        rough.metrics = plan_metrics(rough, spacing, width)
        return Draft(rough, finishing)  # type: ignore[return-value]
    return finishing()


@dataclasses.dataclass
class Finishing:
    """How :func:`plan_area` finishes its stitched route (``stitched``): touched up by the
    pattern (its fills), fitted to the free space as given, scored, checked against the coverage
    target, touched up again aiming higher where it fell short. A value, not a closure, so a
    :class:`Draft` pickles: a forked worker finishes a draft another made."""

    pattern: Any
    stitched: list[Segment]
    area: Polygon
    start: np.ndarray
    width: float
    spacing: float
    clearance: float
    region: Any  # what the route is to cover
    given: Polygon | None
    keep: float | None
    whole: bool  # not a re-plan of kept cells
    transit_type: type
    transit_params: Any
    seed: int
    kept: list[Polygon]
    patterns: list[CellPattern]
    visits: list[Visit]
    unswept: list[Polygon]
    one_pass: list[str]
    space: _RouteSpace
    score: bool
    t0: float  # when the planning began (its time counts from there)

    def finish(self, pattern) -> Plan:
        """The stitched route touched up by ``pattern``, fitted, scored and checked."""
        segments = pattern.touch_up(self.stitched, self.area, self.width, self.clearance, self.region)
        fit_notes: list[str] = []
        if self.given is not None:
            segments, fit_notes = fit_to_free_space(
                segments, self.start, self.given, self.clearance if self.keep is None else self.keep,
                lambda: self.transit_type(self.transit_params), self.seed)
        # cells without lines of their own that the route sweeps anyway (passes round the walls,
        # their neighbours' lines, fills) are not left out
        left = list(self.unswept)
        if left and any(isinstance(p, PassPattern) for p in self.patterns):
            pts = [sg.points for sg in segments if len(sg.points)]
            swept = swath(np.vstack(pts), self.width, quad_segs=4) if pts else Polygon()
            left = [c for c in left if c.difference(swept).area > 0.1 * c.area]
        lineless = [unswept_note(left, self.area)] if left and not self.one_pass else []
        given = self.given
        plan = Plan(self.area, self.start.copy(), self.kept, self.patterns, self.visits, segments,
                    notes=self.one_pass + lineless + self.space.notes + fit_notes,
                    unswept=self.unswept + self.space.beyond,
                    given=given if given is not None and self.whole and not given.equals(self.area) else None)
        planned = time.perf_counter()
        plan.metrics = plan_metrics(plan, self.spacing, self.width) if self.score else {}
        if self.score:
            plan.notes += coverage_check(plan, self.width, self.clearance, self.space.within)
        # planning is the route; scoring it (the swath buffers of the metrics) is timed apart
        plan.metrics["planning_time_s"] = planned - self.t0
        plan.metrics["metrics_time_s"] = time.perf_counter() - planned
        return plan

    def __call__(self) -> Plan:
        pattern = self.pattern
        plan = self.finish(pattern)
        # the fills are chosen on the route before the fit, which takes a little of their coverage
        # away: a plan that fell short is touched up again, the fills aiming that much higher
        for _ in range(AIM_ROUNDS):
            if not self.score or plan.metrics.get("coverage_met", 1.0) >= 1.0:
                break
            short = plan.metrics["coverage_target"] - plan.metrics["coverage_ratio"]
            aim = getattr(pattern, "aiming_higher", lambda _: None)(short + AIM_SLACK)
            if aim is None:
                break
            again = self.finish(aim)  # its planning time counts from t0: both tries
            if again.metrics["coverage_ratio"] <= plan.metrics["coverage_ratio"]:
                break
            pattern, plan = aim, again
        return plan


@dataclasses.dataclass
class Draft:
    """A plan's stitched route before the pattern's touch-up and the fit to the free space
    (``rough``, scored), and how to finish it: :func:`best_of` ranks candidates on their drafts
    and finishes only the most promising (the touch-up and the fit cost most of a plan's time)."""

    rough: Plan
    finish: Any  # () -> Plan: a Finishing, or _Finished


@dataclasses.dataclass
class _Finished:
    """The ``finish`` of a draft that is a plan already."""

    plan: Plan

    def __call__(self) -> Plan:
        return self.plan


def draft_area(area: Polygon, start: np.ndarray, **kwargs: Any) -> Draft:
    """:func:`plan_area` up to the stitched route (a decomposer with alternatives: finished)."""
    out = plan_area(area, start, draft=True, **kwargs)
    if isinstance(out, Plan):
        return Draft(out, _Finished(out))
    return out


#: a plan short of its coverage target is touched up again up to this many times, its fills
#: aiming the shortfall plus ``AIM_SLACK`` (of the area) higher each time
AIM_ROUNDS = 2
AIM_SLACK = 0.001


#: links round what the route came too near try this much more clearance first (a follower cuts
#: the inside of a bend that hugs an obstacle's corner). 0: a link's straight stubs, from a route
#: point to the nearest point of a piece shrunk by more, can cross nearer the walls than the fit
#: allows (gdc_1n: 1.1 cm)
LINK_SLACK = 0.0


def _pass_walls(area: Polygon, walls: Polygon | None, clearance: float, keep: float) -> Polygon:
    """The walls the passes round them follow: the exact ones (``walls``) where the simplified
    ``area`` lies beyond them, the simplified ones where those lie within. A pass ``keep`` off these
    keeps ``clearance`` (the transit space's) off the simplified walls too, since shrinking an
    intersection shrinks each side."""
    if walls is None or walls.is_empty:
        return area
    both = walls.intersection(area.buffer(keep - clearance, quad_segs=8) if keep != clearance else area)
    parts = [g for g in shapely.get_parts(both) if isinstance(g, Polygon) and not g.is_empty]
    if not parts:
        return area
    return parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)


def given_free_space(prepared: PreparedArea, avoid_specks: bool = True) -> Polygon | None:
    """The area as given, in the planning frame: unsimplified, less a map's specks (``avoid_specks``);
    None where it is not a valid polygon."""
    raw = prepared.raw_local
    if raw.is_empty or not raw.is_valid:
        return None
    if avoid_specks or prepared.specks.is_empty:
        return without(raw, prepared.specks)
    merged = raw.union(prepared.specks)  # the specks swept over as if free
    if not isinstance(merged, Polygon):
        return raw
    # a speck's hole filled can leave a zero-area ring where its edges were rounded apart
    tiny = 1e-12 * max(merged.area, 1e-300)
    return Polygon(merged.exterior, [h for h in merged.interiors if Polygon(h).area > tiny])


def fit_to_free_space(segments: list[Segment], start: np.ndarray, given: Polygon, keep: float, make_transit,
                      seed: int) -> tuple[list[Segment], list[str]]:
    """The route kept ``keep`` (the robot's radius and margin) from the walls of ``given`` (the
    area as given: unsimplified, with the obstacles too small to make cells), and a note on what
    that took: the stretches nearer are cut and the gaps linked round inside it
    (:func:`covplan.drivable.drivable_route`). The cells and sweeps come from the simplified
    outline, whose chords can cut a wall's dent or pass a table leg: this is where the route
    meets the real walls."""
    from covplan.drivable import SpaceLinker, drivable_route, footprint_space

    pts = [sg.points for sg in segments if len(sg.points)]
    if not pts:
        return segments, []
    path = np.vstack(pts)
    # a millimetre's tolerance: a line the pattern put exactly at the clearance off a straight
    # wall lies on the space's edge, where rounding would cut it
    route = shapely.linestrings(path) if len(path) > 1 else None
    space = footprint_space(given, keep - min(1e-3, 0.01 * keep))
    if route is None or space.is_empty or space.covers(route):
        return segments, []
    # the robot's piece: the one by the start, unless most of the route runs in another (a
    # default start in an alcove on a wall)
    parts = [g for g in shapely.get_parts(space) if isinstance(g, Polygon) and not g.is_empty]
    held = [float(shapely.length(shapely.intersection(route, g))) for g in parts]
    near = int(np.argmin(shapely.distance(np.array(parts, dtype=object), Point(np.asarray(start, float)))))
    space = parts[near] if held[near] >= 0.5 * sum(held) else parts[int(np.argmax(held))]
    linker = SpaceLinker(make_transit, given, keep, LINK_SLACK, seed, least=0.0)
    head: list[Segment] = []
    if segments[0].kind == "transit" and not space.covers(Point(segments[0].points[0])):
        head, segments = segments[:1], segments[1:]  # the way in from a start by a wall: as it is,
        end = head[0].points[-1]  # on to where the robot keeps its clearance
        if not space.covers(Point(end)):
            inside = nearest_inside(space, end, inset=1e-3)
            head = [Segment("transit", np.vstack([head[0].points, inside]), head[0].cell)]
    fitted = drivable_route(segments, space, linker, origin=head[0].points[-1] if head else np.asarray(start, float))
    fitted.segments[:0] = head
    if not fitted.total_cut_m and not fitted.unlinked:
        return head + segments, []
    if fitted.total_cut_m < 0.005 and not fitted.unlinked:
        return fitted.segments, []  # a graze: not worth a note
    def metres(v: float) -> str:
        return f"{v:.1f}" if v >= 0.1 else f"{v:.2f}"

    cut = ", ".join(f"{k} {metres(v)} m" for k, v in sorted(fitted.cut_m.items()))
    note = (f"the route keeps {keep:g} m from the walls and obstacles as given (unsimplified): "
            f"{metres(fitted.total_cut_m)} m of it came nearer ({cut}) and was cut, {fitted.links} gap(s) "
            f"linked round ({metres(fitted.link_m)} m)"
            + (f", {fitted.unlinked} joined straight (no way round)" if fitted.unlinked else ""))
    return fitted.segments, [note]


def without(area: Polygon, obstacles) -> Polygon:
    """``area`` less ``obstacles`` (None or empty: ``area`` itself), its largest polygon where an
    obstacle on a narrow neck would split it."""
    if obstacles is None or obstacles.is_empty:
        return area
    out = area.difference(obstacles)
    if isinstance(out, Polygon):
        return out
    parts = [g for g in shapely.get_parts(out) if isinstance(g, Polygon)]
    return max(parts, key=lambda g: g.area) if parts else area


def _cell_patterns(cells: list[Polygon], pattern, spacing: float, width: float, area: Polygon,
                   clearance: float) -> tuple[list[CellPattern], list[Polygon], list[Polygon]]:
    """Each cell's sweep pattern; cells the pattern finds no line in come back apart, unswept."""
    patterns: list[CellPattern] = []
    kept: list[Polygon] = []
    unswept: list[Polygon] = []
    for c in cells:
        pat = pattern.pattern(c, spacing, width, len(kept), area, clearance)
        if pat.lines:
            patterns.append(pat)
            kept.append(c)
        else:
            unswept.append(c)
    return patterns, kept, unswept


def _one_pass(area: Polygon, cells: list[Polygon], clearance: float,
              width: float) -> tuple[list[CellPattern], list[Polygon], list[Polygon], list[str]]:
    """An area about the swath's size (or cells all too narrow): one pass where the robot fits, and
    the note saying so; raises PlanningError where the robot fits nowhere."""
    single = single_pass(area, clearance, width)
    if single is None:
        raise PlanningError(too_small(area, clearance))
    length = float(np.hypot(*(single.lines[0][1] - single.lines[0][0])))
    note = (f"no cell holds a sweep line (the area is about the swath's size or narrower): one pass "
            f"{'of ' + format(length, '.2f') + ' m' if length > 0 else 'at one point'} through the "
            "middle of where the robot fits")
    return [single], [area], [c for c in cells if not c.equals(area)], [note]


@dataclasses.dataclass
class _RouteSpace:
    """Where transits run (``free``), the patterns and cells the route keeps, the cells left beyond
    passages narrower than the robot, and the notes on clearance shortfalls."""

    free: Polygon
    notes: list[str]
    patterns: list[CellPattern]
    kept: list[Polygon]
    beyond: list[Polygon] = dataclasses.field(default_factory=list)
    separate: bool = False
    #: where the path may run, for the reachable share, where it is not all of the area
    within: Polygon | None = None


def _route_space(area: Polygon, patterns: list[CellPattern], kept: list[Polygon], clearance: float,
                 width: float, start: np.ndarray | None, one_line: bool = False) -> _RouteSpace:
    """The transit space: half a swath from walls where it can be (the transits' swath then stays
    inside the area), and at least the robot's clearance. Where a passage narrower than the robot
    splits its space, the route keeps the piece it can reach (from ``start`` if given) rather than
    run every transit along the walls through passages it cannot pass. A ``one_line`` route has no
    transit between patterns to keep a clearance on."""
    free, notes = transit_space(area, patterns, max(clearance, 0.49 * width))
    if notes and clearance > 0:
        free, notes = transit_space(area, patterns, clearance)
    if one_line:
        notes = []
    space = _RouteSpace(free, notes, patterns, kept)
    if notes and clearance > 0:
        piece, reach, left_out = robot_space(area, patterns, clearance, start)
        if piece is not None:
            space.free, space.notes, space.separate, space.within = piece, left_out, True, piece
            space.patterns = [dataclasses.replace(patterns[i], index=k) for k, i in enumerate(reach)]
            space.beyond = [kept[i] for i in sorted(set(range(len(kept))) - set(reach))]
            space.kept = [kept[i] for i in reach]
    return space


def _given_pieces(space: _RouteSpace, given: Polygon, keep: float, start: np.ndarray | None,
                  min_pass: float = 0.0) -> _RouteSpace:
    """Where the area as given (unsimplified) falls apart at passages narrower than the robot
    where the simplified outline does not (a door narrowed by a jag of its frame): the patterns
    of the piece the robot can reach, the cells beyond left out with a note. A pattern belongs
    to the piece holding most of its sweep lines (their ends may lie in a dent of the simplified
    walls, nearer the real ones than the robot may come); one no piece holds stays. A pass
    round the walls keeps its pieces in the chosen piece (:func:`clip_passes`, those at least
    ``min_pass`` long)."""
    shrunk = given.buffer(-(keep - min(1e-3, 0.01 * keep)), quad_segs=8)  # as fit_to_free_space
    pieces = [g for g in shapely.get_parts(shrunk) if isinstance(g, Polygon) and not g.is_empty]
    if len(pieces) <= 1 or not space.patterns:
        return space
    held = np.zeros((len(space.patterns), len(pieces)))
    for k, pat in enumerate(space.patterns):
        if pat.lines:
            lines = shapely.linestrings(np.asarray(pat.lines))
            held[k] = [float(shapely.length(shapely.intersection(lines, g)).sum()) for g in pieces]
    owner = np.where(held.max(axis=1) > 0, held.argmax(axis=1), -1)
    is_pass = np.array([isinstance(p, PassPattern) for p in space.patterns])
    area_of = np.array([0.0 if isinstance(p, PassPattern) else p.cell.area for p in space.patterns])
    most = int(np.argmax([area_of[owner == i].sum() for i in range(len(pieces))]))  # the most to sweep
    chosen = most
    if start is not None and given.covers(Point(start)):
        d = shapely.distance(np.array(pieces, dtype=object), Point(start))
        chosen = int(np.argmin(d)) if d.min() <= 3.0 * keep else most
    reach = [k for k in range(len(space.patterns)) if not is_pass[k] and owner[k] in (chosen, -1)]
    # a pass round the walls may run through a passage the robot cannot: its pieces in the chosen one
    given_passes = [p for p in space.patterns if isinstance(p, PassPattern)]
    passes = clip_passes(given_passes, pieces[chosen], min_pass, space.free)
    unchanged = len(passes) == len(given_passes) and all(a is b for a, b in zip(passes, given_passes, strict=True))
    if len(reach) == int((~is_pass).sum()) and unchanged or not reach and not passes:
        return space
    beyond = [space.kept[i] for i in sorted(set(np.flatnonzero(~is_pass)) - set(reach))]
    lost = sum(c.area for c in beyond)
    notes = list(space.notes)
    if beyond:
        notes.append(f"the robot's space in the area as given (shrunk by its clearance, {keep:g} m) falls apart at "
                     f"passages narrower than the robot: {len(beyond)} cell(s) beyond them ({lost:.3g} m2) are left out")
    patterns = [space.patterns[i] for i in reach] + passes
    return dataclasses.replace(
        space, patterns=[dataclasses.replace(p, index=k) for k, p in enumerate(patterns)],
        kept=[p.cell for p in patterns], beyond=space.beyond + beyond, notes=notes, within=pieces[chosen])


def clip_passes(passes: list[PassPattern], piece: Polygon, min_length: float,
                free: Polygon | None = None) -> list[PassPattern]:
    """The passes (round the walls) within ``piece`` of the robot's space: one wholly inside as
    it is, one crossing out of it (through a passage the robot cannot pass) as its pieces inside
    at least ``min_length`` long, each sweeping its share of the pass's band. ``free`` (the
    transit space): a cut pass's pieces within it too, so that their new ends are where
    transits can start (the piece and the transit space are shrunk from different walls)."""
    out: list[PassPattern] = []
    within = None  # the transit space a hair inside its edges: a cut's ends land on them
    for p in passes:
        line = shapely.linestrings(p.path)
        if piece.covers(line):
            out.append(p)
            continue
        inside = shapely.intersection(line, piece)
        if free is not None and not inside.is_empty:
            if within is None:
                within = free.buffer(-1e-6 * max(1.0, *map(abs, free.bounds)))
            inside = shapely.intersection(inside, within)
        if inside.geom_type == "MultiLineString":
            inside = shapely.line_merge(inside)
        for g in shapely.get_parts(inside):
            if g.geom_type == "LineString" and g.length >= min_length:
                path = np.asarray(g.coords, dtype=float)
                band = shapely.buffer(g, 0.5 * min_length, cap_style="flat").intersection(p.cell)
                out.append(PassPattern.along(p.index, band if not band.is_empty else p.cell, path))
    return out


def _entry_hop(area: Polygon, free: Polygon, start: np.ndarray, transit: TransitPlanner, seed: int,
               separate: bool) -> tuple[list[Segment], np.ndarray]:
    """The transit from a start outside the free space to where the route enters it (none from a
    start inside): straight to its nearest point, nudged inside (on a hole's side too: a start on
    an obstacle); from a start in the area beside the robot's piece (a pocket) through the area
    itself where the straight hop would leave it."""
    if free.covers(Point(start)):
        return [], start
    inside = nearest_inside(free, start)
    hop = np.array([start, inside], dtype=float)
    if (separate and area.covers(Point(start))
            and not area.buffer(1e-9 * max(1.0, *map(abs, area.bounds))).covers(shapely.linestrings(hop))):
        first = type(transit)(transit.params)
        first.prepare(area, seed)
        hop = first.link(hop[0], hop[1])
    return [Segment("transit", hop)], inside


def _route_segments(patterns: list[CellPattern], visits: list[Visit], entry: np.ndarray,
                    transit: TransitPlanner) -> list[Segment]:
    """The route from ``entry``: each visit's pattern in its variant, transits linking them."""
    segments: list[Segment] = []
    current = entry
    for v in visits:
        pat = patterns[v.cell]
        s, _ = pat.endpoints(v.variant)
        if not np.allclose(current, s, atol=1e-9):
            segments.append(Segment("transit", transit.link(current, s)))
        for kind, pts in pat.variant_segments(v.variant):
            segments.append(Segment(kind, pts, v.cell))
        current = pat.endpoints(v.variant)[1]
    return segments


def unswept_note(cells: list[Polygon], area: Polygon) -> str:
    """What the plan leaves out: cells the pattern found no line of their own in (narrower than the
    robot fits between their walls, or, on a shared line grid, swept by their neighbours' lines), so
    that a user sees the gap in numbers rather than only in the figure."""
    lost = sum(c.area for c in cells)
    where = ", ".join(f"({c.centroid.x:.2f}, {c.centroid.y:.2f})" for c in cells[:3])
    more = f" and {len(cells) - 3} more" if len(cells) > 3 else ""
    return (f"{len(cells)} cell(s) with no sweep line of their own (narrower than the robot fits between "
            f"walls, or, on a shared line grid, swept by their neighbours' lines) left out of the plan: "
            f"{lost:.3g} m2, {100 * lost / area.area:.2g} % of the area, at {where}{more}")


#: where no candidate meets the coverage target, the plans covering this much less than the
#: most covering one count as covering as much (the difference is a few fills' worth)
COVERAGE_TIE = 0.002


def drive_cost(plan: Plan, turn_cost_m: float) -> float:
    """What choosing between plans weighs: the path's length plus ``turn_cost_m`` metres for every
    revolution it turns (a robot stops and turns in place at a corner: a route of many short
    turns takes longer to drive than its length says)."""
    return plan.metrics["path_length_m"] + turn_cost_m * plan.metrics.get("turning_rev", 0.0)


#: a metre of the fills a stitched route still needs per square metre it covers less than the
#: most covering draft, in swath widths: a fill goes into a gap and back
FILL_FACTOR = 2.0


def finishing_order(drafts: dict[int, tuple[Draft, float]], finished: int, area_m2: float, width: float,
                    turn_cost_m: float) -> tuple[list[int], list[int]]:
    """(the candidates to finish first, the others in the order to finish them while none of
    those finished meets its target). First: the first candidate (the baseline a choice never
    loses to), then the ``finished`` (every one, in candidate order, where 0) whose drafts promise
    the least drive cost once touched up, most promising first: :func:`drive_cost` of the
    stitched route plus the fills it needs for the coverage it lacks against the most covering
    draft (:data:`FILL_FACTOR`)."""
    if not drafts:
        return [], []
    most = max(d.rough.metrics["coverage_ratio"] for d, _ in drafts.values())

    def estimate(k: int) -> float:
        rough = drafts[k][0].rough
        lack = max(0.0, most - rough.metrics["coverage_ratio"]) * area_m2
        return drive_cost(rough, turn_cost_m) + FILL_FACTOR * lack / width

    ranked = sorted(drafts, key=estimate)
    if finished <= 0:
        return sorted(ranked), []
    base = min(drafts)
    first = [base, *(k for k in ranked[:finished] if k != base)]
    return first, [k for k in ranked if k not in first]


def _finished(label: str, draft: Draft, took: float) -> tuple[str, Plan | None, str]:
    """A candidate's entry in :func:`best_of` once its draft is finished (``took``: the draft's seconds)."""
    t_finish = time.perf_counter()
    try:
        plan = draft.finish()
    except (PlanningError, GeometryError) as exc:
        return label, None, f"failed: {exc}"
    plan.metrics["planning_time_s"] = took + time.perf_counter() - t_finish
    return label, plan, ""


@dataclasses.dataclass
class _Candidates:
    """What every candidate of :func:`best_of` is planned with (the state a forked worker of
    :func:`~covplan.parallel.fork_map` inherits)."""

    candidates: list
    area: Polygon
    start: np.ndarray
    pattern: Any
    kwargs: dict[str, Any]
    t0: float
    budget: float | None
    always: int


def _draft(job: _Candidates, k: int) -> tuple[str, Draft | None, float, str, bool]:
    """(label, draft or None, its seconds, why none, whether it found nothing to cover) of
    candidate ``k``: skipped past the time budget (after the first ``always``)."""
    label, dec, overrides, *own = job.candidates[k]
    if k >= job.always and job.budget is not None and time.perf_counter() - job.t0 > job.budget:
        return label, None, 0.0, "skipped: over the time budget", False
    pat = job.pattern
    if overrides:
        fields = type(pat.params).model_fields
        pat = type(pat)(pat.params.model_copy(update={k_: v for k_, v in overrides.items() if k_ in fields}))
    args = dict(job.kwargs, stitcher=own[0]) if own and own[0] is not None else job.kwargs
    t_draft = time.perf_counter()
    try:
        draft = draft_area(job.area, job.start, decomposer=dec, pattern=pat, score=True, **args)
    except (PlanningError, GeometryError) as exc:
        return label, None, 0.0, f"failed: {exc}", isinstance(exc, NothingToCover)
    return label, draft, time.perf_counter() - t_draft, "", False


def _finish_job(state: tuple[list, dict], k: int) -> tuple[str, Plan | None, str]:
    """:func:`_finished` of candidate ``k`` (in a forked worker, from the drafts it inherited)."""
    tried, drafts = state
    return _finished(tried[k][0], *drafts[k])


def best_of(candidates, area: Polygon, start: np.ndarray, pattern, t0: float, budget: float | None,
            always: int = 1, turn_cost_m: float = 0.0, finished: int = 0, workers: int = 1, **kwargs) -> Plan:
    """Stitch every candidate (label, decomposer, pattern option overrides[, stitcher]), finish
    those :func:`finishing_order` puts first (``finished``; more while none of them meets its
    target; past ``budget`` seconds only the baseline and the most promising), and keep the plan
    of the least :func:`drive_cost` that meets its coverage target, else the same among
    those covering within :data:`COVERAGE_TIE` of the most; a candidate's own stitcher (one that keeps the order its decomposition emits) replaces the mission's.
    Candidates after the first ``always`` are skipped once ``budget`` seconds have passed. The choice and
    every candidate's figures go in the notes, the choice's index in ``metrics["auto_choice"]``.
    ``workers`` processes plan the candidates side by side (:func:`~covplan.parallel.fork_map`;
    0: one per core): the same choice as one, sooner."""
    from covplan.parallel import fork_map, workers_for

    job = _Candidates(list(candidates), area, start, pattern, kwargs, t0, budget, always)
    n = len(job.candidates)
    workers = workers_for(workers, n)
    drafted = fork_map(_draft, range(n), job, workers)
    tried: list[tuple[str, Plan | None, str]] = [(label, None, why) for label, _, _, why, _ in drafted]
    drafts = {k: (d, took) for k, (_, d, took, _, _) in enumerate(drafted) if d is not None}
    nothing = sum(nt for *_, nt in drafted)  # candidates that found no cell left to cover
    first, rest = finishing_order(drafts, finished, area.area, kwargs.get("width", 1.0), turn_cost_m)

    def meets(k: int) -> bool:
        plan = tried[k][1]
        return plan is not None and plan.metrics.get("coverage_met", 0.0) >= 1.0

    def over_budget() -> bool:
        return budget is not None and time.perf_counter() - t0 > budget

    def finish(ks: list[int]) -> list[tuple[str, Plan | None, str]]:
        return fork_map(_finish_job, ks, (tried, drafts), workers)

    if workers > 1:  # the baseline and the most promising whatever the time, the others if within it
        ks = [k for n_, k in enumerate(first) if n_ < 2 or not over_budget()]
        for k, out in zip(ks, finish(ks), strict=True):
            tried[k] = out
    else:
        for n_, k in enumerate(first):
            if n_ < 2 or not over_budget():
                tried[k] = _finished(tried[k][0], *drafts[k])
    while rest and not any(meets(k) for k in drafts) and not over_budget():  # the promise misled
        batch, rest = rest[:workers], rest[workers:]
        for k, out in zip(batch, finish(batch), strict=True):
            tried[k] = out
            if meets(k):  # the later ones of the batch stay unfinished: the choice one worker makes
                break
    for k, (draft, _) in drafts.items():
        if tried[k][1] is None and not tried[k][2]:
            m = draft.rough.metrics
            why = "over the time budget" if over_budget() else "ranked below those finished"
            tried[k] = (tried[k][0], None, f"not finished: its stitched route {m['path_length_m']:.1f} m, "
                        f"coverage {m['coverage_ratio']:.4f}, {why}")
    done = [(k, p) for k, (_, p, _) in enumerate(tried) if p is not None]
    if not done and nothing and nothing == sum(why.startswith("failed") for _, _, why in tried):
        raise NothingToCover("no cell is left to cover")  # for every candidate: not a failure
    if not done:
        raise PlanningError("no candidate decomposition gave a plan: "
                            + "; ".join(f"{lab}: {why}" for lab, _, why in tried))
    meeting = [(k, p) for k, p in done if p.metrics.get("coverage_met", 0.0) >= 1.0]
    if meeting:
        k, best = min(meeting, key=lambda kp: drive_cost(kp[1], turn_cost_m))
    else:  # of those within COVERAGE_TIE of the most covering, the one driven soonest
        most = max(p.metrics["coverage_ratio"] for _, p in done)
        near = [(k, p) for k, p in done if p.metrics["coverage_ratio"] >= most - COVERAGE_TIE]
        k, best = min(near, key=lambda kp: drive_cost(kp[1], turn_cost_m))
    figures = "; ".join(
        f"{lab}: " + (f"path {p.metrics['path_length_m']:.1f} m, {p.metrics.get('turning_rev', 0.0):.1f} rev, "
                      f"coverage {p.metrics['coverage_ratio']:.4f}, "
                      f"{int(p.metrics['n_cells'])} cells, {p.metrics['planning_time_s']:.2f} s"
                      if p is not None else why)
        for lab, p, why in tried)
    shortest = ("the shortest plan meeting the coverage target" if turn_cost_m <= 0 else
                f"the least length plus {turn_cost_m:g} m a revolution turned, of the plans meeting the coverage target")
    most_covering = (f"none meets the coverage target: of those covering within {COVERAGE_TIE:g} of the most, "
                     + ("the shortest" if turn_cost_m <= 0 else f"the least length plus {turn_cost_m:g} m a revolution"))
    best.notes = [f"decomposition auto chose {tried[k][0]} (" + (shortest
                  if meeting else most_covering)
                  + f"); candidates: {figures}"] + best.notes
    best.chosen = tried[k][0]
    best.metrics["auto_choice"] = float(k)
    best.metrics["auto_candidates"] = float(len(tried))
    best.metrics["planning_time_s"] = time.perf_counter() - t0 - best.metrics.get("metrics_time_s", 0.0)
    return best


def coverage_check(plan: Plan, width: float, clearance: float, within: Polygon | None = None) -> list[str]:
    """Put the coverage target (min(0.995, reachable - 0.005)) and whether the route meets it in
    the plan's metrics (``coverage_target``, ``reachable_ratio``, ``coverage_met``: 1 or 0); a plan
    short of it gets a note naming the largest pieces left and why (beyond what a swath-wide disc
    reaches where the path may run, or reachable but left by the pattern and its fills)."""
    area = plan.covered_area
    reach, target = coverage_target(area, width, clearance, within)
    got = plan.metrics["coverage_ratio"]
    met = got >= target - 1e-9
    plan.metrics.update(reachable_ratio=reach, coverage_target=target, coverage_met=float(met))
    if met:
        return []
    left = area.difference(swath(plan.path, width, quad_segs=4))  # an estimate, for the note
    pieces = sorted((g for g in shapely.get_parts(left) if g.area > 0), key=lambda g: -g.area)
    reachable = reachable_region(area, width, clearance, within)
    beyond = float(shapely.area(shapely.difference(left, reachable))) if not reachable.is_empty else left.area
    where = ", ".join(f"{g.area:.2g} m2 at ({g.centroid.x:.2f}, {g.centroid.y:.2f})" for g in pieces[:3])
    return [f"coverage {got:.4f} is short of the target {target:.4f} (reachable {reach:.4f}): "
            f"{left.area:.3g} m2 unswept in {len(pieces)} piece(s), the largest {where}; "
            f"{beyond:.3g} m2 of it lies beyond what a swath-wide disc reaches where the path may run "
            f"(passages or corners narrower than max(half the swath, the robot's radius)), the rest is "
            f"reachable but left by the pattern and its fills"]


def single_pass(area: Polygon, clearance: float, width: float) -> CellPattern | None:
    """One sweep line for an area no cell pattern found a line in: along the long axis of the
    largest piece of the area shrunk by the clearance (where the robot's centre fits), through its
    pole of inaccessibility; a point there where the piece is one. None where the robot fits nowhere."""
    scale = max(1.0, *map(abs, area.bounds))
    inset = max(clearance, 1e-7 * scale)
    region = area.buffer(-inset)
    parts = [g for g in shapely.get_parts(region) if isinstance(g, Polygon) and not g.is_empty]
    if not parts:
        return None
    piece = max(parts, key=lambda g: g.area)
    centre = polylabel(piece, tolerance=max(1e-3 * width, 1e-9 * scale))
    c = np.array([centre.x, centre.y])
    rect = np.asarray(piece.minimum_rotated_rectangle.exterior.coords)[:4]
    sides = np.diff(np.vstack([rect, rect[:1]]), axis=0)[:2]
    axis = sides[int(np.argmax(np.hypot(*sides.T)))]
    n = float(np.hypot(*axis))
    angle = float(math.atan2(axis[1], axis[0])) if n > 0 else 0.0
    line = np.array([c, c])
    if n > 0:
        u = axis / n
        reach = 2.0 * float(np.hypot(*(rect.max(axis=0) - rect.min(axis=0)))) + width
        chord = shapely.linestrings([c - reach * u, c + reach * u]).intersection(piece)
        pieces = [g for g in shapely.get_parts(chord) if g.geom_type == "LineString" and not g.is_empty]
        if pieces:
            best = min(pieces, key=lambda g: g.distance(centre))
            line = np.asarray(best.coords)[[0, -1]]
    return CellPattern(0, area, angle, [line.astype(float)], None)


def too_small(area: Polygon, clearance: float) -> str:
    """The error for an area the robot's centre fits nowhere in."""
    r = float(polylabel(area, tolerance=1e-4 * max(1.0, area.length)).distance(area.boundary))
    return (f"the area is too small for the robot: its widest inscribed circle has radius {r:.3g} m, "
            f"less than the {clearance:g} m the path keeps from the walls (robot.radius + robot.margin, "
            f"or more where the simplified outline cuts deeper into the area), so the robot fits nowhere "
            f"in the area ({area.area:.3g} m2 as simplified)")


def transit_space(area: Polygon, patterns: list[CellPattern], clearance: float) -> tuple[Polygon, list[str]]:
    """Where transits run: the area shrunk by ``clearance`` (or a hair less, so that every pattern
    end lies strictly inside it) when that keeps one piece, else the area itself (with a note)."""
    if clearance <= 0:
        return area, []
    ends = [p for pat in patterns for k in (0, 1, 2, 3) for p in pat.endpoints(k)]
    inset = clearance
    if ends:
        nearest = float(shapely.distance(area.boundary, shapely.points(np.asarray(ends))).min())
        inset = min(clearance, nearest - 1e-4)
    # 8 segments per quarter circle (GEOS: 16) round the corners of obstacles: their chords come
    # at most 0.5 % of the inset closer to the corner, and the visibility graph has a third
    # fewer reflex vertices to pair (a 1000-vertex area with 20 holes: 2562 -> 1620)
    shrunk = area.buffer(-inset, quad_segs=8) if inset > 0 else area
    ok = inset >= 0.95 * clearance and isinstance(shrunk, Polygon) and not shrunk.is_empty
    if ok and (not ends or bool(shapely.covers(shrunk, shapely.points(np.asarray(ends))).all())):
        return shrunk, []
    return area, [f"transits keep no clearance: the area shrunk by {clearance} m falls apart or leaves "
                  "pattern ends outside it (a passage narrower than the robot?)"]


def robot_space(area: Polygon, patterns: list[CellPattern], clearance: float, start: np.ndarray | None = None
                ) -> tuple[Polygon | None, list[int], list[str]]:
    """Where a robot of radius ``clearance`` can go when the area shrunk by it falls apart: the
    piece ``start`` is in or beside (within three clearances: a wall's corner), else the one
    holding the most pattern area (every end of a pattern inside it); the indices of the patterns
    in it, and a note on the cells beyond (None when no piece holds a pattern)."""
    # as transit_space, 5 % of the clearance is the tolerance (a sweep end at the clearance
    # from a hole's corner lies outside the polygonal offset's chords)
    shrunk = area.buffer(-0.95 * clearance, quad_segs=8)
    pieces = [g for g in shapely.get_parts(shrunk) if isinstance(g, Polygon) and not g.is_empty]
    if not pieces or not patterns:
        return None, [], []
    ends = np.array([[p for k in (0, 1, 2, 3) for p in pat.endpoints(k)] for pat in patterns])  # (n, 8, 2)
    if start is not None and area.covers(Point(start)):
        d = shapely.distance(np.array(pieces, dtype=object), Point(start))
        if d.min() <= 3.0 * clearance:
            pieces = [pieces[int(np.argmin(d))]]
    best, best_area, best_reach = None, 0.0, []
    for g in pieces:
        shapely.prepare(g)
        inside = shapely.covers(g, shapely.points(ends.reshape(-1, 2))).reshape(len(patterns), -1).all(axis=1)
        got = float(sum(patterns[i].cell.area for i in np.flatnonzero(inside)))
        if got > best_area:
            best, best_area, best_reach = g, got, [int(i) for i in np.flatnonzero(inside)]
    if best is None:
        return None, [], []
    n_out = len(patterns) - len(best_reach)
    lost = sum(p.cell.area for p in patterns) - best_area
    note = (f"the robot's space (the area shrunk by its clearance, {clearance:g} m) falls apart at passages "
            f"narrower than the robot: {n_out} cell(s) beyond them ({lost:.3g} m2, "
            f"{100 * lost / area.area:.2g} % of the area) are left out, transits keep the clearance")
    return best, best_reach, [note]


def _check_visits(visits: list[Visit], n: int) -> None:
    seen = sorted(v.cell for v in visits)
    if seen != list(range(n)):
        raise PlanningError(f"the stitcher did not visit every cell exactly once (got {seen}, expected 0..{n - 1})")
    bad = [v for v in visits if v.variant not in (0, 1, 2, 3)]
    if bad:
        raise PlanningError(f"the stitcher returned invalid pattern variants: {bad}")


def prepare(mission: Mission) -> PreparedArea:
    """The mission's area, prepared; geometry problems are reported at the area's YAML line."""
    start = tuple(mission.start) if mission.start is not None else None
    try:
        return prepare_area(mission.area, mission.base_dir, start)
    except (GeometryError, MissionError) as exc:
        if isinstance(exc, MissionError) and exc.file is not None:
            raise
        key = "polygon" if mission.area.polygon is not None else "file"
        loc: tuple = ("area", key)
        detail = exc.message if isinstance(exc, MissionError) else str(exc)
        field = f"area.{key}"
        hole = re.match(r"holes? (\d+)", detail)
        if key == "polygon" and mission.area.holes and hole:
            # a hole's problem at its own entry: "hole 0 is outside ...", "holes 0 and 2 overlap"
            loc, field = ("area", "holes", int(hole.group(1))), f"area.holes[{hole.group(1)}]"
        if isinstance(exc, MissionError) and exc.field:
            field = exc.field
            if field.startswith(("area.crs", "start")):  # at its own line
                loc = tuple(field.split("."))
        raise MissionError(detail, file=mission.source, line=mission.line_of(loc), field=field) from None


def plan_mission(mission: Mission | str | Path | dict[str, Any], registry: Registry | None = None) -> Plan:
    """The offline plan of a mission: prepare the area, then :func:`plan_area` with its plugins."""
    t0 = time.perf_counter()
    mission, registry = _as_mission(mission, registry)
    prepared = prepare(mission)
    area = prepared.polygon
    # Douglas-Peucker's chords across a wall's dents add slivers outside the area given: a path
    # kept deeper than them from the simplified walls stays inside it (and fit_to_free_space
    # below keeps the robot's footprint inside it)
    as_given = given_free_space(prepared, avoid_specks=False)  # the specks filled, as the area has them
    depth = simplified_excess_depth(as_given, area) if as_given is not None else 0.0
    clearance = max(mission.robot.radius + mission.robot.margin,
                    1.05 * depth + 1e-9 * max(1.0, *map(abs, area.bounds)) if depth else 0.0)
    plan = plan_area(
        area,
        prepared.start if prepared.start is not None else start_point(mission, area),
        decomposer=instantiate(mission, "decomposition", registry),
        pattern=instantiate(mission, "pattern", registry),
        stitcher=instantiate(mission, "stitching", registry),
        transit=instantiate(mission, "transit", registry),  # type: ignore[arg-type]
        spacing=mission.robot.spacing,
        width=mission.robot.coverage_width,
        seed=mission.seed,
        clearance=clearance,
        start_fixed=mission.start is not None,
        given=given_free_space(prepared, mission.area.specks == "avoid"),
        keep=mission.robot.radius + mission.robot.margin,
        walls=as_given,
    )
    plan.metrics["planning_time_s"] = time.perf_counter() - t0 - plan.metrics["metrics_time_s"]
    plan.notes = prepared.notes + plan.notes
    plan.frame = prepared.frame  # the outputs write the plan back in the caller's frame
    return plan
