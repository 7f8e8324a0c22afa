"""Boustrophedon sweep pattern in each cell's Minimum-Sum-of-Altitudes direction."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
import shapely
from pydantic import Field
from shapely.geometry import LineString, Polygon

from covplan.coverage import coverage_target
from covplan.geometry import MONOTONE_JAG, msa_direction, ring_coords, rotate_points
from covplan.interfaces import Options, PatternPlanner
from covplan.types import CellPattern, Segment
from covplan_plugins.pattern.clip import near_lines, oriented
from covplan_plugins.pattern.gap_spurs import choose_gap_spurs, insert_spurs
from covplan_plugins.pattern.grid import grid_offsets, wall_side_chord
from covplan_plugins.pattern.lines import (
    clip_beyond_chord,
    dropped_strip,
    line_spans,
    merge_flat_runs,
    monotone_direction,
    non_convex,
    outer_side_line,
    packed_offsets,
    ring_ccw,
    run_into_tails,
    segments_cross,
    sweep_offsets,
    wall_edges,
)
from covplan_plugins.pattern.pieces import (
    chains,
    free_path,
    order_chains,
    reroute_blocked,
    reversed_chain,
)
from covplan_plugins.pattern.spurs import (
    SPUR_ANGLES_DEG,
    SPUR_FRACTIONS,
    SPUR_GAP_LOSS,
    convex_corners,
    pooled_spur_fractions,
    walk_ring,
)
from covplan_plugins.pattern.turns import corner_cut_depths

#: the plugin's surface, and the stages' helpers that callers imported from here before the
#: pattern was split into its stage modules
__all__ = [
    "SPUR_ANGLES_DEG", "SPUR_FRACTIONS", "SPUR_GAP_LOSS", "TUNING", "Boustrophedon", "BoustrophedonParams",
    "corner_cut_depths", "grid_offsets", "merge_flat_runs", "monotone_direction", "non_convex",
    "outer_side_line", "pooled_spur_fractions", "ring_ccw", "run_into_tails", "sweep_offsets", "walk_ring",
]


class BoustrophedonParams(Options):
    """The choices a user makes: the sweep direction, one line grid or one per cell, and the
    coverage the route must reach. How the pattern reaches walls and corners is fixed (the
    class constants of :class:`Boustrophedon`)."""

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


#: the pattern's fixed rules (:class:`Boustrophedon` attributes), which :meth:`Boustrophedon.tuned`
#: may change for an experiment or a test
TUNING = ("piece_min", "spurs", "spur_fraction", "cell_cost", "pack_lines", "coverage_slack", "overlap_edges",
          "corner_run_on", "follow_shared_sides", "follow_side_deg", "sliver_width", "corner_cuts")


class Boustrophedon(PatternPlanner):
    """Back-and-forth sweeps parallel to the cell's MSA edge (paper Eq. 3), spaced at most the
    sweep spacing apart, outermost lines inset by half a swath; ends trimmed half a swath short of
    walls (never of edges shared with other cells) so the swath does not spill outside the area.

    :meth:`cost` is the paper's plain pattern length (Eq. 4), what the decompositions compare.
    The drawn pattern adds what a flat-capped swath needs to reach every wall and corner (fixed
    rules, class constants): an outermost line parallel to a nearly parallel wall, lines running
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

    #: spurs at wall-side line ends and into corners no line reaches: the corners a flat-capped
    #: swath misses where a line ends short of a wall, for the length of the spur out and back
    spurs = True
    #: the longest spur, as a fraction of the way to the neighbouring line's end (its neighbour's
    #: spur does the rest of the gap)
    spur_fraction = 0.5
    #: what :meth:`cost` adds per cell, in spacings: the way into and out of a cell that the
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

    def __init__(self, params: BoustrophedonParams | None = None) -> None:
        super().__init__(params)
        self._area_cache: dict = {}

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

    def _per_area(self, area: Polygon, key: tuple, build):
        """``build()`` cached for this ``area`` object and ``key``; the cache holds the area itself,
        so a new area that reuses a freed one's id() is never served the old one's geometry."""
        held = self._area_cache.get(id(area))
        if held is None or held[0] is not area:
            if len(self._area_cache) > 8:
                self._area_cache.clear()
            held = self._area_cache[id(area)] = (area, {})
        if key not in held[1]:
            held[1][key] = build()
        return held[1][key]

    def _boundary(self, area: Polygon):
        """The area's walls (prepared, cached)."""

        def build():
            walls = area.boundary
            shapely.prepare(walls)
            return walls

        return self._per_area(area, ("boundary",), build)

    #: a sliver (``sliver_width``) is left out only if its area is under this many swaths squared,
    #: in an area of more than ``sliver_area_min`` swaths squared (one holding cells wider than it)
    sliver_area = 0.5
    sliver_area_min = 10.0

    def _sliver(self, cell: Polygon, area: Polygon, width: float) -> bool:
        """A cell left to its neighbours' run-on lines (``sliver_width``): per-cell grid only (the
        shared grid leaves out the cells that hold no grid line), narrow and of a small area."""
        w = self.sliver_width * width
        return (self.params.line_grid == "cell" and w > 0 and cell.area < self.sliver_area * width**2
                and area.area > self.sliver_area_min * width**2 and msa_direction(cell)[0] < w)

    #: a non-convex cell counts as monotone across the sweeps up to jags this deep (swath widths)
    monotone_jag = MONOTONE_JAG

    def _angle(self, cell: Polygon, width: float = 0.0) -> float:
        if self.params.angle_deg is not None:
            return math.radians(self.params.angle_deg)
        angle = msa_direction(cell)[1]
        if not non_convex(cell):
            return angle
        return monotone_direction(ring_ccw(cell), angle, self.monotone_jag * width)

    def _raw_lines(
        self,
        cell: Polygon,
        spacing: float,
        width: float,
        follow_sides: bool = True,
        area: Polygon | None = None,
        slack: float = 0.0,
        margin: float = 0.0,
    ) -> tuple[float, np.ndarray, float]:
        """(angle, lines (n, 2, 2) in the world frame clipped to the cell's hull, the share of the
        cell's width a line dropped under ``slack`` leaves unswept (:func:`sweep_offsets`)).

        Lines are parallel to the sweep direction except the outermost ones, which follow a side
        edge nearly parallel to it (:func:`outer_side_line`): the swath then touches that side along
        its whole length instead of leaving a thin wedge the width of the side's slope.
        ``margin`` moves the outermost lines that much further in (a robot wider than its swath:
        its centre keeps its radius from the walls, so lines half a swath in would be trimmed away).
        """
        if self.params.line_grid == "shared" and area is not None and follow_sides:
            grid = self._grid_lines(cell, spacing, width, area, slack)
            if grid is not None:
                return grid[:3]
        angle = self._angle(cell, width)
        hull = ring_ccw(cell.convex_hull)
        ring = rotate_points(hull, -angle)
        lo, hi = ring[:, 1].min(), ring[:, 1].max()
        if margin > 0:
            lo, hi = (lo + margin, hi - margin) if hi - lo > 2 * margin else ((lo + hi) / 2,) * 2
        max_tilt = math.radians(self.follow_side_deg) if follow_sides else 0.0
        sides: dict[int, np.ndarray] = {}
        if hi - lo > width + 1e-12 and max_tilt > 0:
            walls = None if area is None else wall_edges(hull, self._boundary(area))
            for top in (False, True):
                chord = outer_side_line(ring, top, width, max_tilt, followable=walls)
                if chord is None and walls is not None:
                    # a side bent by a hair where a wall meets a shared edge (or at a facet) is
                    # followed as the one straight edge it nearly is
                    flat, flat_walls = merge_flat_runs(ring, walls, width)
                    if len(flat) < len(ring):
                        chord = outer_side_line(flat, top, width, max_tilt, followable=flat_walls)
                if chord is None and walls is not None and self.follow_shared_sides:
                    # a shared side that drops more than four spacings across the sweeps meets their
                    # ends, which run on past it, as the neighbour's do: nothing to follow there
                    chord = outer_side_line(ring, top, width, max_tilt, 4.0 * spacing, followable=~walls)
                if chord is not None:
                    sides[int(top)] = chord
            if len(sides) == 2 and segments_cross(sides[0], sides[1]):
                # a thin wedge: tilting both outer lines would cross them; keep the flatter one
                slope = {k: abs(math.atan2(*(c[1] - c[0])[::-1])) for k, c in sides.items()}
                del sides[max(slope, key=slope.get)]
        # a followed side fixes its outer line: the slack drops no line next to it
        ys = sweep_offsets(lo, hi, spacing, width, 0.0 if sides else slack)
        n_full = 1 if hi - lo <= width + 1e-12 else int(math.ceil((hi - lo - width) / spacing - 1e-9)) + 1
        dropped = dropped_strip(hi - lo, spacing, width) / (hi - lo) if len(ys) < n_full else 0.0
        if self.pack_lines and follow_sides and not sides and len(ys) >= 3 and len(ys) == n_full:
            ys = packed_offsets(ring, lo, hi, spacing, width)
        if sides and len(ys) >= 2:
            # the inner lines stay where they are unless a tilted outer line leaves more than a
            # spacing to its neighbour somewhere; then they are spread again up to it
            gap_lo = ys[1] - sides[0][:, 1].min() if 0 in sides else 0.0
            gap_hi = sides[1][:, 1].max() - ys[-2] if 1 in sides else 0.0
            if max(gap_lo, gap_hi) > spacing + 1e-9:
                lo_eff = sides[0][:, 1].min() - width / 2.0 if 0 in sides else lo
                hi_eff = sides[1][:, 1].max() + width / 2.0 if 1 in sides else hi
                ys = sweep_offsets(lo_eff, hi_eff, spacing, width)
        spans = line_spans(ring, ys)
        local = np.stack([np.column_stack((spans[:, 0], ys)), np.column_stack((spans[:, 1], ys))], axis=1)
        if len(ys) >= 2:
            for top, chord in sides.items():
                local[1:-1] = clip_beyond_chord(local[1:-1], chord, top, width)
                local[-1 if top else 0] = chord
        ok = np.isfinite(local).all(axis=(1, 2)) & (np.abs(local[:, 1, 0] - local[:, 0, 0]) > 1e-9)
        if follow_sides and ok.any():
            outer = [int(np.flatnonzero(ok)[0]), int(np.flatnonzero(ok)[-1])]
            for k in sorted({i for i, top in zip(outer, (0, 1), strict=True) if top not in sides}):
                local[k] = run_into_tails(ring, local[k], width)
        world = rotate_points(local[ok].reshape(-1, 2), angle).reshape(-1, 2, 2)
        return angle, world, dropped

    #: the shared grid's direction, taken from a cell's edge, is rounded to this (radians), so that
    #: every cell of a BCD (whose slices' world coordinates carry rounding) finds the same one
    grid_angle_quantum = 1e-9

    def _grid_angle(self, cell: Polygon, area: Polygon) -> float | None:
        """The shared grid's direction: ``angle_deg``, else that of the cell's longest edge shared
        with another cell (every such edge of a BCD cell is a slice), modulo 180 degrees. None for
        a cell of walls only (the whole area): it has no neighbour to share lines with."""
        ring = ring_ccw(cell)
        d = np.roll(ring, -1, axis=0) - ring
        length = np.hypot(d[:, 0], d[:, 1])
        length[wall_edges(ring, self._boundary(area))] = 0.0
        if not length.max() > 0:
            return None
        if self.params.angle_deg is not None:
            return math.radians(self.params.angle_deg)
        k = int(np.argmax(length))
        q = self.grid_angle_quantum
        a = round((math.atan2(d[k, 1], d[k, 0]) % math.pi) / q) * q
        return 0.0 if a >= math.pi - q / 2 else a

    def _grid_phase(self, area: Polygon, angle: float, width: float) -> tuple[float, float]:
        """(the shared grid's first offset: half a swath above the area's lowest point across the
        lines, the tolerance of offsets: 1e-7 of the area's size) in the frame turned by -angle."""

        def build():
            ext = rotate_points(ring_coords(area), -angle)
            size = float(np.ptp(ext, axis=0).max())
            return float(ext[:, 1].min()) + width / 2.0, 1e-7 * max(size, 1e-300)

        return self._per_area(area, ("grid", angle, width), build)

    def _grid_lines(self, cell: Polygon, spacing: float, width: float, area: Polygon, slack: float
                    ) -> tuple[float, np.ndarray, float, tuple[float, float]] | None:
        """:meth:`_raw_lines` on the shared grid (``line_grid: shared``): the grid lines across the
        cell's hull, clipped to it, and inset lines at its wall sides (:func:`grid_offsets`). A side
        is shared where it is made of edges along the lines that are no walls (slices), mixed where
        such a slice is continued by a wall edge, else a wall (a vertex, a wall edge). Also the
        offsets of the neighbours' nearest grid lines past the shared or mixed sides (bottom, top;
        NaN at walls) in the frame turned by -angle, for :meth:`_ghost_spurs`. None for a cell
        without neighbours (:meth:`_grid_angle`): it spreads its own lines."""
        angle = self._grid_angle(cell, area)
        if angle is None:
            return None
        phase, tol = self._grid_phase(area, angle, width)
        ring = rotate_points(ring_ccw(cell.convex_hull), -angle)
        lo, hi = ring[:, 1].min(), ring[:, 1].max()
        own = ring_ccw(cell)
        f = rotate_points(own, -angle)
        g = np.roll(f, -1, axis=0)
        shared = ~wall_edges(own, self._boundary(area))
        kinds = []
        slices = shared & (np.abs(g[:, 1] - f[:, 1]) <= 10 * tol) & (np.abs(g[:, 0] - f[:, 0]) > tol)
        concave = non_convex(cell)
        for side, sign in ((lo, 1.0), (hi, -1.0)):
            on = (np.abs(f[:, 1] - side) <= 10 * tol) & (np.abs(g[:, 1] - side) <= 10 * tol)
            on &= np.abs(g[:, 0] - f[:, 0]) > tol
            kind = "wall" if not (on & shared).any() else "shared" if shared[on].all() else "mixed"
            depth = sign * (f[:, 1] - side)
            if kind == "wall" and concave and (slices & (depth <= width / 2.0 + tol)).any():
                kind = "dip"  # a wall dipping past a slice within half a swath: the neighbour relies on the grid
            kinds.append(kind)
        walls = [k != "shared" for k in kinds]
        # the neighbours' first grid lines beyond shared sides (below lo, above hi)
        k_lo = math.ceil((lo - tol - phase) / spacing) - 1
        k_hi = math.ceil((hi - tol - phase) / spacing)
        beyond = (phase + k_lo * spacing, phase + k_hi * spacing)
        ys = grid_offsets(lo, hi, phase, spacing, width, (kinds[0], kinds[1]),
                          (beyond[0] if not walls[0] else -math.inf, beyond[1] if not walls[1] else math.inf),
                          tol, slack)
        spans = line_spans(ring, ys)
        local = np.stack([np.column_stack((spans[:, 0], ys)), np.column_stack((spans[:, 1], ys))], axis=1)
        ok = np.isfinite(local).all(axis=(1, 2)) & (np.abs(local[:, 1, 0] - local[:, 0, 0]) > 1e-9)
        if ok.any():
            outer = [int(np.flatnonzero(ok)[0]), int(np.flatnonzero(ok)[-1])]
            for k, wall in sorted(set(zip(outer, walls, strict=True))):
                if wall:
                    local[k] = run_into_tails(ring, local[k], width)
        local = local[ok]
        max_tilt = math.radians(self.follow_side_deg)
        if max_tilt > 0:
            # a wall nearly along the lines: a line follows it half a swath in (the grid lines
            # cross it at a shallow angle, or, beside a sliver cell, miss it)
            hull_walls = wall_edges(rotate_points(ring, angle), self._boundary(area))
            for top in (False, True):
                chord = wall_side_chord(ring, top, width, max_tilt, hull_walls, spacing if len(local) else 0.0)
                if chord is None:
                    continue
                if kinds[top] != "shared":  # the chord replaces a straight inset line
                    inset = (hi - min(width / 2.0, (hi - lo) / 2.0)) if top else (lo + min(width / 2.0, (hi - lo) / 2.0))
                    local = local[np.abs(local[:, 0, 1] - inset) > tol]
                local = np.concatenate([local, chord[None]]) if top else np.concatenate([chord[None], local])
        world = rotate_points(local.reshape(-1, 2), angle).reshape(-1, 2, 2)
        ghosts = (math.nan if walls[0] and kinds[0] == "wall" else beyond[0],
                  math.nan if walls[1] and kinds[1] == "wall" else beyond[1])
        return angle, world, 0.0, ghosts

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

    def _ghost_spurs(self, lines: np.ndarray, trimmed: np.ndarray, spurs: np.ndarray | None,
                     ghosts: tuple[float, float], angle: float, inner, inset: float, spacing: float,
                     width: float, area: Polygon, slack: float = 0.0) -> np.ndarray:
        """Spurs from the wall ends of a cell's first and last lines toward the neighbour's nearest
        grid line past a shared side (``ghosts``: its offsets, bottom and top, in the frame turned
        by -angle): the strip along a wall between two cells' lines has no turn, and where the wall
        meets the lines at a shallow angle it is long. Each runs along the edge of ``inner`` (the
        area shrunk by the inset: :func:`walk_ring`) toward the neighbour's offset, to the furthest
        point of that way it reaches in a straight line inside the area shrunk by the inset less
        :attr:`ghost_spur_graze` of it. With a ``slack`` (a share
        of the area between the cell's lines and the neighbours'), as far as
        :func:`pooled_spur_fractions` finds the gaps' share of the budget allows (a wall square to
        the lines needs a quarter of the way, a shallow one half)."""
        n = len(lines)
        spurs = np.full((n, 2, 2, 2), np.nan) if spurs is None else spurs.copy()
        f = min(self.spur_fraction, self.ghost_spur_fraction)
        if f <= 0:
            return spurs
        rings = self._rings(area, inner)
        # a straight spur along a ring that bends round a hole's corner cuts the corner's arc
        loose = self._inner(area, inset * (1.0 - self.ghost_spur_graze), True) if self.ghost_spur_graze > 0 else inner
        todo = []  # (line, end, side, offset of the line, of the neighbour's)
        ys = rotate_points(lines.reshape(-1, 2), -angle)[:, 1].reshape(n, 2)  # each end's offset
        for i, side, y in ((0, 0, ghosts[0]), (n - 1, 1, ghosts[1])):
            if not math.isfinite(y):
                continue
            for e in (0, 1):
                if trimmed[i, e] and not np.isfinite(spurs[i, e, side]).all():
                    todo.append((i, e, side, float(ys[i, e]), y))
        if self.ghost_walk_inside:
            # the cell's own gaps where :meth:`_spurs` found no straight spur (a jag of the wall
            # in the way): the same walk toward the neighbouring line's end offset
            for i, e in np.argwhere(trimmed):
                for side, j in ((0, i - 1), (1, i + 1)):
                    if 0 <= j < n and not np.isfinite(spurs[i, e, side]).all():
                        todo.append((int(i), int(e), side, float(ys[i, e]), float(ys[j, e])))
        if not todo:
            return spurs

        def walk(i: int, e: int, side: int, y_line: float, y: float, frac: float) -> np.ndarray | None:
            way = walk_ring(rings, lines[i, e], angle, 1.0 if side else -1.0, y_line + frac * (y - y_line),
                            self.ghost_spur_reach * spacing, 0.05 * spacing)
            if way is None:
                return None
            fits = shapely.covers(loose, shapely.linestrings(
                np.stack([np.broadcast_to(lines[i, e], way.shape), way], axis=1)))
            return way[int(np.flatnonzero(fits)[-1])] if fits.any() else None

        tips = [walk(*t, f) for t in todo]
        if slack > 0 and any(tp is not None for tp in tips):
            got = [k for k, tp in enumerate(tips) if tp is not None]
            d = np.array([rotate_points((tips[k] - lines[todo[k][0], todo[k][1]])[None, :], -angle)[0] for k in got])
            across = np.array([abs(todo[k][4] - todo[k][3]) for k in got])
            length = np.hypot(*(lines[:, 1] - lines[:, 0]).T)
            between = np.array([length[todo[k][0]] for k in got]) * across
            fracs = pooled_spur_fractions(np.degrees(np.arctan2(np.abs(d[:, 0]), np.abs(d[:, 1]))),
                                          2.0 * np.hypot(d[:, 0], d[:, 1]) * SPUR_FRACTIONS[-1] / f,
                                          across * width / 4.0, slack * between.sum() / 4.0)
            for k, fr in zip(got, fracs, strict=True):
                if fr <= 0:
                    tips[k] = None
                elif fr < f - 1e-12:
                    tips[k] = walk(*todo[k], fr)
        for (i, e, side, _, _), tp in zip(todo, tips, strict=True):
            if tp is not None:
                spurs[i, e, side] = tp
        return spurs

    def _rings(self, area: Polygon, region) -> list:
        """The boundary rings of ``region`` (one of this area's cached inner regions), cached."""

        def build():
            return [r for g in shapely.get_parts(region) for r in (g.exterior, *g.interiors)]

        return self._per_area(area, ("rings", id(region)), build)

    def cost(self, cell: Polygon, spacing: float, width: float) -> float:
        """Sweep plus turn length of the plain MSA pattern over the cell's hull (paper Eq. 4's
        path length: straight lines only, no spurs, no side-following outer lines), plus
        ``cell_cost`` spacings for the way into and out of the cell: O(n + lines).

        Without that term two triangles can undercut the square they make by centimetres while
        the drawn patterns differ by a tenth (the triangles' lines meet every wall at 45 degrees)
        and the cell change is a transit."""
        lines = self._plain_lines(cell, spacing, width)
        if len(lines) == 0:
            return 0.0
        sweep = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1).sum()
        ends = np.where((np.arange(len(lines) - 1) % 2 == 0)[:, None], lines[:-1, 1], lines[:-1, 0])
        starts = np.where((np.arange(len(lines) - 1) % 2 == 0)[:, None], lines[1:, 1], lines[1:, 0])
        return float(sweep + np.linalg.norm(starts - ends, axis=1).sum() + self.cell_cost * spacing)

    def _plain_lines(self, cell: Polygon, spacing: float, width: float) -> np.ndarray:
        """The lines (n, 2, 2) :meth:`_raw_lines` draws without following sides (``follow_sides``
        False, no ``area``), the same arithmetic with one hull less: what :meth:`cost` measures,
        which a decomposition asks for every candidate cell."""
        hull = cell.convex_hull
        if self.params.angle_deg is not None:
            angle = math.radians(self.params.angle_deg)
        else:
            angle = msa_direction(cell)[1]
            if hull.area - cell.area > 1e-9 * hull.area:  # non_convex(cell)
                angle = monotone_direction(ring_ccw(cell), angle, self.monotone_jag * width)
        ring = rotate_points(ring_ccw(hull), -angle)
        ys = sweep_offsets(ring[:, 1].min(), ring[:, 1].max(), spacing, width)
        spans = line_spans(ring, ys)
        ok = np.isfinite(spans).all(axis=1) & (np.abs(spans[:, 1] - spans[:, 0]) > 1e-9)
        local = np.stack([np.column_stack((spans[ok, 0], ys[ok])), np.column_stack((spans[ok, 1], ys[ok]))], axis=1)
        return rotate_points(local.reshape(-1, 2), angle).reshape(-1, 2, 2)

    #: a line may come this much (as a fraction of the inset) closer to a wall than the inset:
    #: a nearly parallel wall would otherwise drop a whole line for a millimetre
    wall_tolerance = 0.02

    def _inner(self, area: Polygon, inset: float, rounded: bool = False):
        """The area shrunk by ``inset`` (prepared, cached per area and inset): where the path may run.

        Mitred (a hole's sharp corner keeps the path up to ten insets off), or ``rounded`` (exactly
        the inset from every wall point; the shared grid: a line ending near a hole's corner has no
        turn of its own sweeping the band its early end leaves along the hole)."""

        def build():
            scale = max(1.0, max(abs(c) for c in area.bounds))
            if rounded:
                inner = area.buffer(-inset + 1e-7 * scale, quad_segs=4)
            else:
                inner = area.buffer(-inset + 1e-7 * scale, join_style="mitre", mitre_limit=10.0)
            shapely.prepare(inner)
            return inner

        return self._per_area(area, ("inner", inset, rounded), build)

    def _clip_lines(self, raw: np.ndarray, area: Polygon, inset: float, clearance: float = 0.0,
                    rounded: bool = False, pieces: bool = True):
        """Lines clipped to the area shrunk by ``inset``; a line that misses it entirely is
        clipped with ``wall_tolerance`` slack instead (a nearly parallel wall must not drop it).

        A line the shrunk area splits into collinear pieces (a wall corner or a hole's corner
        comes within ``inset`` of its middle) is kept whole from its first piece to its last where
        the robot still fits along it (the area shrunk by ``clearance``): only the swath's edge
        grazes the corner, where keeping the longest piece would leave the rest of the line
        unswept. Elsewhere it keeps its longest piece and, with ``pieces``, every other one at
        least :attr:`piece_min` insets long. ``rounded``: :meth:`_inner`'s."""
        bridge = self._inner(area, clearance, rounded)
        least = self.piece_min * inset if pieces else None
        lines, kept = self._clip_to(raw, near_lines(self._inner(area, inset, rounded), raw), return_index=True,
                                    bridge=bridge, pieces=least)
        lost = np.ones(len(raw), dtype=bool)
        lost[kept] = False
        missing = np.flatnonzero(lost)
        if len(missing):
            region = near_lines(self._inner(area, inset * (1 - self.wall_tolerance), rounded), raw[missing])
            more, idx = self._clip_to(raw[missing], region, return_index=True, bridge=bridge, pieces=least)
            if len(more):
                kept = np.concatenate([kept, missing[idx]])
                lines = np.concatenate([lines, more]) if len(lines) else more
                order = np.argsort(kept, kind="stable")
                kept, lines = kept[order], lines[order]
        return lines, kept

    def pattern(
        self,
        cell: Polygon,
        spacing: float,
        width: float,
        index: int = 0,
        area: Polygon | None = None,
        clearance: float = 0.0,
    ) -> CellPattern:
        slack = self.coverage_slack if area is not None else 0.0
        if area is not None and self._sliver(cell, area, width):
            return CellPattern(index, cell, self._angle(cell, width), [], None)
        ghosts: tuple[float, float] | None = None
        grid = self._grid_lines(cell, spacing, width, area, slack) if (
            self.params.line_grid == "shared" and area is not None) else None
        if grid is not None:
            angle, raw, dropped, ghosts = grid
        else:
            margin = max(0.0, clearance - width / 2.0) if area is not None else 0.0
            angle, raw, dropped = self._raw_lines(cell, spacing, width, area=area, slack=slack, margin=margin)
        plain_only = area is None or not len(cell.interiors)  # pieces round what stands inside the cell
        split = self._build(cell, raw, angle, ghosts, area, clearance, spacing, width, slack, dropped, index,
                            not plain_only)
        if not isinstance(split, float):
            return split
        plain = self._build(cell, raw, angle, ghosts, area, clearance, spacing, width, slack, dropped, index, False)
        if split < math.inf:
            # the pieces against the joins round obstacles they need: a fill sweeping what the
            # pieces do drives about twice their length (half a swath a metre), the pieces their
            # length and the joins
            pieces = self._build(cell, raw, angle, ghosts, area, clearance, spacing, width, slack, dropped, index,
                                 True, accept=True)
            if split <= pieces.sweep_length - plain.sweep_length:
                return pieces
        return plain

    def _build(self, cell: Polygon, raw: np.ndarray, angle: float, ghosts, area: Polygon | None, clearance: float,
               spacing: float, width: float, slack: float, dropped: float, index: int, pieces: bool,
               accept: bool = False) -> CellPattern | float:
        """The pattern from the cell's raw lines: clipped to the cell and the walls, spurs, turns.
        With ``pieces``, a line the free space cuts keeps its pieces (chains joined in order); where
        a join between chains would cross an obstacle, unless ``accept``, the length of the ways
        round (the mean of a join's two variants, inf where none is found nearby or where the
        straight ways alone cost more than the pieces sweep beyond each line's longest) comes back
        instead."""

        concave = non_convex(cell)
        ids = np.arange(len(raw))  # which sweep line each piece lies on
        if concave:
            # a line across a jag of a nearly monotone cell is kept whole; one the cell cuts, in pieces
            raw, ids = self._clip_to(raw, cell, return_index=True, bridge=cell.buffer(self.monotone_jag * width),
                                     pieces=self.piece_min * width / 2.0 if pieces else None)
        elif not cell.equals(cell.convex_hull):
            raw, ids = self._clip_to(raw, cell, return_index=True)
        if area is not None and self.overlap_edges > 0 and len(raw):
            # run on past edges shared with other cells, so that the flat-capped swaths of two cells
            # swept at different angles leave no wedge between them (walls trim them back below)
            e = self.overlap_edges * width
            d = raw[:, 1] - raw[:, 0]
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            ext = np.stack([raw[:, 0] - e * d, raw[:, 1] + e * d], axis=1)
            # on the shared grid a line following a wall may run up to half a swath beside the cell
            reach = max(e, 0.51 * width) if ghosts is not None else e
            raw, k = self._clip_to(ext, cell.buffer(reach, join_style="mitre", mitre_limit=2.0), return_index=True)
            ids = ids[k]
        if area is not None and self.corner_run_on > 0 and len(raw):
            raw = self._run_on_along_walls(raw, area, width)
        if area is None or not len(raw):
            return CellPattern(index, cell, angle, [ln.copy() for ln in raw], None)
        # trim line ends at walls: half a swath (never less than the robot's clearance)
        inset = max(width / 2.0, clearance)
        rounded = ghosts is not None
        # a convex cell's line cut by the walls keeps its longest piece: its neighbours' lines and
        # the fills sweep the rest for less than the joins between pieces cost
        lines, kept = self._clip_lines(raw, area, inset, clearance, rounded, concave and pieces)
        if not len(lines) and (clearance > 0 or concave):
            # a cell everywhere narrower than a swath at the walls: run where the robot fits (a
            # non-convex cell's sliver along a wall has no neighbour whose lines reach it)
            inset = max(clearance, 0.1 * width)
            lines, kept = self._clip_lines(raw, area, inset, clearance, rounded, concave and pieces)
        trimmed = np.linalg.norm(lines - raw[kept], axis=2) > 1e-7
        groups = chains(lines, ids[kept], angle, 1e-9 * max(1.0, width)) if len(lines) and pieces else []
        if len(groups) <= 1:
            lines, spurs, cuts = self._finish(cell, lines, trimmed, ghosts, angle, area, inset, rounded, spacing,
                                              width, slack, dropped)
            return CellPattern(index, cell, angle, [ln.copy() for ln in lines], spurs, cuts)
        # several chains: each swept as a pattern of its own, in boustrophedon order
        done = []
        for g in groups:
            ln, sp, ct = self._finish(cell, lines[g], trimmed[g], ghosts, angle, area, inset, rounded, spacing,
                                      width, slack, dropped)
            if len(ln):
                n = len(ln)
                done.append((ln, np.full((n, 2, 2, 2), np.nan) if sp is None else sp,
                             np.zeros((n, 2, 2)) if ct is None else ct))
        if not done:
            return CellPattern(index, cell, angle, [], None)
        parts = []
        for c, rev in order_chains([(ln[0], ln[-1], len(ln)) for ln, _, _ in done], first=0, last=len(done) - 1):
            ln, sp, ct = reversed_chain(*done[c]) if rev else done[c]
            ct = ct.copy()
            ct[0, :, 0] = 0.0  # the joins between chains are no turns to cut a corner along
            ct[-1, :, 1] = 0.0
            parts.append((ln, sp, ct))
        # a join links the same ends of two lines (which, depends on the variant): both must be clear
        a = np.stack([p[0][-1] for p in parts[:-1]])
        b = np.stack([p[0][0] for p in parts[1:]])
        joins = shapely.linestrings(np.concatenate([np.stack([a[:, 0], b[:, 0]], axis=1),
                                                    np.stack([a[:, 1], b[:, 1]], axis=1)]))
        blocked = ~shapely.covers(self._inner(area, inset / 10.0, rounded), joins)
        if blocked.any() and not accept:
            ends = shapely.get_coordinates(joins).reshape(-1, 2, 2)
            cost = np.where(blocked, np.hypot(*(ends[:, 1] - ends[:, 0]).T), 0.0)
            size = np.hypot(*(lines[:, 1] - lines[:, 0]).T)
            longest = np.zeros(int(ids[kept].max()) + 1)
            np.maximum.at(longest, ids[kept], size)
            extra = float(size.sum() - longest.sum())  # what the pieces sweep beyond each line's longest
            if cost.reshape(2, -1).mean(axis=0).sum() > extra:
                return math.inf  # the straight ways alone cost more than the pieces could save
            region = self._inner(area, inset * (1 - self.wall_tolerance), True)
            # the nearest window only: a join that needs a longer search costs more than it saves
            ways = [free_path(region, e[0], e[1], width, tries=1) for e in ends[blocked]]
            if any(w is None for w in ways):
                return math.inf
            cost[blocked] = [float(np.hypot(*np.diff(w, axis=0).T).sum()) for w in ways]
            return float(cost.reshape(2, -1).mean(axis=0).sum())
        all_lines = np.concatenate([p[0] for p in parts])
        spurs = np.concatenate([p[1] for p in parts])
        cuts = np.concatenate([p[2] for p in parts])
        return CellPattern(index, cell, angle, [ln.copy() for ln in all_lines],
                           spurs if np.isfinite(spurs).any() else None, cuts if (cuts > 0).any() else None)

    def _finish(self, cell: Polygon, lines: np.ndarray, trimmed: np.ndarray, ghosts, angle: float, area: Polygon,
                inset: float, rounded: bool, spacing: float, width: float, slack: float, dropped: float
                ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Spurs, safe turns and corner cuts of one chain of lines (in sweep order) clipped to the
        area: (lines, spurs or None, cuts or None)."""
        spurs = None
        inner = self._inner(area, inset * (1 - self.wall_tolerance), rounded)
        if self.spurs and trimmed.any():
            spurs = self._spurs(lines, trimmed, spacing, width, inner, max(0.0, slack - dropped))
        if self.spurs and ghosts is not None and trimmed.any():
            spurs = self._ghost_spurs(lines, trimmed, spurs, ghosts, angle, inner, inset, spacing, width, area,
                                      self.ghost_spur_slack * max(0.0, slack - dropped))
        if self.spurs and len(lines):
            spurs = self._corner_spurs(cell, lines, spurs, area, inset, width, inner,
                                       0.0 if ghosts is None else self.grid_corner_turn_deg)
        if len(lines) >= 2:
            # a non-convex cell's notch, or, in a convex one, a wall that lines run on past a
            # shared edge end on both sides of (a map's thin obstacle spike), can stand across a turn
            region = self._inner(area, inset / 10.0, rounded)
            lines, spurs = self._safe_turns(lines, spurs, region, width, reach_back=ghosts is not None)
        if self.corner_cuts and spurs is not None and len(lines) >= 2:
            cuts = corner_cut_depths(lines, spurs, width, inner)
            if (cuts > 0).any():
                return lines, spurs, cuts
        return lines, spurs, None

    #: gap spurs: pieces under this many swaths squared are left; a spur is at most this many
    #: swaths long and runs this share of a half swath off the walls (its swath grazes them)
    gap_spur_min_piece = 0.02
    gap_spur_reach = 4.0
    gap_spur_graze = 0.1

    def touch_up(self, segments: list[Segment], area: Polygon, width: float, clearance: float = 0.0,
                 region: Polygon | None = None) -> list[Segment]:
        """Joins between a cell's chains of line pieces that cross an obstacle driven round it
        (:func:`~covplan_plugins.pattern.pieces.reroute_blocked`), then gap spurs
        (``gap_spurs_to``) into ``region`` (default the area): see
        :mod:`covplan_plugins.pattern.gap_spurs`."""
        if not segments:
            return segments
        inset = max(width / 2.0, clearance)
        # what :meth:`_safe_turns` keeps a cell's turns in: a join between chains leaving it goes round
        check = self._inner(area, inset / 10.0, True)
        ways = [self._inner(area, inset * (1 - self.wall_tolerance), True)]
        if clearance > 0:
            ways.append(self._inner(area, clearance, True))
        segments = reroute_blocked(segments, check, ways, width)
        target = self.params.gap_spurs_to
        if target is None:
            return segments
        if target == "auto":
            target = coverage_target(area if region is None else region, width, clearance)[1]
        inner = self._inner(area, inset, True)
        loose = self._inner(area, max(clearance, inset * (1.0 - self.gap_spur_graze)), True)
        spurs = choose_gap_spurs(segments, area if region is None else region, inner, loose, width, target,
                                 self.gap_spur_min_piece * width**2, self.gap_spur_reach * width)
        return insert_spurs(segments, spurs)

    @staticmethod
    def _safe_turns(lines: np.ndarray, spurs: np.ndarray | None, region, width: float, reach_back: bool = False
                    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Line ends pulled back, a quarter swath at a time (for three swaths, then by 15 % of
        what is left), where the
        straight turn joining them to a neighbouring line's same end would leave ``region`` (the
        area shrunk by a tenth of the inset): in a non-convex cell a wall between two lines' ends
        (a notch, a step, a hole's corner) can stand across it. Either variant may join an end to
        either neighbour, so both gaps at each end are checked. A line pulled back to nothing is
        dropped; the spurs of a moved end are dropped, or with ``reach_back`` (the shared grid, where
        no neighbour's lines sweep what the pulled line leaves) replaced by one back along the line to
        where it ended (either side: whichever the variant leaves free)."""
        lines = lines.copy()
        start = lines.copy()
        spurs = None if spurs is None else spurs.copy()
        for rnd in range(60):
            n = len(lines)
            if n < 2:
                break
            gaps = np.array([(i, e) for i in range(n - 1) for e in (0, 1)], dtype=int)
            segs = shapely.linestrings(np.stack([lines[gaps[:, 0], gaps[:, 1]],
                                                 lines[gaps[:, 0] + 1, gaps[:, 1]]], axis=1))
            bad = gaps[~shapely.covers(region, segs)]
            if not len(bad):
                break
            d = lines[:, 1] - lines[:, 0]
            length = np.hypot(d[:, 0], d[:, 1])
            u = d / np.maximum(length, 1e-12)[:, None]
            pull = np.zeros((n, 2))
            for i, e in bad:
                for j in (i, i + 1):
                    pull[j, e] = width / 4.0 if rnd < 12 else max(width / 4.0, 0.15 * length[j])
            gone = pull.sum(axis=1) >= length - 1e-9
            lines[:, 0] += pull[:, 0, None] * u
            lines[:, 1] -= pull[:, 1, None] * u
            if spurs is not None:
                spurs[pull > 0] = np.nan
                spurs = spurs[~gone]
            lines, start = lines[~gone], start[~gone]
        moved = np.hypot(*(lines - start).transpose(2, 0, 1)) > 1e-9
        if reach_back and moved.any():
            spurs = np.full((len(lines), 2, 2, 2), np.nan) if spurs is None else spurs
            spurs[moved] = start[moved][:, None, :]
        return lines, spurs

    def _wall_band(self, area: Polygon, width: float):
        """The part of ``area`` within 0.75 swath of its boundary (prepared, cached)."""

        def build():
            band = area.intersection(area.boundary.buffer(0.75 * width))
            shapely.prepare(band)
            return band

        return self._per_area(area, ("band", width), build)

    def _run_on_along_walls(self, raw: np.ndarray, area: Polygon, width: float) -> np.ndarray:
        """The first and last lines extended along the wall they follow, through shared cell
        edges, up to ``corner_run_on`` swaths, as long as they stay within 0.75 swath of a wall.

        A cell cut off a room corner by a diagonal (ear clipping makes them) leaves the corner to
        a neighbour whose sweeps meet it at an acute angle and cannot reach it; the line along the
        wall can. The walls trim it back to half a swath afterwards."""
        band = self._wall_band(area, width)
        out = raw.copy()
        reach = self.corner_run_on * width
        local = None
        for i in sorted({0, len(raw) - 1}):
            a, b = raw[i]
            d = (b - a) / max(float(np.hypot(*(b - a))), 1e-12)
            if not shapely.covers(band, shapely.points(a + (b - a) / 2.0)):
                continue  # not a line along a wall
            if local is None:
                local = near_lines(band, raw, reach)
            for end, sign in ((0, -1.0), (1, 1.0)):
                base = raw[i, end]
                tip = base + sign * reach * d
                piece = shapely.intersection(LineString([base, tip]), local)
                pieces = [g for g in getattr(piece, "geoms", [piece]) if isinstance(g, LineString) and not g.is_empty]
                starting = [g for g in pieces if g.distance(shapely.points(base)) <= 1e-9 * max(1.0, reach)]
                if not starting:
                    continue
                far = max((np.asarray(g.coords)[[0, -1]] for g in starting),
                          key=lambda c: float(np.max((c - base) @ (sign * d))))
                k = int(np.argmax((far - base) @ (sign * d)))
                if float((far[k] - base) @ (sign * d)) > 1e-9:
                    out[i, end] = far[k]
        return out

    @staticmethod
    def _clip_to(lines: np.ndarray, region, return_index: bool = False, bridge=None, pieces: float | None = None):
        """Each line clipped to ``region``: the longest piece kept and, with ``pieces`` (a length),
        every other piece at least that long (in order along the line, each a line of its own: a
        shorter one sweeps less than the way to it and back costs, and is left to the fills);
        lines missing the region are dropped.
        Where ``bridge`` covers the segment from a line's first piece to its last, that whole
        segment is kept instead. With ``return_index`` also each kept line's input index."""
        if not len(lines):
            return (lines, np.zeros(0, dtype=int)) if return_index else lines
        clipped = shapely.intersection(shapely.linestrings(lines), region)
        out: list[np.ndarray] = []
        index: list[int] = []
        for i, g in enumerate(clipped):
            parts = [p for p in getattr(g, "geoms", [g]) if isinstance(p, LineString) and not p.is_empty]
            parts = [p for p in parts if p.length > 0]
            if not parts:
                continue
            d = lines[i, 1] - lines[i, 0]
            ends = [oriented(np.asarray(p.coords)[[0, -1]], d) for p in parts]
            if len(parts) > 1 and bridge is not None:
                flat = np.vstack(ends)
                t = (flat - lines[i, 0]) @ d
                span = flat[[np.argmin(t), np.argmax(t)]]
                if shapely.covers(bridge, shapely.linestrings(span)):
                    ends = [span]
            if len(ends) > 1:
                size = [float(np.hypot(*(c[1] - c[0]))) for c in ends]
                top = int(np.argmax(size))
                ends = [c for k, c in enumerate(ends) if k == top or (pieces is not None and size[k] >= pieces)]
                ends.sort(key=lambda c: float((c[0] - lines[i, 0]) @ d))
            out.extend(ends)
            index.extend([i] * len(ends))
        arr = np.array(out, dtype=float).reshape(-1, 2, 2)
        return (arr, np.array(index, dtype=int)) if return_index else arr

    def _corners(self, area: Polygon, inset: float, width: float, min_turn_deg: float = 0.0) -> np.ndarray:
        """(corner, deepest reachable point) pairs (m, 2, 2) of the area's convex corners: the
        point half a swath (``inset``) from both walls, on the bisector; cached per area."""
        return self._per_area(area, ("corners", inset, width, min_turn_deg),
                              lambda: convex_corners(area, inset, width, min_turn_deg))

    def _corner_spurs(self, cell: Polygon, lines: np.ndarray, spurs: np.ndarray | None, area: Polygon,
                      inset: float, width: float, inner, min_turn_deg: float = 0.0) -> np.ndarray | None:
        """Spurs from the outermost lines' ends into the area's corners near the cell that no
        line or spur comes near: where two walls meet, only a path into the corner sweeps it.

        The corner's deepest reachable point (half a swath from both walls) counts as reached
        when the pattern passes within a quarter swath of it; otherwise the nearest free spur
        slot on the outer side of the first or last line whose straight way there is clear gets
        it. Neighbouring cells may both reach for a corner they share: that overlap is small.
        The distances and clear ways are tested for all corners at once (only which slots are
        still free depends on the corners before)."""
        corners = self._corners(area, inset, width, min_turn_deg)
        if not len(corners):
            return spurs
        # a corner more than a swath outside the cell's bounding box is more than a swath from it
        x0, y0, x1, y1 = cell.bounds
        m = 1.01 * width
        cx, cy = corners[:, 0, 0], corners[:, 0, 1]
        cand = np.flatnonzero((cx >= x0 - m) & (cx <= x1 + m) & (cy >= y0 - m) & (cy <= y1 + m))
        near = cand[shapely.distance(cell, shapely.points(corners[cand, 0])) <= width]
        if not len(near):
            return spurs
        n = len(lines)
        spurs = np.full((n, 2, 2, 2), np.nan) if spurs is None else spurs.copy()
        segs = [ln for ln in lines] + [np.stack([lines[i, e], spurs[i, e, sd]])
                                        for i, e, sd in np.argwhere(np.isfinite(spurs[..., 0]))]
        path = shapely.multilinestrings([np.asarray(sg) for sg in segs])
        qs = corners[near, 1]
        qs = qs[shapely.distance(path, shapely.points(qs)) > width / 4.0]
        if not len(qs):
            return spurs
        slots = np.array([(0, 0, 0), (0, 1, 0), (n - 1, 0, 1), (n - 1, 1, 1)])  # (line, end, side)
        ends = lines[slots[:, 0], slots[:, 1]]
        d = ends[None, :, :] - qs[:, None, :]
        dist = np.hypot(d[..., 0], d[..., 1])  # (corners, slots)
        reach = dist <= 3.0 * width
        clear = np.zeros_like(reach)
        k, j = np.nonzero(reach)
        if len(k):
            clear[k, j] = shapely.covers(inner, shapely.linestrings(np.stack([ends[j], qs[k]], axis=1)))
        free = np.isnan(spurs[slots[:, 0], slots[:, 1], slots[:, 2]]).any(axis=1)
        for k in np.flatnonzero(clear.any(axis=1)):  # the nearest free slot within reach, if clear
            for j in np.argsort(dist[k], kind="stable"):
                if not reach[k, j]:
                    break
                if free[j] and clear[k, j]:
                    spurs[tuple(slots[j])] = qs[k]
                    free[j] = False
                    break
        return spurs

    def _spurs(self, lines: np.ndarray, trimmed: np.ndarray, spacing: float, width: float, inner,
               slack: float) -> np.ndarray:
        """Spur tips at the trimmed (wall-side) ends of the lines.

        The spur at end ``e`` of line ``i`` runs toward the same end of the neighbouring line, up to
        ``spur_fraction`` of the way: along the wall, whatever angle the lines meet it at, so the two
        spurs of neighbouring lines sweep the strip the boustrophedon turn leaves out. With a
        ``slack`` (a share of the area between the lines), the spurs are as short as
        :func:`pooled_spur_fractions` finds leaves at most that share of the cell unswept: the last
        tenths of a spur sweep hundredths of a swath squared. Spurs leaving the inner area are
        shortened by halves, then dropped.
        """
        n = len(lines)
        spurs = np.full((n, 2, 2, 2), np.nan)
        f = self.spur_fraction
        if f <= 0 or n < 2:
            return spurs
        where = np.array([(i, e, side, j) for i, e in np.argwhere(trimmed)
                          for side, j in ((0, i - 1), (1, i + 1)) if 0 <= j < n], dtype=int).reshape(-1, 4)
        if not len(where):
            return spurs
        base = lines[where[:, 0], where[:, 1]]
        toward = lines[where[:, 3], where[:, 1]]
        fracs = np.full(len(where), f)
        if slack > 0:
            d = toward - base
            u = lines[where[:, 0], 1] - lines[where[:, 0], 0]
            lengths = np.hypot(u[:, 0], u[:, 1])
            u /= np.maximum(lengths, 1e-12)[:, None]
            along = np.abs(d[:, 0] * u[:, 0] + d[:, 1] * u[:, 1])
            across = np.abs(d[:, 0] * u[:, 1] - d[:, 1] * u[:, 0])
            ln = np.hypot(*(lines[:, 1] - lines[:, 0]).T)
            between = (ln[where[:, 0]] + ln[where[:, 3]]) / 2.0 * across  # area between the two lines
            # a gap has a spur from both of its lines and a variant uses half the candidates: a
            # candidate's share of what the cell leaves is a quarter of its gap's loss, and the area
            # between two lines is counted by four candidates
            fracs = np.minimum(f, pooled_spur_fractions(np.degrees(np.arctan2(along, across)),
                                                        np.hypot(d[:, 0], d[:, 1]),
                                                        across * width / 4.0,
                                                        slack * between.sum() / 4.0))
        todo = fracs > 0
        for scale in (1.0, 0.5, 0.25):
            if not todo.any():
                break
            tips = base + (scale * fracs)[:, None] * (toward - base)
            segs = shapely.linestrings(np.stack([base[todo], tips[todo]], axis=1))
            idx = np.flatnonzero(todo)[shapely.covers(inner, segs)]
            i, e, side = where[idx, 0], where[idx, 1], where[idx, 2]
            spurs[i, e, side] = tips[idx]
            todo[idx] = False
        return spurs
