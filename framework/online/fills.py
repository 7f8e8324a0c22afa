"""Fill passes: once nothing is left in pieces worth a re-plan, single passes over the slivers the
swaths left (strips along walls and obstacles a pass kept off, gaps between lines that following
error opened). Pure geometry: which slivers, the centre line that sweeps each, their order."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from covplan.geometry import dedupe, nearest_inside


@dataclass(frozen=True)
class FillPass:
    """A pass (the robot centre's polyline, in the centre space) and the sliver it is for."""

    points: np.ndarray
    sliver: Polygon

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


def slivers(left, width: float, min_area: float) -> list[Polygon]:
    """The pieces of ``left`` (uncovered, reachable) of ``min_area`` or more, after an opening by
    a twentieth of a swath (the dust along swath edges goes), largest first."""
    d = width / 20.0
    opened = left.buffer(-d, quad_segs=2).buffer(d, quad_segs=2) if not left.is_empty else left
    parts = [g for g in shapely.get_parts(opened) if isinstance(g, Polygon) and g.area >= min_area]
    return sorted(parts, key=lambda g: -g.area)


def _axis(piece: Polygon) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(centre, unit long axis, half length, half width) of the piece's minimum rotated rectangle."""
    rect = np.asarray(shapely.minimum_rotated_rectangle(piece).exterior.coords)[:4]
    e1, e2 = rect[1] - rect[0], rect[2] - rect[1]
    l1, l2 = float(np.hypot(*e1)), float(np.hypot(*e2))
    centre = rect.mean(axis=0)
    if l1 >= l2:
        return centre, e1 / max(l1, 1e-12), l1 / 2, l2 / 2
    return centre, e2 / max(l2, 1e-12), l2 / 2, l1 / 2


def centre_line(piece: Polygon, step: float) -> np.ndarray:
    """Points along the piece's middle: every ``step`` along its long axis, the midpoint of the
    longest chord across it there (an L-shaped or bent strip is followed, not cut across)."""
    c, u, half, across = _axis(piece)
    v = np.array([-u[1], u[0]])
    n = max(2, int(np.ceil(2 * half / step)) + 1)
    out = []
    edge = min(1e-3, half / 4)  # the chords at the very ends are points
    for s in np.linspace(-half + edge, half - edge, n):
        a, b = c + s * u - (across + 1.0) * v, c + s * u + (across + 1.0) * v
        cut = LineString([a, b]).intersection(piece)
        chords = [g for g in shapely.get_parts(cut) if isinstance(g, LineString) and g.length > 0]
        if chords:
            best = max(chords, key=lambda g: g.length)
            out.append(np.asarray(best.interpolate(0.5, normalized=True).coords)[0])
    return np.array(out).reshape(-1, 2)


#: how far (m) a pass may stray out of the centre space: the chords of its arc round an
#: obstacle's corner, whose points lie on the arc, bulge into the obstacle's side of it
SLACK = 1e-3


def fill_pass(piece: Polygon, centres: Polygon, width: float, step: float = 0.1,
              least_share: float = 0.3) -> FillPass | None:
    """The pass that sweeps ``piece``: along the centre space's edge (:func:`edge_pass`) where
    the piece lies mostly outside ``centres``, else its centre line moved into them. None where
    its swath would sweep less than ``least_share`` of the piece."""
    from covplan.metrics import swath

    if piece.intersection(centres).area < 0.5 * piece.area:
        best = edge_pass(piece, centres, width)  # a strip the clearance keeps the centre out of
    else:
        best = _centre_pass(piece, centres, step)
    if best is None or swath(best, width).intersection(piece).area < least_share * piece.area:
        return None
    return FillPass(best, piece)


def _centre_pass(piece: Polygon, centres: Polygon, step: float) -> np.ndarray | None:
    """The piece's centre line moved into ``centres``: the longest run of it joined inside."""
    line = centre_line(piece, step)
    if len(line) < 2:
        return None
    pts = np.array([nearest_inside(centres, p, inset=0.0) for p in line])
    grown = centres.buffer(SLACK)
    shapely.prepare(grown)

    def inside(a: np.ndarray, b: np.ndarray) -> bool:
        return np.linalg.norm(b - a) <= 1e-9 or grown.covers(LineString([a, b]))

    def between(a: np.ndarray, b: np.ndarray, depth: int = 3) -> list[np.ndarray] | None:
        """Points after ``a`` up to ``b`` inside the centre space: where the straight move leaves
        it (round an obstacle's corner), through the nearest point of its middle."""
        if inside(a, b):
            return [b]
        if depth == 0:
            return None
        m = nearest_inside(centres, (a + b) / 2, inset=0.0)
        first, then = between(a, m, depth - 1), between(m, b, depth - 1)
        return None if first is None or then is None else first + then

    runs, run = [], [pts[0]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        step_pts = between(a, b)
        if step_pts is not None:
            run += step_pts
        else:
            runs.append(run)
            run = [b]
    runs.append(run)
    best = dedupe(np.array(max(runs, key=len)), 1e-6)
    return best if len(best) >= 2 else None


def edge_pass(piece: Polygon, centres: Polygon, width: float) -> np.ndarray | None:
    """A strip along a wall or an obstacle, where the robot's centre may not go: the stretch of
    the centre space's edge within (nearly) half a swath of it, the longest one. It follows the
    wall round corners and bends, as the strip does."""
    near = centres.boundary.intersection(piece.buffer(0.95 * width / 2, quad_segs=4))
    lines = [g for g in shapely.get_parts(shapely.line_merge(near)) if isinstance(g, LineString) and g.length > 0]
    if not lines:
        return None
    best = dedupe(np.asarray(max(lines, key=lambda g: g.length).coords), 1e-6)
    return best if len(best) >= 2 else None


def fill_passes(left, centres, width: float, min_area: float) -> list[FillPass]:
    """A pass for every sliver of ``left`` (:func:`slivers`) a swath centred in ``centres`` reaches."""
    if centres.is_empty:
        return []
    shapely.prepare(centres)
    reachable = centres.buffer(width / 2.0, quad_segs=4)
    out = []
    for piece in slivers(left, width, min_area):
        if not reachable.intersects(piece):
            continue
        fp = fill_pass(piece, centres, width)
        if fp is not None:
            out.append(fp)
    return out


def ordered(passes: list[FillPass], here: np.ndarray) -> list[FillPass]:
    """The passes in nearest-neighbour order from ``here``, each turned to start at its end nearer
    the robot's position before it."""
    left = list(passes)
    at = np.asarray(here, float)
    out = []
    while left:
        ds = [min(np.linalg.norm(p.points[0] - at), np.linalg.norm(p.points[-1] - at)) for p in left]
        p = left.pop(int(np.argmin(ds)))
        if np.linalg.norm(p.points[-1] - at) < np.linalg.norm(p.points[0] - at):
            p = FillPass(p.points[::-1].copy(), p.sliver)
        out.append(p)
        at = p.points[-1]
    return out
