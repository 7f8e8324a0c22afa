"""Sweep lines of one cell: offsets across it, direction, and outer lines that follow a side.

Pure functions over rings in the sweep frame (lines horizontal) and shapely geometry.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from covplan.geometry import edge_directions, msa_direction, reversals, ring_coords, rotate_points


def line_spans(ring: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """For a convex ring in a frame where lines are horizontal: (len(ys), 2) x-extent at each y.

    Rows where the line misses the ring are NaN. Vectorised over edges and lines (``fmin`` /
    ``fmax`` reductions skip the NaNs of the edges a line misses: :func:`numpy.nanmin` without
    its all-NaN warning).
    """
    b = np.concatenate((ring[1:], ring[:1]))
    y0, y1 = ring[:, 1][None, :], b[:, 1][None, :]
    x0, x1 = ring[:, 0][None, :], b[:, 0][None, :]
    y = ys[:, None]
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    hit = (y >= lo) & (y <= hi) & (hi > lo)
    with np.errstate(invalid="ignore", divide="ignore"):  # level edges: t is inf or NaN, never hit
        t = (y - y0) / (y1 - y0)
        x = np.where(hit, x0 + t * (x1 - x0), np.nan)
    left, right = np.fmin.reduce(x, axis=1), np.fmax.reduce(x, axis=1)
    level = np.abs(y0 - y1) <= 1e-12
    if level.any():
        # horizontal edges lying on the line contribute both end points
        flat = level & (np.abs(y - y0) <= 1e-12)
        left = np.fmin(left, np.fmin.reduce(np.where(flat, np.minimum(x0, x1), np.nan), axis=1))
        right = np.fmax(right, np.fmax.reduce(np.where(flat, np.maximum(x0, x1), np.nan), axis=1))
    return np.column_stack((left, right))


def sweep_offsets(lo: float, hi: float, spacing: float, width: float, slack: float = 0.0) -> np.ndarray:
    """Line positions across [lo, hi]: outermost lines half a swath in, at most ``spacing`` apart.

    With ``slack`` > 0, one line fewer at exactly ``spacing`` (centred) where the strip it leaves
    unswept is at most ``slack`` of the span: the last line of a cell a hair wider than a whole
    number of spacings sweeps a whole line's length for that hair (:func:`dropped_strip`)."""
    span = hi - lo
    if span <= width + 1e-12:
        return np.array([(lo + hi) / 2.0])
    n = int(math.ceil((span - width) / spacing - 1e-9)) + 1
    strip = dropped_strip(span, spacing, width)
    if slack > 0 and n >= 3 and strip <= slack * span:
        inset = (width + strip) / 2.0
        return np.linspace(lo + inset, hi - inset, n - 1)
    return np.linspace(lo + width / 2.0, hi - width / 2.0, n)


def packed_offsets(ring: np.ndarray, lo: float, hi: float, spacing: float, width: float) -> np.ndarray:
    """:func:`sweep_offsets`' lines (three or more), but exactly ``spacing`` apart from the side whose
    outer line is the longer, the one closer gap (what a whole number of spacings leaves over) at
    the other: the same coverage, and where the cell tapers the line that sweeps the leftover is
    the short one (evenly spread lines all move toward the short side, each a little longer).
    Chords of a convex cell are concave across it, so the leftover belongs at an end."""
    n = int(math.ceil((hi - lo - width) / spacing - 1e-9)) + 1
    even = np.linspace(lo + width / 2.0, hi - width / 2.0, n)
    ends = line_spans(ring, even[[0, -1]])
    chords = np.where(np.isfinite(ends).all(axis=1), ends[:, 1] - ends[:, 0], 0.0)
    steps = lo + width / 2.0 + spacing * np.arange(n - 1)
    ys = np.append(steps, hi - width / 2.0)
    if chords[1] > chords[0]:  # the long side on top: pack from there down
        ys = (lo + hi) - ys[::-1]
    return ys


def dropped_strip(span: float, spacing: float, width: float) -> float:
    """Width of the strip one line fewer than :func:`sweep_offsets` needs (at ``spacing``) leaves."""
    if span <= width + 1e-12:
        return math.inf
    n = int(math.ceil((span - width) / spacing - 1e-9)) + 1
    return span - width - (n - 2) * spacing


def ring_ccw(poly: Polygon) -> np.ndarray:
    """The exterior ring of ``poly`` counter-clockwise, without the closing point, (n, 2)."""
    ring = ring_coords(poly)
    return ring if poly.exterior.is_ccw else ring[::-1]


def non_convex(cell: Polygon) -> bool:
    """Is the cell truly non-convex (its hull larger by more than rounding: a convex decomposition's
    cells can miss their hull by 1e-13 of its area)?"""
    hull = cell.convex_hull.area
    return hull - cell.area > 1e-9 * hull


def y_extrema(ring: np.ndarray, angle: float, tol: float = 0.0) -> int:
    """How many times the ring (n, 2) turns back across lines along ``angle`` by more than ``tol``
    (its local extrema across them): 2 when every such line meets the polygon in one segment
    (monotone; with ``tol``, up to jags of that depth)."""
    c, s = math.cos(angle), math.sin(angle)
    return reversals(ring[:, 1] * c - ring[:, 0] * s, tol)


def monotone_direction(ring: np.ndarray, preferred: float, tol: float = 0.0, max_candidates: int = 16) -> float:
    """A sweep direction for a non-convex cell (CCW ring (n, 2)) in which each sweep line meets
    it in one segment: ``preferred`` (the hull's MSA direction) when the cell is monotone across
    it, else the narrowest such direction among the cell's edge directions (longest total first:
    a BCD cell's slices are edges of it); failing those, the same up to jags of ``tol``;
    ``preferred`` when none is.

    Lines clipped to a cell that is not monotone across them keep one piece each and lose the
    rest; across a monotone cell they lose nothing, and the turns follow its two chains."""
    candidates = edge_directions(ring, np.roll(np.arange(len(ring)), -1), max_candidates)
    for t in sorted({0.0, tol}):
        if y_extrema(ring, preferred, t) <= 2:
            return preferred
        best, best_span = None, math.inf
        for a in candidates:
            if y_extrema(ring, a, t) > 2:
                continue
            c, s = math.cos(a), math.sin(a)
            span = float(np.ptp(ring[:, 1] * c - ring[:, 0] * s))
            if span < best_span - 1e-12:
                best, best_span = a, span
        if best is not None:
            return best
    return preferred


#: an edge is followed only if it borders this fraction of its side (of its walls), along the sweeps
DOMINANT_SIDE = 0.75


def outer_side_line(
    ring: np.ndarray,
    top: bool,
    width: float,
    max_tilt: float,
    max_drop: float = math.inf,
    followable: np.ndarray | None = None,
) -> np.ndarray | None:
    """The outermost sweep line on one side of a convex CCW ring in the sweep frame, tilted.

    Of the edges on that side (the upper chain for ``top``; only those ``followable`` marks, e.g.
    walls, if given), the longest within ``max_tilt`` of the sweep direction whose drop across the
    sweeps (length x sin tilt) is at most ``max_drop`` is taken (a steeper side meets the line ends
    and the turns along it sweep it); if it is not parallel to it, the returned chord (2, 2), left to
    right, is that edge offset half a swath into the ring and clipped to it (convexity keeps the
    whole side within half a swath of it). None where no such edge exists, where the edge is
    shorter than half the straight outer line (a short chamfer or a facet of a curve is not a side
    to follow), where it is less than :data:`DOMINANT_SIDE` of the side, or where the straight
    line would be longer by a swath.
    """
    ys = ring[:, 1]
    extreme = ys.max() if top else ys.min()
    a_all, b_all = ring, np.roll(ring, -1, axis=0)
    d_all = b_all - a_all
    lengths = np.hypot(d_all[:, 0], d_all[:, 1])
    # a CCW ring runs right to left along its upper chain, left to right along its lower one
    on_side = (d_all[:, 0] < 0) if top else (d_all[:, 0] > 0)
    tilts = np.arctan2(np.abs(d_all[:, 1]), np.abs(d_all[:, 0]))
    ok = on_side & (tilts <= max_tilt) & (lengths * np.sin(tilts) <= max_drop) & (lengths > 1e-12)
    if followable is not None:
        ok &= followable
    candidates = np.flatnonzero(ok)
    if not len(candidates):
        return None
    k = int(candidates[np.argmax(lengths[candidates])])
    if tilts[k] <= 1e-9:
        return None  # the longest side edge is parallel to the sweeps: the straight line follows it
    a, u = a_all[k], d_all[k] / lengths[k]
    theta = math.atan2(u[1], u[0])
    frame = rotate_points(ring, -theta)  # the edge runs along +x there; CCW: inside is +y
    y_line = rotate_points(a[None, :], -theta)[0, 1] + width / 2.0
    span = line_spans(frame, np.array([y_line]))[0]
    if not np.isfinite(span).all() or span[1] - span[0] <= 1e-9:
        return None
    chord = rotate_points(np.array([[span[0], y_line], [span[1], y_line]]), theta)
    chord = chord[np.argsort(chord[:, 0])]
    level = extreme - width / 2.0 if top else extreme + width / 2.0
    straight = line_spans(ring, np.array([level]))[0]
    if np.isfinite(straight).all():
        straight_length = straight[1] - straight[0]
        if straight_length > float(np.hypot(*(chord[1] - chord[0]))) + width or lengths[k] < straight_length / 2:
            return None
    # one edge must make the side: following it where the side bends would open a wedge elsewhere
    side = on_side if followable is None else on_side & followable
    reach = np.abs(d_all[:, 0])  # how much of the sweeps' length each edge borders
    if reach[k] < DOMINANT_SIDE * float((reach * side).sum()):
        return None
    return chord


#: :func:`merge_flat_runs`: the largest turn (degrees) and bulge (swath widths) of a merged run
FLAT_TURN_DEG = 3.0
FLAT_BULGE = 0.1


def merge_flat_runs(ring: np.ndarray, walls: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """A convex ring (n, 2) with runs of nearly collinear edges (each turn at most
    :data:`FLAT_TURN_DEG`, no vertex more than :data:`FLAT_BULGE` swaths outside the run's chord)
    replaced by their chords, and which of the new edges are walls (a chord is a wall where any of
    its edges is): the side an outer line may follow, within a tenth of a swath of the real one.
    The merged ring lies inside the original (convexity)."""
    n = len(ring)
    if n < 4:
        return ring, walls
    d = np.roll(ring, -1, axis=0) - ring
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((heading - np.roll(heading, 1) + np.pi) % (2 * np.pi) - np.pi)  # at each vertex
    flat = np.degrees(turn) <= FLAT_TURN_DEG
    if flat.all() or not flat.any():
        return ring, walls
    start = int(np.flatnonzero(~flat)[0])  # walk from a vertex that stays
    keep, wall_out = [start], []
    run_wall = bool(walls[start])
    for step in range(1, n + 1):
        j = (start + step) % n
        a = ring[keep[-1]]
        # would dropping vertex j (joining keep[-1] to j + 1) bulge the run too much?
        nxt = ring[(j + 1) % n]
        chord = nxt - a
        length = float(np.hypot(*chord))
        inner = ring[[(keep[-1] + k) % n for k in range(1, (j - keep[-1]) % n + 1)]]
        bulge = np.abs((inner[:, 0] - a[0]) * chord[1] - (inner[:, 1] - a[1]) * chord[0]) / max(length, 1e-12)
        if j != start and flat[j] and bulge.max() <= FLAT_BULGE * width:
            run_wall |= bool(walls[j])
            continue
        if j == start:
            wall_out.append(run_wall)
            break
        wall_out.append(run_wall)
        keep.append(j)
        run_wall = bool(walls[j])
    return ring[keep], np.array(wall_out, dtype=bool)


def run_into_tails(ring: np.ndarray, line: np.ndarray, width: float) -> np.ndarray:
    """A horizontal outer line (2, 2) of the sweep frame run on to the ring's extreme x at either
    end where all of the ring beyond that end lies within the line's swath.

    A cell tapering to a point (a sliver triangle, an acute corner) is thinner than half a swath
    beyond where the outer line leaves it: that tail is swept only if the line runs on, outside
    the cell, over it (into the neighbour or up to a wall, which trims it)."""
    y = line[0, 1]
    out = line.copy()
    xs, ys = ring[:, 0], ring[:, 1]
    a, b = ring, np.concatenate((ring[1:], ring[:1]))
    for end, beyond, extreme in ((0, xs < line[0, 0], xs.min()), (1, xs > line[1, 0], xs.max())):
        if not beyond.any():
            continue
        # the ring beyond x = x_end: its vertices there and where its edges cross that x
        x_end = line[end, 0]
        crosses = (a[:, 0] - x_end) * (b[:, 0] - x_end) < 0
        t = (x_end - a[crosses, 0]) / (b[crosses, 0] - a[crosses, 0])
        y_cross = a[crosses, 1] + t * (b[crosses, 1] - a[crosses, 1])
        if np.all(np.abs(np.concatenate([ys[beyond], y_cross]) - y) <= width / 2.0 + 1e-9):
            out[end, 0] = extreme
    return out


def clip_beyond_chord(lines: np.ndarray, chord: np.ndarray, top: bool, width: float) -> np.ndarray:
    """Horizontal lines (n, 2, 2) of the sweep frame cut where they enter the swath of a tilted
    outer ``chord`` (above it for ``top``): the chord sweeps that band along the side, the inner
    lines end at its edge as they would at a wall. Lines wholly inside it come back NaN."""
    (x0, y0), (x1, y1) = chord
    slope = (y1 - y0) / (x1 - x0)
    half = width / 2.0 * math.hypot(1.0, slope)  # half a swath, measured across the horizontal lines
    out = lines.copy()
    y = lines[:, 0, 1]
    # keep y <= chord(x) - half (top) or y >= chord(x) + half (bottom): a bound on x per line
    with np.errstate(divide="ignore", invalid="ignore"):
        x_edge = x0 + ((y + half if top else y - half) - y0) / slope
    keep_right = (slope > 0) == top  # the chord rises to the right above the line: keep the right part
    lo = np.where(keep_right, np.maximum(lines[:, 0, 0], x_edge), lines[:, 0, 0])
    hi = np.where(keep_right, lines[:, 1, 0], np.minimum(lines[:, 1, 0], x_edge))
    gone = hi <= lo + 1e-9
    out[:, 0, 0], out[:, 1, 0] = lo, hi
    out[gone] = np.nan
    return out


def wall_edges(ring: np.ndarray, boundary) -> np.ndarray:
    """Which edges of ``ring`` (n, 2) lie on ``boundary`` (an area's walls): (n,) bool."""
    b = np.roll(ring, -1, axis=0)
    probe = np.concatenate([ring, (ring + b) / 2.0, b])
    scale = max(1.0, float(np.abs(ring).max()))
    near = shapely.distance(boundary, shapely.points(probe)) <= 1e-7 * scale
    return near.reshape(3, -1).all(axis=0)


def segments_cross(s: np.ndarray, t: np.ndarray) -> bool:
    """Do two segments (2, 2) cross or touch?"""
    return bool(shapely.intersects(LineString(s), LineString(t)))


def sweep_angle(cell: Polygon, angle_deg: float | None, jag: float) -> float:
    """A cell's sweep direction: ``angle_deg`` where given, else its MSA direction (paper Eq. 3),
    which a non-convex cell keeps only where it is monotone across it up to jags of ``jag``
    (:func:`monotone_direction`)."""
    if angle_deg is not None:
        return math.radians(angle_deg)
    angle = msa_direction(cell)[1]
    if not non_convex(cell):
        return angle
    return monotone_direction(ring_ccw(cell), angle, jag)


def plain_lines(cell: Polygon, spacing: float, width: float, angle_deg: float | None, jag: float) -> np.ndarray:
    """The plain pattern's lines (n, 2, 2) over the cell's hull: evenly spread, no side followed, no
    area: what a decomposition's cost asks for every candidate cell (:func:`sweep_angle`'s
    arithmetic with one hull less)."""
    hull = cell.convex_hull
    if angle_deg is not None:
        angle = math.radians(angle_deg)
    else:
        angle = msa_direction(cell)[1]
        if hull.area - cell.area > 1e-9 * hull.area:  # non_convex(cell)
            angle = monotone_direction(ring_ccw(cell), angle, jag)
    ring = rotate_points(ring_ccw(hull), -angle)
    ys = sweep_offsets(ring[:, 1].min(), ring[:, 1].max(), spacing, width)
    spans = line_spans(ring, ys)
    ok = np.isfinite(spans).all(axis=1) & (np.abs(spans[:, 1] - spans[:, 0]) > 1e-9)
    local = np.stack([np.column_stack((spans[ok, 0], ys[ok])), np.column_stack((spans[ok, 1], ys[ok]))], axis=1)
    return rotate_points(local.reshape(-1, 2), angle).reshape(-1, 2, 2)


def followed_sides(ring: np.ndarray, hull: np.ndarray, spacing: float, width: float, max_tilt: float,
                   boundary=None, follow_shared: bool = True) -> dict[int, np.ndarray]:
    """The outer lines that follow a side of the hull (``ring``: the hull ``hull`` in the sweep
    frame), by side (0 bottom, 1 top): a wall side (of ``boundary``, when given) within
    ``max_tilt`` of the sweeps (:func:`outer_side_line`), one bent by a hair taken as the straight
    edge it nearly is (:func:`merge_flat_runs`), else, with ``follow_shared``, an edge shared with
    another cell. Of two outer lines that would cross (a thin wedge), the flatter stays."""
    sides: dict[int, np.ndarray] = {}
    walls = None if boundary is None else wall_edges(hull, boundary)
    for top in (False, True):
        chord = outer_side_line(ring, top, width, max_tilt, followable=walls)
        if chord is None and walls is not None:
            # a side bent by a hair where a wall meets a shared edge (or at a facet) is
            # followed as the one straight edge it nearly is
            flat, flat_walls = merge_flat_runs(ring, walls, width)
            if len(flat) < len(ring):
                chord = outer_side_line(flat, top, width, max_tilt, followable=flat_walls)
        if chord is None and walls is not None and follow_shared:
            # a shared side that drops more than four spacings across the sweeps meets their
            # ends, which run on past it, as the neighbour's do: nothing to follow there
            chord = outer_side_line(ring, top, width, max_tilt, 4.0 * spacing, followable=~walls)
        if chord is not None:
            sides[int(top)] = chord
    if len(sides) == 2 and segments_cross(sides[0], sides[1]):
        # a thin wedge: tilting both outer lines would cross them; keep the flatter one
        slope = {k: abs(math.atan2(*(c[1] - c[0])[::-1])) for k, c in sides.items()}
        del sides[max(slope, key=slope.get)]
    return sides


def cell_lines(cell: Polygon, spacing: float, width: float, angle: float, max_tilt: float, boundary=None,
               follow_shared: bool = True, pack: bool = True, slack: float = 0.0, margin: float = 0.0
               ) -> tuple[np.ndarray, float]:
    """(lines (n, 2, 2) in the world frame clipped to the cell's hull, the share of the cell's
    width a line dropped under ``slack`` leaves unswept (:func:`sweep_offsets`)): the cell's
    own lines along ``angle``.

    Lines are parallel to the sweep direction except the outermost ones, which follow a side
    edge within ``max_tilt`` of it (:func:`followed_sides`): the swath then touches that side
    along its whole length instead of leaving a thin wedge the width of the side's slope. With
    ``pack``, lines are packed from the longer outer line (:func:`packed_offsets`). ``margin``
    moves the outermost lines that much further in (a robot wider than its swath: its centre
    keeps its radius from the walls, so lines half a swath in would be trimmed away)."""
    hull = ring_ccw(cell.convex_hull)
    ring = rotate_points(hull, -angle)
    lo, hi = ring[:, 1].min(), ring[:, 1].max()
    if margin > 0:
        lo, hi = (lo + margin, hi - margin) if hi - lo > 2 * margin else ((lo + hi) / 2,) * 2
    sides: dict[int, np.ndarray] = {}
    if hi - lo > width + 1e-12 and max_tilt > 0:
        sides = followed_sides(ring, hull, spacing, width, max_tilt, boundary, follow_shared)
    # a followed side fixes its outer line: the slack drops no line next to it
    ys = sweep_offsets(lo, hi, spacing, width, 0.0 if sides else slack)
    n_full = 1 if hi - lo <= width + 1e-12 else int(math.ceil((hi - lo - width) / spacing - 1e-9)) + 1
    dropped = dropped_strip(hi - lo, spacing, width) / (hi - lo) if len(ys) < n_full else 0.0
    if pack and not sides and len(ys) >= 3 and len(ys) == n_full:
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
    if ok.any():
        outer = [int(np.flatnonzero(ok)[0]), int(np.flatnonzero(ok)[-1])]
        for k in sorted({i for i, top in zip(outer, (0, 1), strict=True) if top not in sides}):
            local[k] = run_into_tails(ring, local[k], width)
    world = rotate_points(local[ok].reshape(-1, 2), angle).reshape(-1, 2, 2)
    return world, dropped
