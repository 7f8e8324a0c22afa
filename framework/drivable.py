"""Drivable routes: the parts of a route where the robot's footprint fits, joined inside the space
where it fits.

A route is drawn on the planner's (simplified) area; the robot drives in the exact free space, whose
walls can stand inside that outline and whose small obstacles the outline leaves out. The robot's
centre may go where a disc of its radius fits: the *footprint space*, the free space shrunk by the
radius. :func:`drivable_route` keeps every piece of the route inside that space, drops what lies
outside (a sweep past a table leg, a turn into a door frame, a room behind a passage narrower than
the robot), and bridges each gap by a link planned inside the space. The guard then has nothing to
refuse that the route asks for, and what was dropped is reported, not discovered at the wall.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

from covplan.errors import CovplanError
from covplan.geometry import dedupe, polyline_length
from covplan.types import Segment

#: a link planner: a polyline from ``a`` to ``b`` inside the footprint space, or None
Linker = Callable[[np.ndarray, np.ndarray], "np.ndarray | None"]


def footprint_space(free, radius: float, near: np.ndarray | None = None) -> Polygon | MultiPolygon:
    """Where the centre of a disc of ``radius`` fits in ``free``: ``free`` shrunk by the radius.
    With ``near``, only the piece holding that point (or the nearest piece to it): the robot
    cannot get into the others."""
    space = free.buffer(-radius, quad_segs=8) if radius > 0 else free
    if near is None or space.is_empty:
        return space
    pieces = [g for g in shapely.get_parts(space) if isinstance(g, Polygon) and not g.is_empty]
    if len(pieces) <= 1:
        return pieces[0] if pieces else Polygon()
    p = Point(np.asarray(near, float).reshape(2))
    d = shapely.distance(np.array(pieces, dtype=object), p)
    return pieces[int(np.argmin(d))]


def inside_runs(points: np.ndarray, space, tol: float = 1e-9) -> list[np.ndarray]:
    """The stretches of the polyline ``points`` that lie inside ``space``, in driving order, each
    an (n, 2) array. Clipped edge by edge, so a polyline that runs back over itself (an
    out-and-back spur) keeps its order; edges wholly inside are not intersected at all."""
    p = np.asarray(points, float).reshape(-1, 2)
    if len(p) == 0:
        return []
    if len(p) == 1:
        return [p.copy()] if space.covers(Point(p[0])) else []
    shapely.prepare(space)
    edges = shapely.linestrings(np.stack([p[:-1], p[1:]], axis=1))
    whole = shapely.covers(space, edges)
    runs: list[list[np.ndarray]] = []
    current: list[np.ndarray] | None = None
    for i in range(len(p) - 1):
        a, b = p[i], p[i + 1]
        pieces = [(0.0, 1.0)] if whole[i] else _edge_pieces(a, b, space, edges[i])
        for t0, t1 in pieces:
            q0, q1 = a + t0 * (b - a), a + t1 * (b - a)
            if current is not None and t0 <= tol and np.allclose(current[-1], q0, atol=1e-9):
                current.append(q1)
            else:
                current = [q0, q1]
                runs.append(current)
        if not pieces or pieces[-1][1] < 1.0 - tol:
            current = None
    return [dedupe(np.array(r), 1e-12) for r in runs]


def _edge_pieces(a: np.ndarray, b: np.ndarray, space, edge) -> list[tuple[float, float]]:
    """The parameter intervals [t0, t1] of the edge a->b inside ``space``, in order."""
    d = b - a
    n2 = float(d @ d)
    if n2 <= 0.0:
        return [(0.0, 1.0)] if space.covers(Point(a)) else []
    out = []
    for g in shapely.get_parts(shapely.intersection(edge, space)):
        if g.geom_type != "LineString" or g.length <= 0:
            continue
        c = np.asarray(g.coords)
        t = (c - a) @ d / n2
        out.append((float(max(0.0, t.min())), float(min(1.0, t.max()))))
    out.sort()
    merged: list[tuple[float, float]] = []
    for t0, t1 in out:
        if merged and t0 <= merged[-1][1] + 1e-12:
            merged[-1] = (merged[-1][0], max(merged[-1][1], t1))
        else:
            merged.append((t0, t1))
    return merged


@dataclass
class DrivableRoute:
    """The drivable part of a route and what it left out."""

    segments: list[Segment]
    #: metres of the route outside the footprint space, by segment kind
    cut_m: dict[str, float] = field(default_factory=dict)
    #: links planned to bridge the gaps, and gaps no link could bridge (joined straight)
    links: int = 0
    unlinked: int = 0
    #: metres of links added
    link_m: float = 0.0

    @property
    def total_cut_m(self) -> float:
        return float(sum(self.cut_m.values()))


def drivable_route(segments: list[Segment], space, link: Linker, origin: np.ndarray | None = None,
                   min_run: float = 0.02) -> DrivableRoute:
    """``segments`` kept where they lie inside ``space`` (the footprint space), each gap between
    two kept stretches bridged by ``link`` (a transit segment). Stretches shorter than
    ``min_run`` are dropped (a route that grazes the space's edge). ``origin``: where the robot
    is; the first stretch is linked from it when the route's own start lies outside the space.
    A gap that ``link`` cannot bridge is joined straight (and counted in ``unlinked``): the
    guard stops the robot there, as it would without this function."""
    out: list[Segment] = []
    result = DrivableRoute(out)
    last: np.ndarray | None = None
    if origin is not None:
        o = np.asarray(origin, float).reshape(2)
        last = o  # from outside the space, the link is the linker's business (a short stub in)
    for seg in segments:
        pts = np.asarray(seg.points, float).reshape(-1, 2)
        runs = [r for r in inside_runs(pts, space) if polyline_length(r) >= min_run or len(pts) == 1]
        kept = sum(polyline_length(r) for r in runs)
        cut = polyline_length(pts) - kept
        if cut > 1e-6:
            result.cut_m[seg.kind] = result.cut_m.get(seg.kind, 0.0) + cut
        if len(runs) == 1 and cut <= 1e-6:
            runs = [pts]  # wholly inside: the segment as it is
        for r in runs:
            if last is not None and not np.allclose(last, r[0], atol=1e-6):
                if _straight_inside(last, r[0], space):
                    r = np.vstack([last, r])  # a straight gap: the stretch starts where the last ended
                else:
                    bridge = link(last, r[0])
                    if bridge is None or len(bridge) < 2:
                        bridge = np.array([last, r[0]])
                        result.unlinked += 1
                    else:
                        result.links += 1
                        result.link_m += polyline_length(bridge)
                    out.append(Segment("transit", np.asarray(bridge, float), seg.cell))
            out.append(Segment(seg.kind, r, seg.cell))
            last = r[-1]
    return result


def _straight_inside(a: np.ndarray, b: np.ndarray, space) -> bool:
    """Whether the straight gap from ``a`` to ``b`` lies in ``space``, to rounding: a gap along
    the space's edge (two cut ends on one wall's offset) must not turn on the last bit of a
    coordinate (a map rotated into its own axes and back)."""
    line = shapely.linestrings([a, b])
    if space.covers(line):
        return True
    if float(np.hypot(*(np.asarray(b, float) - a))) > 0.05:
        return False  # a knife edge is a short gap between two cut ends; a longer one is linked
    tol = 1e-9 * max(1.0, float(np.abs(np.concatenate([a, b])).max()))
    outside = line.difference(space)  # every point of what lies outside within tol of the space
    probe = shapely.get_coordinates(shapely.segmentize(outside, max(1e-4, 1e3 * tol)))
    return bool(len(probe) == 0 or shapely.distance(space, shapely.points(probe)).max() <= tol)


def clearance_ladder(radius: float, margin: float, least: float) -> tuple[float, ...]:
    """The clearances a link is tried at, widest first: ``radius + margin``, half that margin
    (not below ``least``), then ``radius + least``; each once."""
    return tuple(dict.fromkeys((radius + margin, radius + max(margin / 2, least), radius + least)))


class SpaceLinker:
    """Links inside the footprint space of ``free`` with a transit planner, prepared once per
    clearance (then reused for every gap): the widest clearance that links first, from
    ``radius + margin`` down to ``radius + least``. An end outside that space (the robot standing
    nearer a wall than the clearance) joins it by a straight stub to its nearest point when that
    is shorter than the clearance."""

    def __init__(self, make_transit: Callable[[], object], free, radius: float, margin: float,
                 seed: int = 0, least: float = 0.01) -> None:
        self.make_transit, self.free, self.radius, self.seed = make_transit, free, radius, seed
        self.clearances = clearance_ladder(radius, margin, least)
        self._prepared: dict[tuple[float, int], object | None] = {}
        self._pieces: dict[float, list[Polygon]] = {}

    def _pieces_at(self, clearance: float) -> list[Polygon]:
        if clearance not in self._pieces:
            shrunk = self.free.buffer(-clearance, quad_segs=8)
            self._pieces[clearance] = [g for g in shapely.get_parts(shrunk)
                                       if isinstance(g, Polygon) and not g.is_empty]
        return self._pieces[clearance]

    def _transit(self, clearance: float, k: int, piece: Polygon):
        key = (clearance, k)
        if key not in self._prepared:
            t = self.make_transit()
            try:
                t.prepare(piece, self.seed)  # type: ignore[attr-defined]
            except CovplanError:  # a planner that cannot take this piece links nothing
                t = None
            self._prepared[key] = t
        return self._prepared[key]

    def __call__(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        from covplan.geometry import nearest_inside

        a, b = np.asarray(a, float).reshape(2), np.asarray(b, float).reshape(2)
        for clearance in self.clearances:
            pieces = self._pieces_at(clearance)
            if not pieces:
                continue
            pa, pb = Point(a), Point(b)
            da = shapely.distance(np.array(pieces, dtype=object), pa)
            k = int(np.argmin(da))
            piece = pieces[k]
            if da[k] > clearance or piece.distance(pb) > clearance:
                continue  # an end in a pocket of its own, or the ends in different pieces
            transit = self._transit(clearance, k, piece)
            if transit is None:
                continue
            a2, b2 = nearest_inside(piece, a, inset=1e-3), nearest_inside(piece, b, inset=1e-3)
            try:
                mid = transit.link(a2, b2)  # type: ignore[attr-defined]
            except CovplanError:  # no path at this clearance: try a smaller one
                continue
            return dedupe(np.vstack([a.reshape(1, 2), np.asarray(mid, float), b.reshape(1, 2)]), 1e-12)
        return None
