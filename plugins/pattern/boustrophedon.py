"""Boustrophedon sweep pattern in each cell's MSA direction: the plugin, its options and its rules.

The stages live in their own modules, and :meth:`Boustrophedon.pattern` runs them in order:
the sweep lines (:mod:`.lines`, or :mod:`.grid` for one grid over the area), the lines fitted to
the cell and the walls (:mod:`.clip`), spurs (:mod:`.spurs`), turns kept inside and corner cuts
(:mod:`.turns`), and the chains of a line's pieces (:mod:`.pieces`).
:meth:`Boustrophedon.touch_up` adds the route's gap spurs (:mod:`.gap_spurs`).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Annotated, Literal

import numpy as np
import shapely
from pydantic import Field
from shapely.geometry import Polygon

from covplan.coverage import coverage_target
from covplan.geometry import MONOTONE_JAG, msa_direction
from covplan.interfaces import Options, PatternPlanner
from covplan.types import CellPattern, PassPattern, Segment
from covplan_plugins.pattern.clip import clip_lines, clip_to, run_on_along_walls, run_on_past_edges
from covplan_plugins.pattern.gap_spurs import choose_gap_spurs, insert_spurs
from covplan_plugins.pattern.grid import grid_angle, grid_lines, grid_offsets
from covplan_plugins.pattern.lines import (
    cell_lines,
    merge_flat_runs,
    monotone_direction,
    non_convex,
    outer_side_line,
    plain_lines,
    ring_ccw,
    run_into_tails,
    sweep_angle,
    sweep_offsets,
)
from covplan_plugins.pattern.perimeter import pass_band, perimeter_paths
from covplan_plugins.pattern.pieces import (
    chains,
    join_detour,
    joined_chains,
    ordered_chains,
    reroute_blocked,
)
from covplan_plugins.pattern.regions import AreaCache, AreaGeometry
from covplan_plugins.pattern.spurs import (
    SPUR_ANGLES_DEG,
    SPUR_FRACTIONS,
    SPUR_GAP_LOSS,
    corner_spurs,
    end_spurs,
    ghost_spurs,
    pooled_spur_fractions,
    walk_ring,
)
from covplan_plugins.pattern.turns import corner_cut_depths, safe_turns

#: the plugin's surface, and the stages' helpers that callers imported from here before the
#: pattern was split into its stage modules
__all__ = [
    "SPUR_ANGLES_DEG", "SPUR_FRACTIONS", "SPUR_GAP_LOSS", "TUNING", "Boustrophedon", "BoustrophedonParams",
    "PatternRules", "corner_cut_depths", "grid_offsets", "merge_flat_runs", "monotone_direction", "non_convex",
    "outer_side_line", "pooled_spur_fractions", "ring_ccw", "run_into_tails", "sweep_offsets", "walk_ring",
]


class BoustrophedonParams(Options):
    """The choices a user makes: the sweep direction, one line grid or one per cell, and the
    coverage the route must reach. How the pattern reaches walls and corners is fixed
    (:class:`PatternRules`)."""

    angle_deg: float | None = Field(
        None, description="fixed sweep direction in degrees; default: each cell's MSA direction"
    )
    line_grid: Literal["cell", "shared"] = Field(
        "cell",
        description="'cell': each cell spreads its own lines, inset half a swath from each of its sides; "
        "'shared': one grid of lines for the whole area (offsets half a swath in from the area's extreme "
        "plus whole spacings, in the direction angle_deg or, unset, that of the cell's longest edge shared "
        "with another cell: a BCD's slices), each cell sweeping the grid lines it holds, inset lines only "
        "at walls: stacked cells no longer double the lines along their shared sides. For uni-directional "
        "decompositions (bcd)",
    )
    gap_spurs_to: Literal["auto"] | Annotated[float, Field(gt=0, le=1)] | None = Field(
        "auto",
        description="coverage the whole route must reach: after stitching, out-and-back spurs from the "
        "route into the largest pieces its swath left unswept (the wedges beside walls nearly along the "
        "sweeps, the strips between cells at a hole's side, corners), the most area per metre first, until "
        "the coverage ratio reaches this; 'auto': the plan's coverage target, min(0.995, reachable - "
        "0.005) where reachable is the share a swath-wide disc centred where the path may run reaches; "
        "None: off (the paper's plain patterns). A spur sweeps at most half a swath per metre, so this "
        "buys coverage with length",
    )
    walls: Literal["spurs", "perimeter"] = Field(
        "perimeter",
        description="how the route reaches walls and obstacles: 'spurs', lines run to half a swath (or the robot's "
        "clearance) from them, with spurs into the corners they miss; 'perimeter', one pass round every wall and "
        "obstacle at that inset, the lines ending where their swath meets the pass's. The pass trades the spurs' "
        "turns for its own length along the walls",
    )


#: the pattern's fixed rules (:class:`PatternRules` attributes), which :meth:`Boustrophedon.tuned`
#: may change for an experiment or a test
TUNING = ("piece_min", "spurs", "spur_fraction", "cell_cost", "pack_lines", "coverage_slack", "overlap_edges",
          "corner_run_on", "follow_shared_sides", "follow_side_deg", "sliver_width", "corner_cuts",
          "perimeter_overlap", "perimeter_min", "perimeter_reach")


class PatternRules:
    """How the pattern reaches walls and corners: fixed rules (class constants) that a user does
    not choose, :meth:`Boustrophedon.tuned` changes for an experiment."""

    #: spurs at wall-side line ends and into corners no line reaches: the corners a flat-capped
    #: swath misses where a line ends short of a wall, for the length of the spur out and back
    spurs = True

    #: the longest spur, as a fraction of the way to the neighbouring line's end (its neighbour's
    #: spur does the rest of the gap)
    spur_fraction = 0.5

    #: what :meth:`Boustrophedon.cost` adds per cell, in spacings: the way into and out of a cell that the
    #: paper's Eq. 4 leaves out, so that a decomposition weighs the cell change a merge saves
    cell_cost = 1.0

    #: lines exactly a spacing apart from the side with the longer outer line, the leftover gap at
    #: the shorter one (instead of evenly spread): the same coverage, shorter lines where a cell tapers
    pack_lines = True

    #: share of a cell's area the pattern may leave unswept to save length: a last line for a strip
    #: thinner than this share of the cell's width is dropped, and spurs are shortened while what
    #: they leave (estimated per gap) stays within it
    coverage_slack = 0.001

    #: lines run this many swath widths past edges shared with other cells, so that two cells'
    #: flat-capped swaths at different angles leave no wedge between them
    overlap_edges = 0.25

    #: the outermost lines run on past shared cell edges along a wall, up to this many swath widths,
    #: into the corner a neighbouring cell's sweeps cannot reach
    corner_run_on = 6.0

    #: where no wall side is followed, an outer line follows an edge shared with another cell
    follow_shared_sides = True

    #: the outermost line on a side runs parallel to that side's edge when it is within this angle
    #: (degrees) of the sweep direction: a nearly parallel wall otherwise leaves a wedge; steeper,
    #: the tilted line costs more than the spurs that sweep the wedge instead
    follow_side_deg = 10.0

    #: a cell narrower than this many swath widths (its MSA width) and under :attr:`sliver_area`
    #: swaths squared gets no lines (per-cell grid): its neighbours' run-on lines sweep it, where a
    #: visit to it would cost a transit
    sliver_width = 0.25

    #: a piece of a line the free space cuts, besides its longest, is swept where it is at least this
    #: many insets (half swaths) long: a shorter one sweeps less than the join to it costs
    piece_min = 1.0

    #: where a turn joins two line ends along a straight wall, a spur pointing away from the turn is
    #: swept by a diagonal from up to half a swath before the line's end to its tip instead of out
    #: and back, where that sweeps a superset (:func:`corner_cut_depths`)
    corner_cuts = True

    #: a sliver (``sliver_width``) is left out only if its area is under this many swaths squared,
    #: in an area of more than ``sliver_area_min`` swaths squared (one holding cells wider than it)
    sliver_area = 0.5
    sliver_area_min = 10.0

    #: a non-convex cell counts as monotone across the sweeps up to jags this deep (swath widths)
    monotone_jag = MONOTONE_JAG

    #: the shared grid's direction, taken from a cell's edge, is rounded to this (radians), so that
    #: every cell of a BCD (whose slices' world coordinates carry rounding) finds the same one
    grid_angle_quantum = 1e-9

    #: on the shared grid, corner spurs only into corners where the wall turns by at least this
    #: (degrees; a room's right-angled corner turns by 90): a blunter corner leaves hundredths of a
    #: swath squared, and spurs into every corner of a jagged wall cost far more length than that
    grid_corner_turn_deg = 80.0

    #: ghost spurs walk along the wall's inset ring up to this fraction of the offsets to the
    #: neighbour's line (its spur does the other half, as the two halves of a turn), at most
    #: :attr:`ghost_spur_reach` spacings along it. A quarter of the way straight toward the
    #: neighbour's line end (the spurs' rule inside a cell) left the long wedge where a wall meets
    #: the lines at a shallow angle, and missed the way round a hole's corner
    ghost_spur_fraction = 0.5
    ghost_spur_reach = 2.0

    #: the multiple of ``coverage_slack`` the ghost spurs of a cell may leave unswept of the area
    #: between its outer lines and the neighbours' (:func:`pooled_spur_fractions`): more leaves a
    #: little more of the wall strips for less length
    ghost_spur_slack = 1.5

    #: a ghost spur may come this share of the inset closer to a wall than the lines: a straight spur
    #: along a ring bending round a hole's corner cuts the corner's arc (its swath grazes the hole)
    ghost_spur_graze = 0.1

    #: the walk also sweeps a cell's own gaps where the straight spur toward the neighbouring line
    #: leaves the area (a jag of the wall in the way)
    ghost_walk_inside = True

    #: a line may come this much (as a fraction of the inset) closer to a wall than the inset:
    #: a nearly parallel wall would otherwise drop a whole line for a millimetre
    wall_tolerance = 0.02

    #: with ``walls: perimeter``, the share of a swath by which the swath along the lines' turns
    #: overlaps the perimeter pass's (the turns between line ends run that much nearer the walls
    #: than the pass's inner edge): a margin for walls the lines meet at an angle
    perimeter_overlap = 0.25

    #: a robot's perimeter pass may run this many swaths nearer the walls than half a swath (not
    #: nearer than its clearance): its swath then overlaps the walls, so a pose or following error
    #: along them leaves no strip unswept, and it reaches into a jagged wall's shallow pockets and
    #: corners. The planner gives the pass a map's exact walls, so it keeps the clearance from them
    perimeter_reach = 0.05

    #: a perimeter pass (or, in a re-plan, a piece of one) shorter than this many swaths is left
    #: to the gap fills
    perimeter_min = 1.0

    def turn_keep(self, inset: float, clearance: float) -> float:
        """How far the route's turns and joins keep off the walls: the robot's clearance (never
        more than the lines' own inset), or a tenth of the inset for a point robot. A turn nearer
        a wall than the robot's radius is a leg the guard would refuse."""
        return min(clearance, inset * (1.0 - self.wall_tolerance)) if clearance > 0 else inset / 10.0

    #: gap spurs: pieces under this many swaths squared are left; a spur is at most this many
    #: swaths long and runs this share of a half swath off the walls (its swath grazes them)
    gap_spur_min_piece = 0.02
    gap_spur_reach = 4.0
    gap_spur_graze = 0.1
    #: the gap spurs aim this share of the area above ``gap_spurs_to`` (with ``auto`` never above
    #: what is reachable): 0, but :meth:`Boustrophedon.aiming_higher` raises it for a plan whose
    #: fit to the exact free space took the spurs' route below its coverage target
    gap_spur_headroom = 0.0


class Boustrophedon(PatternRules, PatternPlanner):
    """Back-and-forth sweeps parallel to the cell's MSA edge (paper Eq. 3), spaced at most the
    sweep spacing apart, outermost lines inset by half a swath; ends trimmed half a swath short of
    walls (never of edges shared with other cells) so the swath does not spill outside the area.

    :meth:`cost` is the paper's plain pattern length (Eq. 4), what the decompositions compare.
    The drawn pattern adds what a flat-capped swath needs to reach every wall and corner (fixed
    rules, :class:`PatternRules`): an outermost line parallel to a nearly parallel wall, lines running
    on past shared edges and, along a wall, into a corner a diagonal cut off, spurs at trimmed line
    ends and into corners no line reaches, and lines kept whole past a hole corner that only
    grazes their swath. A line the free space cuts (furniture in a room) keeps every piece: the
    pieces form chains swept one after another (:mod:`covplan_plugins.pattern.pieces`), and a
    join between chains that crosses an obstacle is driven round it in :meth:`touch_up`.

    ``line_grid: shared`` is for uni-directional decompositions (bcd): cells stacked across the
    sweeps otherwise each round their line count up and sweep the strip along every shared side
    twice. On one grid every cell sweeps the grid lines it holds, an inset line only at its walls,
    a line along a wall nearly parallel to the sweeps and spurs along the wall toward the
    neighbour's offset across shared sides, the path kept the inset from every wall point (rounded,
    not mitred at a hole's corners). Lines are parallel to the slices, so a cell narrower than a
    spacing may hold none (its neighbours' lines sweep it) and is left out of the plan."""

    name = "boustrophedon"
    description = "boustrophedon sweeps in each cell's Minimum-Sum-of-Altitudes direction"
    Params = BoustrophedonParams

    def __init__(self, params: BoustrophedonParams | None = None) -> None:
        super().__init__(params)
        self._areas = AreaCache()

    @classmethod
    def tuned(cls, **rules) -> Boustrophedon:
        """An instance with some of its fixed rules (:data:`TUNING`) changed, and its options
        (:class:`BoustrophedonParams`) given alongside: for experiments and tests that compare the
        pattern with and without one of its rules."""
        fields = set(cls.Params.model_fields)
        unknown = sorted(set(rules) - set(TUNING) - fields)
        if unknown:
            raise TypeError(f"not a rule of the boustrophedon pattern: {', '.join(unknown)} (rules: {', '.join(TUNING)})")
        obj = cls(cls.Params(**{k: rules.pop(k) for k in list(rules) if k in fields}))
        for k, v in rules.items():
            setattr(obj, k, v)
        return obj

    def cost(self, cell: Polygon, spacing: float, width: float) -> float:
        """Sweep plus turn length of the plain MSA pattern over the cell's hull (paper Eq. 4's
        path length: straight lines only, no spurs, no side-following outer lines), plus
        ``cell_cost`` spacings for the way into and out of the cell: O(n + lines).

        Without that term two triangles can undercut the square they make by centimetres while
        the drawn patterns differ by a tenth (the triangles' lines meet every wall at 45 degrees)
        and the cell change is a transit."""
        lines = plain_lines(cell, spacing, width, self.params.angle_deg, self.monotone_jag * width)
        if len(lines) == 0:
            return 0.0
        sweep = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1).sum()
        ends = np.where((np.arange(len(lines) - 1) % 2 == 0)[:, None], lines[:-1, 1], lines[:-1, 0])
        starts = np.where((np.arange(len(lines) - 1) % 2 == 0)[:, None], lines[1:, 1], lines[1:, 0])
        return float(sweep + np.linalg.norm(starts - ends, axis=1).sum() + self.cell_cost * spacing)

    def pattern(
        self,
        cell: Polygon,
        spacing: float,
        width: float,
        index: int = 0,
        area: Polygon | None = None,
        clearance: float = 0.0,
    ) -> CellPattern:
        """The cell's sweeps, step by step: a sliver is left to its neighbours' lines; the sweep
        lines; those fitted to the cell and trimmed at the walls, with spurs, safe turns and corner
        cuts (:meth:`_build`); in a cell with obstacles inside, the pieces an obstacle cuts a line
        into are kept where that pays (:meth:`_pieces_or_plain`)."""
        slack = self.coverage_slack if area is not None else 0.0
        if area is not None and self._sliver(cell, area, width):
            return CellPattern(index, cell, self._angle(cell, width), [], None)
        angle, raw, dropped, ghosts = self._sweep_lines(cell, spacing, width, area, clearance, slack)
        build = partial(self._build, cell, raw, angle, ghosts, area, clearance, spacing, width, slack, dropped,
                        index)
        if area is None or not len(cell.interiors):  # pieces round what stands inside the cell
            return build(False)
        return self._pieces_or_plain(build)

    @staticmethod
    def _pieces_or_plain(build) -> CellPattern:
        """``build(pieces)``'s pattern keeping the pieces of the lines an obstacle cuts where the
        ways round it their joins need cost no more than the pieces sweep beyond the plain
        pattern's (a fill sweeping what the pieces do drives about twice their length: half a
        swath a metre, the pieces their length and the joins), else the plain pattern."""
        split = build(True)
        if not isinstance(split, float):
            return split
        plain = build(False)
        if split < math.inf:
            pieces = build(True, accept=True)
            if split <= pieces.sweep_length - plain.sweep_length:
                return pieces
        return plain

    def _sliver(self, cell: Polygon, area: Polygon, width: float) -> bool:
        """A cell left to its neighbours' run-on lines (``sliver_width``): per-cell grid only (the
        shared grid leaves out the cells that hold no grid line), narrow and of a small area."""
        w = self.sliver_width * width
        return (self.params.line_grid == "cell" and w > 0 and cell.area < self.sliver_area * width**2
                and area.area > self.sliver_area_min * width**2 and msa_direction(cell)[0] < w)

    def _angle(self, cell: Polygon, width: float = 0.0) -> float:
        return sweep_angle(cell, self.params.angle_deg, self.monotone_jag * width)

    def _sweep_lines(self, cell: Polygon, spacing: float, width: float, area: Polygon | None, clearance: float,
                     slack: float) -> tuple[float, np.ndarray, float, tuple[float, float] | None]:
        """(angle, lines (n, 2, 2) across the cell's hull, the share of the cell's width a line
        dropped under ``slack`` leaves unswept, the neighbours' grid offsets or None): on the shared
        grid (``line_grid: shared``) where the cell has a neighbour (:func:`grid_lines`), else its
        own lines (:func:`cell_lines`), moved in by what the clearance exceeds half a swath by."""
        max_tilt = math.radians(self.follow_side_deg)
        if self.params.line_grid == "shared" and area is not None:
            geo = self._areas(area)
            angle = grid_angle(cell, geo.boundary(), self.params.angle_deg, self.grid_angle_quantum)
            if angle is not None:
                phase, tol = geo.grid_phase(angle, width)
                raw, ghosts = grid_lines(cell, spacing, width, angle, phase, tol, geo.boundary(), max_tilt, slack)
                return angle, raw, 0.0, ghosts
        margin = max(0.0, clearance - width / 2.0) if area is not None else 0.0
        core = self._core(cell, area, width, clearance)
        angle = self._angle(core, width)
        raw, dropped = cell_lines(core, spacing, width, angle, max_tilt,
                                  None if area is None else self._areas(area).boundary(),
                                  self.follow_shared_sides, self.pack_lines, slack, margin)
        return angle, raw, dropped, None

    def _pass_inset(self, width: float, clearance: float) -> float:
        """How far from the walls the perimeter pass runs: half a swath, less ``perimeter_reach``
        for a robot (``clearance`` > 0, whose pose and following error would otherwise leave a
        strip along the walls), never nearer than its clearance (and the depth of the chords
        round a hole's corner: the footprint fit would cut a chord nearer)."""
        if clearance <= 0:
            return width / 2.0
        return max(clearance / math.cos(math.pi / 16), width / 2.0 - self.perimeter_reach * width)

    def _perimeter_depth(self, width: float, clearance: float) -> float:
        """With ``walls: perimeter``, how far from the walls the lines end: the pass's inset plus
        the share of a swath its swath leaves to theirs."""
        return self._pass_inset(width, clearance) + (1.0 - self.perimeter_overlap) * width

    def _core(self, cell: Polygon, area: Polygon | None, width: float, clearance: float) -> Polygon:
        """What the cell's lines are to sweep: with ``walls: perimeter``, the cell beyond the pass's
        swath (its largest piece), else the cell. Its lines are spread and directed over it: the
        outermost line beside a wall then sweeps on from the pass's swath, and a corridor's cell,
        short along the corridor, gets one line along the strip the passes leave, not stubs across it."""
        if self.params.walls != "perimeter" or area is None:
            return cell
        core = cell.intersection(self._areas(area).inner(self._pass_inset(width, clearance) + width / 2.0))
        parts = [g for g in shapely.get_parts(core) if isinstance(g, Polygon) and g.area > 0]
        return max(parts, key=lambda g: g.area) if parts else cell

    def _build(self, cell: Polygon, raw: np.ndarray, angle: float, ghosts, area: Polygon | None, clearance: float,
               spacing: float, width: float, slack: float, dropped: float, index: int, pieces: bool,
               accept: bool = False) -> CellPattern | float:
        """The pattern from the cell's raw lines: fitted to the cell, trimmed at the walls, each
        chain of lines finished (:meth:`_finish`). With ``pieces``, a line the free space cuts
        keeps its pieces (chains joined in order); where a join between chains would cross an
        obstacle, unless ``accept``, the length of the ways round comes back instead
        (:func:`~covplan_plugins.pattern.pieces.join_detour`)."""
        concave = non_convex(cell)
        raw, ids = self._fit_to_cell(cell, raw, ghosts, area, width, concave, pieces)
        if area is None or not len(raw):
            return CellPattern(index, cell, angle, [ln.copy() for ln in raw], None)
        geo = self._areas(area)
        rounded = ghosts is not None
        lines, kept, inset = self._trim_at_walls(raw, geo, width, clearance, rounded, concave, pieces)
        trimmed = np.linalg.norm(lines - raw[kept], axis=2) > 1e-7
        groups = chains(lines, ids[kept], angle, 1e-9 * max(1.0, width)) if len(lines) and pieces else []
        finish = partial(self._finish, cell, ghosts=ghosts, angle=angle, geo=geo, inset=inset, rounded=rounded,
                         spacing=spacing, width=width, slack=slack, dropped=dropped)
        if len(groups) <= 1:
            lines, spurs, cuts = finish(lines, trimmed)
            return CellPattern(index, cell, angle, [ln.copy() for ln in lines], spurs, cuts)
        # several chains: each swept as a pattern of its own, in boustrophedon order
        parts = ordered_chains([finish(lines[g], trimmed[g]) for g in groups])
        if not parts:
            return CellPattern(index, cell, angle, [], None)
        if not accept:
            detour = join_detour(parts, lines, ids[kept], geo.inner(inset / 10.0, rounded),
                                 geo.inner(inset * (1 - self.wall_tolerance), True), width)
            if detour is not None:
                return detour
        return CellPattern(index, cell, angle, *joined_chains(parts))

    def _fit_to_cell(self, cell: Polygon, raw: np.ndarray, ghosts, area: Polygon | None, width: float,
                     concave: bool, pieces: bool) -> tuple[np.ndarray, np.ndarray]:
        """(lines, the sweep line each lies on): the raw lines clipped to the cell (across a jag of
        a nearly monotone cell a line is kept whole; one the cell cuts, with ``pieces``, in pieces),
        then, within an area, run on past shared edges (``overlap_edges``) and along walls
        (``corner_run_on``)."""
        ids = np.arange(len(raw))
        if concave:
            raw, ids = clip_to(raw, cell, return_index=True, bridge=cell.buffer(self.monotone_jag * width),
                               pieces=self.piece_min * width / 2.0 if pieces else None)
        elif not cell.equals(cell.convex_hull):
            raw, ids = clip_to(raw, cell, return_index=True)
        if area is not None and self.overlap_edges > 0 and len(raw):
            e = self.overlap_edges * width
            # on the shared grid a line following a wall may run up to half a swath beside the cell
            reach = max(e, 0.51 * width) if ghosts is not None else e
            raw, ids = run_on_past_edges(raw, ids, cell, e, reach)
        if area is not None and self.corner_run_on > 0 and len(raw):
            raw = run_on_along_walls(raw, self._areas(area).wall_band(width), self.corner_run_on * width)
        return raw, ids

    def _trim_at_walls(self, raw: np.ndarray, geo: AreaGeometry, width: float, clearance: float, rounded: bool,
                       concave: bool, pieces: bool) -> tuple[np.ndarray, np.ndarray, float]:
        """(lines, index of each in ``raw``, inset): line ends trimmed half a swath (never less than
        the robot's clearance) short of the walls (:func:`clip_lines`). A convex cell's line cut by
        the walls keeps its longest piece: its neighbours' lines and the fills sweep the rest for
        less than the joins between pieces cost. A cell everywhere narrower than a swath at the
        walls runs where the robot fits (a non-convex cell's sliver along a wall has no neighbour
        whose lines reach it)."""

        def clip(inset: float) -> tuple[np.ndarray, np.ndarray]:
            return clip_lines(raw, geo.inner(inset, rounded), geo.inner(inset * (1 - self.wall_tolerance), rounded),
                              geo.inner(clearance, rounded), self.piece_min * inset if concave and pieces else None)

        inset = max(width / 2.0, clearance)
        if self.params.walls == "perimeter":
            # the perimeter pass sweeps the band along the walls: lines end where its swath meets theirs
            deep = self._perimeter_depth(width, clearance)
            lines, kept = clip_lines(raw, geo.inner(deep, rounded), geo.inner(deep * (1 - self.wall_tolerance), rounded),
                                     geo.inner(clearance, rounded), self.piece_min * inset if concave and pieces else None)
            return lines, kept, inset
        lines, kept = clip(inset)
        if not len(lines) and (clearance > 0 or concave):
            inset = max(clearance, 0.1 * width)
            lines, kept = clip(inset)
        return lines, kept, inset

    def _finish(self, cell: Polygon, lines: np.ndarray, trimmed: np.ndarray, *, ghosts, angle: float,
                geo: AreaGeometry, inset: float, rounded: bool, spacing: float, width: float, slack: float,
                dropped: float) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Spurs (:mod:`~covplan_plugins.pattern.spurs`: at trimmed ends, along the wall toward a
        neighbour's grid line, into corners), safe turns and corner cuts
        (:mod:`~covplan_plugins.pattern.turns`) of one chain of lines (in sweep order) trimmed at
        the walls: (lines, spurs or None, cuts or None)."""
        spurs = None
        inner = geo.inner(inset * (1 - self.wall_tolerance), rounded)
        budget = max(0.0, slack - dropped)
        spurs_on = self.spurs and self.params.walls == "spurs"  # a perimeter pass sweeps what they would
        if spurs_on and trimmed.any():
            spurs = end_spurs(lines, trimmed, width, inner, budget, self.spur_fraction)
        if spurs_on and ghosts is not None and trimmed.any():
            # a straight spur along a ring that bends round a hole's corner cuts the corner's arc
            loose = geo.inner(inset * (1.0 - self.ghost_spur_graze), True) if self.ghost_spur_graze > 0 else inner
            spurs = ghost_spurs(lines, trimmed, spurs, ghosts, angle, geo.rings(inner), loose, spacing, width,
                                self.ghost_spur_slack * budget, min(self.spur_fraction, self.ghost_spur_fraction),
                                self.ghost_spur_reach, self.ghost_walk_inside)
        if spurs_on and len(lines):
            corners = geo.corners(inset, width, 0.0 if ghosts is None else self.grid_corner_turn_deg)
            spurs = corner_spurs(cell, lines, spurs, corners, width, inner)
        if len(lines) >= 2:
            # a non-convex cell's notch, or, in a convex one, a wall that lines run on past a
            # shared edge end on both sides of (a map's thin obstacle spike), can stand across a turn
            lines, spurs = safe_turns(lines, spurs, geo.inner(inset / 10.0, rounded), width,
                                      reach_back=ghosts is not None)
        if self.corner_cuts and spurs is not None and len(lines) >= 2:
            cuts = corner_cut_depths(lines, spurs, width, inner)
            if (cuts > 0).any():
                return lines, spurs, cuts
        return lines, spurs, None

    def replanning(self) -> Boustrophedon:
        """Spurs, not a perimeter pass, for what a re-plan has left: pieces of cells whose walls
        were mostly swept already, where the pass would run only in bits (its rules kept)."""
        if self.params.walls == "spurs":
            return self
        return self._variant(self.params.model_copy(update={"walls": "spurs"}))

    def _variant(self, params: BoustrophedonParams) -> Boustrophedon:
        """This pattern with ``params``, its tuned rules (:data:`TUNING`) kept."""
        other = type(self)(params)
        other.__dict__.update({k: v for k, v in self.__dict__.items() if k in TUNING})
        return other

    def aiming_higher(self, extra: float) -> Boustrophedon | None:
        """This pattern with its gap spurs aiming ``extra`` (a share of the area) higher; None
        without gap spurs. The planner asks for it when the route fell short of its target."""
        if self.params.gap_spurs_to is None or extra <= 0:
            return None
        other = self._variant(self.params)
        other.gap_spur_headroom = self.gap_spur_headroom + extra
        return other

    def wall_passes(self, area: Polygon, width: float, clearance: float = 0.0, region: Polygon | None = None,
                    first_index: int = 0) -> list[CellPattern]:
        """With ``walls: perimeter``, one pass round every wall and obstacle, at about the lines'
        wall inset (:meth:`_pass_inset`): :mod:`~covplan_plugins.pattern.perimeter`. None with
        ``walls: spurs``."""
        if self.params.walls != "perimeter":
            return []
        geo = self._areas(area)
        inset = self._pass_inset(width, clearance)
        paths = perimeter_paths(geo.inner(inset, True), geo.inner(inset * (1 - self.wall_tolerance), True),
                                region, self.wall_tolerance * inset, self.perimeter_min * width)
        passes = []
        for path in paths:
            band = pass_band(path, width, area)
            if not band.is_empty:
                passes.append(PassPattern.along(first_index + len(passes), band, path))
        return passes

    def touch_up(self, segments: list[Segment], area: Polygon, width: float, clearance: float = 0.0,
                 region: Polygon | None = None) -> list[Segment]:
        """Joins between a cell's chains of line pieces that cross an obstacle driven round it
        (:func:`~covplan_plugins.pattern.pieces.reroute_blocked`), then gap spurs
        (``gap_spurs_to``) into ``region`` (default the area): see
        :mod:`covplan_plugins.pattern.gap_spurs`."""
        if not segments:
            return segments
        geo = self._areas(area)
        inset = max(width / 2.0, clearance)
        # safe_turns keeps turns a tenth of the inset in (pulling lines back to keep more costs
        # coverage); a turn or join nearer a wall than the robot's clearance goes round instead
        check = geo.inner(self.turn_keep(inset, clearance), True)
        ways = [geo.inner(inset * (1 - self.wall_tolerance), True)]
        if clearance > 0:
            ways.append(geo.inner(clearance, True))
        segments = reroute_blocked(segments, check, ways, width)
        target = self.params.gap_spurs_to
        if target is None:
            return segments
        if target == "auto":
            reach, target = coverage_target(area if region is None else region, width, clearance)
            target = max(target, min(target + self.gap_spur_headroom, reach - 1e-3))
        else:
            target = min(float(target) + self.gap_spur_headroom, 1.0)
        inner = geo.inner(inset, True)
        loose = geo.inner(max(clearance, inset * (1.0 - self.gap_spur_graze)), True)
        spurs = choose_gap_spurs(segments, area if region is None else region, inner, loose, width, target,
                                 self.gap_spur_min_piece * width**2, self.gap_spur_reach * width)
        return insert_spurs(segments, spurs)
