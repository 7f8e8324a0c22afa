"""Rooms first: split the area at its doors, then cut each room into few cells of its regularised
outline, returned room by room in visiting order."""

from __future__ import annotations

import itertools
import math

import numpy as np
import shapely
import shapely.ops
from pydantic import Field
from shapely.geometry import Polygon

from covplan.interfaces import Decomposer, Options, PlanContext
from covplan_plugins.decomposition._rooms_segmentation import (
    dominant_direction,
    geodesic_distances,
    order_rooms,
    polygon_parts,
    regularise,
    segment_rooms,
)
from covplan_plugins.decomposition.bcd import BCD, BCDParams


class RoomsParams(Options):
    door_width: float = Field(
        1.0,
        gt=0,
        description="passages narrower than this (metres) separate rooms: doors; wider openings join the "
        "spaces they connect into one room, up to max_door_width where both sides are rooms of their own",
    )
    max_door_width: float | None = Field(
        None, gt=0, description="the widest door (metres), found by iterated erosion; default 1.6 door widths"
    )
    regularise: float = Field(
        0.5,
        ge=0,
        le=2,
        description="cells are cut on the room's outline smoothed at this many swath widths (wall jags "
        "and door frames narrower than twice that make no cells); the cells still partition the exact "
        "area, so sweeps are clipped to the true walls",
    )
    min_room_area: float | None = Field(
        None, gt=0, description="rooms smaller than this (m^2) join a neighbour; default two doors squared"
    )
    resolution: float | None = Field(
        None, gt=0, description="raster cell of the segmentation (metres); default a tenth of the door width"
    )
    speck_cuts: bool = Field(
        True,
        description="cut a room across its sweeps through each obstacle narrower than a swath inside it, so "
        "that a sweep line crossing one is swept on both sides (the pattern keeps one piece of a line per "
        "cell); off: fewer cells, the far pieces of such lines left unswept",
    )


class Rooms(Decomposer):
    """Rooms and corridors first (:func:`._rooms_segmentation.segment_rooms`: distance-transform
    seeds grown back through free space, cut at the narrowest place between them). In each room,
    cuts on its regularised outline (:func:`._rooms_segmentation.regularise`: jags and door frames smoothed,
    each obstacle a swath wide or more kept): the room whole where that outline is nearly convex,
    else the convex or monotone BCD cells of it along or across its dominant wall direction,
    whichever the pattern's own cost prefers; cuts across the sweeps through the small obstacles
    (``speck_cuts``); then the exact room is cut along them, what the smoothing left out joining
    the cell beside it (a shallow jag) or standing alone (a door recess). The cells come in one
    visiting order: an open path from the start over distances through the free space, each change
    of room costing extra, so that a room is done before the next (exact for few cells, 2-opt and
    Or-opt for many). The ``room_order`` stitcher (or ``in_order``) keeps that order; a TSP
    stitcher may reorder the cells across rooms."""

    name = "rooms"
    description = "room segmentation at doors, few cells per room on a regularised outline, rooms in one order"
    Params = RoomsParams

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        p = self.params
        seg = segment_rooms(area, p.door_width, p.resolution, p.min_room_area, p.max_door_width)
        cells: list[Polygon] = []
        room: list[int] = []
        for r, poly in enumerate(seg.rooms):
            got = self.room_cells(poly, context)
            got = _sane(got, context.coverage_width)
            cells.extend(got)
            room.extend([r] * len(got))
        return [cells[i] for i in self.visit_order(area, cells, room, context)]

    def visit_order(self, area: Polygon, cells: list[Polygon], room: list[int], context: PlanContext) -> list[int]:
        """The cells' visiting order: an open path from the start over distances through the free
        space between the cells' inner points, each change of room costing ``room_change`` swath
        widths more (a room is left once it is done, unless coming back saves more than that)."""
        if len(cells) <= 1:
            return list(range(len(cells)))
        pts = np.array([[c.representative_point().x, c.representative_point().y] for c in cells])
        start = np.asarray(context.start, dtype=float).reshape(1, 2)
        res = max(context.coverage_width, math.sqrt(area.area / 1e5))
        d = geodesic_distances(area, np.vstack([start, pts]), res)
        rid = np.array([-1, *room])
        d = d + self.room_change * context.coverage_width * ((rid[:, None] != rid[None, :]) & (rid[:, None] >= 0))
        order = order_rooms(d, 0)
        return [k - 1 for k in order[1:]]

    #: what a change of room costs in the visiting order, in swath widths
    room_change = 10.0

    def room_cells(self, room: Polygon, context: PlanContext) -> list[Polygon]:
        """Cells partitioning ``room``: cut on its regularised outline (walls smoothed, each
        obstacle inside by a simplified cover of it), swept on the exact one. Small obstacles are
        cut through across the sweeps (``speck_cuts``); those no such cut serves (the pieces would
        be swept along the cut, past the obstacle) are then decomposed around like large ones."""
        width = context.coverage_width
        holes = [Polygon(h) for h in room.interiors]
        big = [h for h in holes if _extent(h) >= self.speck * width]
        small = [h for h in holes if _extent(h) < self.speck * width]
        got = self._cut(room, big, small if self.params.speck_cuts else [], context)
        if got is None:
            return [room]
        cuts, uncut = got
        if uncut:
            again = self._cut(room, big + uncut, [h for h in small if h not in uncut], context)
            if again is not None:
                cuts = again[0]
        return exact_cells(room, cuts, self.pocket_depth * width)

    def _cut(self, room: Polygon, obstacles: list[Polygon], specks: list[Polygon], context: PlanContext
             ) -> tuple[list[Polygon], list[Polygon]] | None:
        """(cuts of the regularised room around ``obstacles`` and through ``specks``, the specks
        no cut went through), or None where the room is best left whole."""
        width = context.coverage_width
        tol = self.params.regularise * width
        if tol <= 0:
            return None
        outer = regularise(Polygon(room.exterior), tol)
        fine = self.fine_jag * width
        covers = [shapely.simplify(h.buffer(fine, join_style="mitre", mitre_limit=2.0), fine) for h in obstacles]
        reg = outer.difference(shapely.union_all(covers)) if covers else outer
        parts = polygon_parts(reg)
        if not parts:
            return None
        reg = max(parts, key=lambda q: q.area)
        if reg.area < 0.5 * room.area:
            return None
        theta = dominant_direction(reg, min_edge=width)
        cuts = self.best_cuts(reg, theta, context)
        if not cuts:
            return None
        if specks:
            cuts = [q for c in cuts for q in speck_cuts(c, specks, theta, context)]
        uncut = [h for h in specks if any(c.contains(h) for c in cuts)]
        return cuts, uncut

    def best_cuts(self, reg: Polygon, theta: float, context: PlanContext) -> list[Polygon] | None:
        """The regularised room whole where it is nearly convex, else the convex cells of a BCD of
        it (or its monotone cells, merged) with the slices along or across the dominant wall
        direction: whichever candidate's
        plain patterns (the pattern's own cost) plus ``cell_change`` swath widths per cell are
        the shortest."""
        width = context.coverage_width
        pattern = context.pattern

        def cost(cells: list[Polygon]) -> float:
            return sum(pattern.cost(c, context.spacing, width) for c in cells) + self.cell_change * width * len(cells)

        candidates: list[list[Polygon]] = []
        if not reg.interiors and reg.area >= self.convexity * reg.convex_hull.area:
            candidates.append([reg])
        for a, kind in itertools.product((theta, theta + math.pi / 2.0), ("convex", "monotone_merged")):
            try:
                bcd = BCD(BCDParams(angle_deg=math.degrees(a), cells=kind))
                got = [c for c in bcd.decompose(reg, context) if c.area > 0]
            except Exception:  # noqa: BLE001 - a degenerate outline: try the other direction
                continue
            if got:
                candidates.append(got)
        return min(candidates, key=cost) if candidates else None

    #: a regularised room this convex (its area over its hull's) may be one cell; a cell more
    #: costs this many swath widths (the way from one cell to the next)
    convexity = 0.9
    cell_change = 4.0

    #: the outline counts as monotone up to jags this deep (swath widths); an obstacle's cover
    #: and a wall pocket joining a cell may stand this far (swath widths) off the exact walls
    monotone_jag = 0.5
    fine_jag = 0.05
    #: obstacles narrower than this (swath widths) make no cuts; wall pockets up to this deep
    #: (swath widths) join the cell beside them
    speck = 1.0
    pocket_depth = 0.25


def _sane(cells: list[Polygon], width: float) -> list[Polygon]:
    """The cells, each whose mitred outward offsets (as a pattern grows a cell to run its lines on
    past shared edges) GEOS returns invalid joined to the neighbour it shares the most boundary
    with: a spiky sliver can make the offset self-intersect, and the overlay after it fail."""

    def bad(c: Polygon) -> bool:
        return any(not c.buffer(f * width, join_style="mitre", mitre_limit=2.0).is_valid for f in (0.125, 0.25, 0.51))

    out = list(cells)
    for _ in range(len(out)):
        worse = [i for i, c in enumerate(out) if bad(c)]
        if not worse or len(out) < 2:
            break
        i = worse[0]
        c = out[i]
        shared = [c.boundary.intersection(o.buffer(1e-7)).length if j != i else -1.0 for j, o in enumerate(out)]
        j = int(np.argmax(shared))
        if shared[j] <= 0:
            break
        parts = polygon_parts(c.union(out[j]))
        if len(parts) != 1:
            break
        out[j] = parts[0]
        del out[i]
    return out


def _extent(poly: Polygon) -> float:
    """The width of the polygon's minimum rotated rectangle's shorter side."""
    from covplan.geometry import msa_direction

    return msa_direction(poly)[0]


def exact_cells(room: Polygon, cuts: list[Polygon], depth: float) -> list[Polygon]:
    """The cells ``cuts`` (a partition of a regularised room) make of the exact ``room``: each
    intersected with it; what that leaves of the room (pockets between the smoothed and the true
    walls) joins the cell it shares the most boundary with where it reaches at most ``depth``
    beyond it (a jag), else is a cell of its own (a door recess: joined, it would push the cell's
    outermost sweep off the wall). The result partitions ``room``."""
    pieces = [polygon_parts(room.intersection(c)) for c in cuts]
    main = [max(ps, key=lambda q: q.area) if ps else Polygon() for ps in pieces]
    covered = shapely.union_all([q for ps in pieces for q in ps])
    rest = [q for q in polygon_parts(room.difference(covered)) if q.area > 1e-12 * room.area]
    rest += [q for ps, m in zip(pieces, main, strict=True) for q in ps if q is not m]
    groups = [[m] for m in main if not m.is_empty]
    alone: list[Polygon] = []
    heads = [g[0] for g in groups]
    tree = shapely.STRtree(heads) if heads else None
    for q in rest:
        best, best_len = -1, 0.0
        for j in (tree.query(q.buffer(1e-9)) if tree is not None else []):
            shared = q.boundary.intersection(heads[j].buffer(1e-7)).length
            if shared > best_len:
                best, best_len = int(j), shared
        far = float(shapely.distance(shapely.points(np.asarray(q.exterior.coords)), heads[best]).max()) if best >= 0 else np.inf
        if best >= 0 and far <= depth:
            groups[best].append(q)
        else:
            alone.append(q)
    out: list[Polygon] = []
    for g in groups:
        out.extend(polygon_parts(shapely.union_all(g)) if len(g) > 1 else g)
    out.extend(alone)
    return [c for c in out if not c.is_empty and c.area > 0]


def speck_cuts(cell: Polygon, specks: list[Polygon], theta: float, context: PlanContext) -> list[Polygon]:
    """``cell`` cut by lines through the small obstacles inside it, each cut across the sweep
    direction the pattern will take (the cell's MSA direction, along or across ``theta``): a sweep
    line crossing an obstacle then ends at it in each of the two cells, where one cell would keep
    only one of its pieces. Obstacles whose spans across the cut overlap share one cut (the fewest
    cuts that stab every span)."""
    from covplan.geometry import msa_direction

    inside = [s for s in specks if cell.contains(s.centroid)]
    if not inside:
        return [cell]
    angle = msa_direction(cell)[1]
    # the cut direction: perpendicular to the sweeps
    u = np.array([math.cos(angle), math.sin(angle)])
    spans = []
    for s in inside:
        xy = np.asarray(s.exterior.coords)
        t = xy @ u
        spans.append((float(t.min()), float(t.max())))
    spans.sort(key=lambda p: p[1])
    stabs, last = [], -math.inf
    for lo, hi in spans:
        if lo > last:
            last = 0.5 * (lo + hi)
            stabs.append(last)
    minx, miny, maxx, maxy = cell.bounds
    big = 2.0 * math.hypot(maxx - minx, maxy - miny) + 1.0
    n = np.array([-u[1], u[0]])
    c0 = np.array([0.5 * (minx + maxx), 0.5 * (miny + maxy)])
    base = float(c0 @ u)
    pieces = [cell]
    min_width = context.coverage_width
    for t in stabs:
        p = c0 + (t - base) * u
        blade = shapely.geometry.LineString([p - big * n, p + big * n])
        nxt = []
        for q in pieces:
            parts = polygon_parts(shapely.ops.split(q, blade)) if q.intersects(blade) else [q]
            # a cut leaving a strip narrower than a swath is not worth its cell, and one leaving a
            # piece the pattern would sweep along the cut (its lines then pass the obstacle at
            # less than the inset and are clipped there again) does not help
            if len(parts) > 1 and (min(msa_direction(r)[0] for r in parts) < min_width
                                   or any(_turned(msa_direction(r)[1], angle) for r in parts)):
                nxt.append(q)
            else:
                nxt.extend(parts)
        pieces = nxt
    return pieces


def _turned(a: float, b: float, tol: float = math.radians(20.0)) -> bool:
    """Are two line directions more than ``tol`` apart (modulo a half turn)?"""
    d = (a - b) % math.pi
    return min(d, math.pi - d) > tol
