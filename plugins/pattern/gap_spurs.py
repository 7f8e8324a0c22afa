"""Gap spurs: out-and-back detours from a finished route into what its swath left unswept.

The largest unswept pieces get one, cheapest per square metre first, until the route's coverage
reaches a target. A cell's pattern only knows its own cell: the wedges a wall nearly along the sweeps leaves
beside a line that passes it, or the strips between two cells' lines at a hole's side, belong to
no pattern's turn. Measured on the whole route's swath, each such piece gets the straight spur
(from the route's nearest point, or one near the piece, to a point of the piece kept half a swath
off the walls) that sweeps the most of it per metre driven. A spur never pays for itself in
efficiency (it sweeps at most half a swath per metre of route, the sweeps a whole one), so this
is for a coverage that a mission requires, not a default.

Pure functions: the route goes in as segments and comes out as segments, spurs inserted where
they leave it.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from covplan.geometry import point_segment_distance, project_onto_segments
from covplan.metrics import swath
from covplan.types import Segment


@dataclass(frozen=True)
class Spur:
    """A detour leaving the route on edge ``edge`` (global edge index) at parameter ``t``."""

    edge: int
    t: float
    base: np.ndarray
    tip: np.ndarray
    gain: float  # m^2 of unswept area it sweeps (when it was chosen)


def route_edges(segments: list[Segment]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The route's edges: (a, b) points (m, 2) each, and each edge's (segment, local index)."""
    a, b, owner = [], [], []
    for k, seg in enumerate(segments):
        p = np.asarray(seg.points, dtype=float)
        if len(p) < 2:
            continue
        a.append(p[:-1])
        b.append(p[1:])
        owner.append(np.column_stack([np.full(len(p) - 1, k), np.arange(len(p) - 1)]))
    if not a:
        return np.empty((0, 2)), np.empty((0, 2)), np.empty((0, 2), dtype=int)
    return np.vstack(a), np.vstack(b), np.vstack(owner)


def nearest_on_edges(q: np.ndarray, a: np.ndarray, b: np.ndarray, tree) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points ``q`` (n, 2): the nearest edge's index, the parameter along it, the point."""
    idx = tree.query_nearest(shapely.points(q), return_distance=False, all_matches=False)[1]
    t, p = project_onto_segments(q, a[idx], b[idx])
    return idx, t, p


def spur_swath(lines, width: float, quad_segs: int = 8):
    """What a spur driven out and back sweeps: its segment buffered by half the width with round
    ends (the route's swath has round joins: a reversal at the tip sweeps a half disc beyond it,
    the join at the base another, mostly swept already)."""
    return shapely.buffer(lines, 0.5 * width, quad_segs=quad_segs)


def _distinct(p: np.ndarray, tol: float) -> np.ndarray:
    """The indices of ``p``'s points, one per ``tol``-sized grid cell."""
    _, first = np.unique(np.round(p / tol).astype(np.int64), axis=0, return_index=True)
    return np.sort(first)


class Unswept:
    """The route's unswept area as its pieces, with an index: a spur's gain and its sweeping touch
    only the pieces near it (the whole multipolygon's overlay is hundreds of times slower)."""

    def __init__(self, missed) -> None:
        self.parts = np.array(list(shapely.get_parts(missed)), dtype=object)
        self.tree = shapely.STRtree(self.parts)  # pieces only shrink: their boxes stay valid

    @property
    def area(self) -> float:
        return float(shapely.area(self.parts).sum()) if len(self.parts) else 0.0

    def gains(self, swaths: np.ndarray) -> np.ndarray:
        """The unswept area each of ``swaths`` would sweep."""
        ci, pi = self.tree.query(swaths)
        out = np.zeros(len(swaths))
        if len(ci):
            np.add.at(out, ci, shapely.area(shapely.intersection(self.parts[pi], swaths[ci])))
        return out

    def sweep(self, sw) -> float:
        """Take ``sw`` out of the unswept pieces; the area it swept."""
        pi = self.tree.query(sw)
        if not len(pi):
            return 0.0
        before = float(shapely.area(self.parts[pi]).sum())
        self.parts[pi] = shapely.difference(self.parts[pi], sw)
        return before - float(shapely.area(self.parts[pi]).sum())


#: candidates kept after the sampled score (then those inside the area: the exact score's)
ROUGH_KEEP = 32
EXACT_KEEP = 8
#: points sampled in a piece for the first score
SAMPLES = 150


def sampled_gains(piece: Polygon, a: np.ndarray, b: np.ndarray, width: float) -> np.ndarray:
    """What each spur a[k]-b[k] sweeps of ``piece``, estimated from a grid of about
    :data:`SAMPLES` points in it: those within half a swath of the segment, times a point's share."""
    x0, y0, x1, y1 = piece.bounds
    step = max(np.sqrt(piece.area / SAMPLES), 0.02 * width)
    gx, gy = np.meshgrid(np.arange(x0 + step / 2, x1, step), np.arange(y0 + step / 2, y1, step))
    q = np.column_stack([gx.ravel(), gy.ravel()])
    q = q[shapely.contains_xy(piece, q[:, 0], q[:, 1])]
    if not len(q):
        q = np.array([[piece.representative_point().x, piece.representative_point().y]])
    near = point_segment_distance(q[None, :, :], a[:, None, :], b[:, None, :]) <= 0.5 * width
    return near.sum(axis=1) * (piece.area / len(q))


def _largest_polygon(geom) -> Polygon | None:
    polys = [g for g in shapely.get_parts(geom) if g.geom_type == "Polygon" and not g.is_empty]
    return max(polys, key=lambda g: g.area) if polys else None


def best_spur(piece: Polygon, inner, loose, a, b, tree, width: float, max_reach: float, unswept: Unswept
              ) -> Spur | None:
    """The best spur into ``piece``: tips at its (simplified) vertices and its representative
    point, moved into ``inner`` where they lie outside it; bases at the route's nearest points to
    those; each base-tip pair kept if it stays inside ``loose`` and is at most ``max_reach`` long;
    scored by the unswept area its swath sweeps per metre."""
    simple = piece.simplify(0.05 * width)
    if simple.is_empty or simple.geom_type != "Polygon":
        simple = piece
    pts = np.asarray(simple.exterior.coords)[:-1]
    rep = piece.representative_point()
    pts = np.vstack([pts, [rep.x, rep.y]])
    if len(pts) > 24:  # a long ragged piece: an even subset of its vertices
        pts = pts[np.linspace(0, len(pts) - 1, 24).round().astype(int)]
    tips = pts.copy()
    out = ~shapely.covers(inner, shapely.points(tips))
    if out.any() and inner.is_empty:
        return None
    if out.any():
        lines = shapely.shortest_line(inner, shapely.points(tips[out]))
        tips[out] = shapely.get_coordinates(shapely.get_point(lines, 0))
    tips = tips[_distinct(tips, 0.1 * width)]
    idx, t, bases = nearest_on_edges(pts, a, b, tree)
    keep = _distinct(bases, 0.1 * width)
    idx, t, bases = idx[keep], t[keep], bases[keep]
    n_b, n_t = len(bases), len(tips)
    bi, ti = np.repeat(np.arange(n_b), n_t), np.tile(np.arange(n_t), n_b)
    seg_a, seg_b = bases[bi], tips[ti]
    length = np.hypot(*(seg_b - seg_a).T)
    ok = (length > 0.05 * width) & (length <= max_reach)
    if not ok.any():
        return None
    bi, ti, seg_a, seg_b, length = bi[ok], ti[ok], seg_a[ok], seg_b[ok], length[ok]
    # a first score from points sampled in the piece, then the exact one for the best few
    rough = sampled_gains(piece, seg_a, seg_b, width) / length
    order = np.argsort(-rough, kind="stable")[:ROUGH_KEEP]
    bi, ti, seg_a, seg_b, length = bi[order], ti[order], seg_a[order], seg_b[order], length[order]
    lines = shapely.linestrings(np.stack([seg_a, seg_b], axis=1))
    inside = shapely.covers(loose, lines)
    if not inside.any():
        return None
    bi, ti, lines, length = bi[inside][:EXACT_KEEP], ti[inside][:EXACT_KEEP], lines[inside][:EXACT_KEEP], length[inside][:EXACT_KEEP]
    gain = unswept.gains(spur_swath(lines, width, 4))  # 4 segments per quarter: a score
    k = int(np.argmax(gain / length))
    if not gain[k] > 0:
        return None
    return Spur(int(idx[bi[k]]), float(t[bi[k]]), bases[bi[k]].copy(), tips[ti[k]].copy(), float(gain[k]))


def robust_difference(a, b):
    """``a`` less ``b``, where GEOS's overlay fails on a swath of many overlapping pieces (a
    TopologyException) again on ``b`` made valid, then snapped to a nanometre grid."""
    try:
        return a.difference(b)
    except shapely.errors.GEOSException:
        pass
    try:
        return a.difference(shapely.make_valid(b))
    except shapely.errors.GEOSException:
        return shapely.difference(a, b, grid_size=1e-9 * max(1.0, *map(abs, a.bounds)))


def choose_gap_spurs(segments: list[Segment], region: Polygon, inner, loose, width: float, target: float,
                     min_piece: float, max_reach: float) -> list[Spur]:
    """Spurs, best unswept area per metre first, until the route's coverage of ``region`` (what
    it is to cover) reaches ``target`` (or no piece of at least ``min_piece`` m^2 has a spur).
    ``inner``: where tips may lie (the area shrunk by half a swath); ``loose``: where a spur may
    run. The pieces are scored largest first, as many as hold thrice the area still needed."""
    a, b, _ = route_edges(segments)
    if not len(a):
        return []
    # arcs of 4 segments a quarter: the estimate is quicker and never over the metric's swath
    unswept = Unswept(robust_difference(region, swath(np.vstack([a, b[-1:]]), width, quad_segs=4)))
    need = target * region.area - (region.area - unswept.area)
    if need <= 0:
        return []
    tree = shapely.STRtree(shapely.linestrings(np.stack([a, b], axis=1)))
    sizes = shapely.area(unswept.parts)
    order = [int(i) for i in np.argsort(-sizes) if sizes[i] >= min_piece]
    heap: list[tuple[float, int, int, Spur]] = []  # (-gain per metre, serial, piece, spur)
    serial = 0

    def score(i: int) -> None:
        nonlocal serial
        piece = _largest_polygon(unswept.parts[i])
        if piece is None or piece.area < min_piece:
            return
        s = best_spur(piece, inner, loose, a, b, tree, width, max_reach, unswept)
        if s is not None:
            heapq.heappush(heap, (-s.gain / np.hypot(*(s.tip - s.base)), serial, i, s))
            serial += 1

    chosen: list[Spur] = []
    got, looked, nxt = 0.0, 0.0, 0
    rounds = 0
    while got < need and rounds < 8 * len(order) + 64:  # bounded: each round scores or sweeps once
        rounds += 1
        while nxt < len(order) and (looked < 3.0 * (need - got) or not heap):
            score(order[nxt])
            looked += sizes[order[nxt]]
            nxt += 1
        if not heap:
            break
        _, _, i, s = heapq.heappop(heap)
        sw = spur_swath(shapely.linestrings([s.base, s.tip]), width)
        length = float(np.hypot(*(s.tip - s.base)))
        if heap and unswept.gains(np.array([sw]))[0] / length < -heap[0][0] * 0.999:
            score(i)  # a spur chosen since swept part of its piece: score the piece again
            continue
        swept = unswept.sweep(sw)
        if swept <= 0.01 * min_piece:  # the piece's estimate promised what its swath cannot take
            continue
        chosen.append(s)
        got += swept
        score(i)  # what the spur left of its piece
    return chosen


def insert_spurs(segments: list[Segment], spurs: list[Spur], kind: str = "turn") -> list[Segment]:
    """The route with each spur driven out and back where it leaves the route (a ``kind``
    segment base -> tip -> base), the route's segment split there."""
    if not spurs:
        return list(segments)
    _, _, owner = route_edges(segments)
    by_seg: dict[int, list[tuple[int, float, Spur]]] = {}
    for s in spurs:
        k, j = (int(v) for v in owner[s.edge])
        by_seg.setdefault(k, []).append((j, s.t, s))
    out: list[Segment] = []
    for k, seg in enumerate(segments):
        if k not in by_seg:
            out.append(seg)
            continue
        p = np.asarray(seg.points, dtype=float)
        first, start = len(out), 0
        head = [p[0]]
        for j, _t, s in sorted(by_seg[k], key=lambda x: (x[0], x[1])):
            head.extend(p[start + 1: j + 1])
            start = j
            head.append(s.base)
            out.append(Segment(seg.kind, np.array(head), seg.cell))
            out.append(Segment(kind, np.array([s.base, s.tip, s.base]), seg.cell))
            head = [s.base]
        head.extend(p[start + 1:])
        out.append(Segment(seg.kind, np.array(head), seg.cell))
        out[first:] = [x for x in (_dedup(x) for x in out[first:]) if len(x.points) >= 2]
    return out


def _dedup(seg: Segment) -> Segment:
    """The segment without repeated consecutive points (a spur leaving at a route vertex)."""
    p = seg.points
    keep = np.r_[True, np.any(np.abs(np.diff(p, axis=0)) > 0, axis=1)]
    return seg if keep.all() else Segment(seg.kind, p[keep], seg.cell)
