"""Spurs: short out-and-back sweeps from trimmed line ends into what the turns leave along walls.

The spur table (what a gap between two line ends leaves unswept, per spur length and wall
angle), the pooled choice of spur lengths under a coverage budget, the walk along a wall's inset
ring, and the convex corners only a spur reaches.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from covplan.geometry import ring_coords, rotate_points

#: spur fractions (of the way to the neighbouring line's end) and, per angle between the wall and
#: the lines' normal (:data:`SPUR_ANGLES_DEG`), what a gap between two lines' ends leaves unswept
#: beyond what full spurs (0.5 each) leave, in swath widths squared (spacing = width). Measured with
#: the metrics' swath (flat caps, round joins) on 40 x 20 swath parallelograms whose end walls lean
#: by that angle, per gap: without spurs a gap at a square wall leaves 0.149 w^2, spurs of 0.25 leave
#: 0.011, while the last quarter of the way costs a whole swath of path per gap
SPUR_FRACTIONS = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5])
SPUR_ANGLES_DEG = np.array([0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0])
SPUR_GAP_LOSS = np.array([
    [0.1492, 0.0724, 0.0485, 0.0315, 0.0194, 0.0111, 0.0056, 0.0024, 0.0007, 0.0001, 0.0],
    [0.1569, 0.0765, 0.0511, 0.0331, 0.0203, 0.0116, 0.0059, 0.0025, 0.0008, 0.0001, 0.0],
    [0.1813, 0.0908, 0.0598, 0.0384, 0.0235, 0.0134, 0.0068, 0.0029, 0.0009, 0.0001, 0.0],
    [0.2265, 0.1275, 0.0795, 0.0502, 0.0305, 0.0172, 0.0087, 0.0037, 0.0011, 0.0002, 0.0],
    [0.3019, 0.1954, 0.1301, 0.0764, 0.0453, 0.0252, 0.0126, 0.0053, 0.0016, 0.0002, 0.0],
    [0.4271, 0.3080, 0.2302, 0.1524, 0.0825, 0.0443, 0.0217, 0.0090, 0.0027, 0.0004, 0.0],
    [0.6492, 0.5079, 0.4079, 0.3079, 0.2079, 0.1079, 0.0485, 0.0194, 0.0056, 0.0007, 0.0],
    [1.1111, 0.9236, 0.7774, 0.6312, 0.4851, 0.3389, 0.1927, 0.0662, 0.0179, 0.0022, 0.0],
])


def pooled_spur_fractions(angle_deg: np.ndarray, reach: np.ndarray, unit_loss: np.ndarray,
                          budget: float) -> np.ndarray:
    """Spur fractions (of :data:`SPUR_FRACTIONS`) for spurs of one cell that together leave at most
    ``budget`` (m^2) unswept at the least spur length: each spur's length is its fraction of
    ``reach`` (the way to the neighbouring line's end, out and back), what it leaves is its gap's
    :data:`SPUR_GAP_LOSS` times ``unit_loss`` (m^2 per swath squared of table). One price per
    square metre (Lagrange) for the whole cell: a steep wall's long spurs are cut back before a
    square wall's short ones."""
    a = np.clip(np.asarray(angle_deg, dtype=float), 0.0, SPUR_ANGLES_DEG[-1])
    loss = np.stack([np.interp(a, SPUR_ANGLES_DEG, SPUR_GAP_LOSS[:, k]) for k in range(len(SPUR_FRACTIONS))],
                    axis=1) * unit_loss[:, None]
    length = 2.0 * SPUR_FRACTIONS[None, :] * reach[:, None]
    steep = np.asarray(angle_deg) > SPUR_ANGLES_DEG[-1]
    full = np.full(len(a), SPUR_FRACTIONS[-1])
    if budget <= 0 or not len(a):
        return full
    scale = float(np.median(reach)) / max(float(np.median(unit_loss)), 1e-300)
    for price in scale * np.geomspace(1e-3, 1e4, 57):  # cheapest first: the first within budget wins
        k = np.argmin(length + price * loss, axis=1)
        k[steep] = len(SPUR_FRACTIONS) - 1
        if loss[np.arange(len(a)), k].sum() <= budget:
            return SPUR_FRACTIONS[k]
    return full


def walk_ring(rings: list, base: np.ndarray, angle: float, sign: float, y_stop: float, max_len: float,
              tol: float) -> np.ndarray | None:
    """The way along the nearest of ``rings`` from ``base`` (within ``tol`` of it) on which the
    offset across lines along ``angle`` moves by ``sign``: its vertices while it keeps moving so, up
    to ``max_len`` along it, ending where it reaches the offset ``y_stop`` or turns back: (k, 2)
    world points, the furthest last; None where neither way moves so (or no ring is near).

    A line ending at a wall that meets the lines at a shallow angle stops far short of where the
    wall turns; the wedge between is swept by a spur along the wall's inset ring, not one aimed
    across the cell."""
    pa = shapely.points(base)
    dist = shapely.distance(np.array(rings, dtype=object), pa)
    k = int(np.argmin(dist))
    if dist[k] > tol:
        return None
    ring = rings[k]
    v = shapely.get_coordinates(ring)[:-1]
    m = len(v)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(np.vstack([v, v[:1]]), axis=0).T))])
    e = int(np.clip(np.searchsorted(cum, ring.project(pa), side="right") - 1, 0, m - 1))  # on v[e] -> v[e + 1]
    y0 = float(rotate_points(base[None, :], -angle)[0, 1])
    best, best_gain = None, 0.0
    for idx in ((e + 1 + np.arange(m)) % m, (e - np.arange(m)) % m):
        pts = np.vstack([base[None, :], v[idx]])
        run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        n = int(np.searchsorted(run, max_len, side="right"))  # vertices within max_len along it
        if n < len(pts):
            t = (max_len - run[n - 1]) / max(run[n] - run[n - 1], 1e-300)
            pts = np.vstack([pts[:n], pts[n - 1] + t * (pts[n] - pts[n - 1])])
        y = rotate_points(pts, -angle)[:, 1]
        dy = sign * np.diff(y)
        if not len(dy) or dy[0] <= 0:
            continue
        back = np.flatnonzero(dy < -1e-9)
        end = int(back[0]) if len(back) else len(dy)
        pts, y = pts[: end + 1], y[: end + 1]
        past = np.flatnonzero(sign * (y - y_stop) >= 0)
        if len(past):
            j = int(past[0])
            t = (y_stop - y[j - 1]) / (y[j] - y[j - 1])
            pts, y = np.vstack([pts[:j], pts[j - 1] + t * (pts[j] - pts[j - 1])]), np.append(y[:j], y_stop)
        if len(pts) >= 2 and sign * (y[-1] - y0) > best_gain:
            best, best_gain = pts[1:], sign * (y[-1] - y0)
    return best


def convex_corners(area: Polygon, inset: float, width: float, min_turn_deg: float = 0.0) -> np.ndarray:
    """(corner, deepest reachable point) pairs (m, 2, 2) of the area's convex corners (of its free
    space, holes included): the point ``inset`` from both walls, on the bisector; corners whose
    point lies more than three swaths deep (very acute ones), or where the wall turns by less than
    ``min_turn_deg`` (a jagged wall's jitter), are left out."""
    out = []
    free_left = orient(area, 1.0)  # exterior CCW, holes CW: the free space left of every edge
    for ring in [free_left.exterior, *free_left.interiors]:
        pts = ring_coords(Polygon(ring))
        if len(pts) < 3:
            continue
        prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
        u = (pts - prev) / np.linalg.norm(pts - prev, axis=1, keepdims=True)
        v = (nxt - pts) / np.linalg.norm(nxt - pts, axis=1, keepdims=True)
        convex = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0] > 1e-9
        bis = v - u  # points into the free space at a convex corner
        bis /= np.maximum(np.linalg.norm(bis, axis=1, keepdims=True), 1e-12)
        half_sin = np.sqrt(np.clip((1 - np.einsum("ij,ij->i", -u, v)) / 2, 1e-12, 1))  # sin(theta/2)
        depth = inset / half_sin
        keep = convex & (depth <= 3.0 * width)
        if min_turn_deg > 0:
            keep &= np.einsum("ij,ij->i", u, v) <= math.cos(math.radians(min_turn_deg))
        q = pts + bis * depth[:, None]
        out.append(np.stack([pts[keep], q[keep]], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 2, 2))


def end_spurs(lines: np.ndarray, trimmed: np.ndarray, width: float, inner, slack: float,
              fraction: float) -> np.ndarray:
    """Spur tips (n, 2, 2, 2: line, end, side toward line i - 1 or i + 1, point; NaN: none) at the
    trimmed (wall-side) ends of the lines.

    The spur at end ``e`` of line ``i`` runs toward the same end of the neighbouring line, up to
    ``fraction`` of the way: along the wall, whatever angle the lines meet it at, so the two
    spurs of neighbouring lines sweep the strip the boustrophedon turn leaves out. With a
    ``slack`` (a share of the area between the lines), the spurs are as short as
    :func:`pooled_spur_fractions` finds leaves at most that share of the cell unswept: the last
    tenths of a spur sweep hundredths of a swath squared. Spurs leaving ``inner`` (where the path
    may run) are shortened by halves, then dropped.
    """
    n = len(lines)
    spurs = np.full((n, 2, 2, 2), np.nan)
    f = fraction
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


def ghost_spurs(lines: np.ndarray, trimmed: np.ndarray, spurs: np.ndarray | None, ghosts: tuple[float, float],
                angle: float, rings: list, loose, spacing: float, width: float, slack: float, fraction: float,
                reach: float, walk_inside: bool = True) -> np.ndarray:
    """Spurs from the wall ends of a cell's first and last lines toward the neighbour's nearest
    grid line past a shared side (``ghosts``: its offsets, bottom and top, in the frame turned
    by -angle): the strip along a wall between two cells' lines has no turn, and where the wall
    meets the lines at a shallow angle it is long. Each runs along ``rings`` (the edge of the area
    shrunk by the inset: :func:`walk_ring`), up to ``fraction`` of the offsets toward the
    neighbour's and ``reach`` spacings along the ring, to the furthest point of that way it
    reaches in a straight line inside ``loose`` (the area shrunk by a little less than the inset:
    a straight spur along a ring bending round a hole's corner cuts the corner's arc). With
    ``walk_inside``, the same walk sweeps the cell's own gaps where :func:`end_spurs` found no
    straight spur. With a ``slack`` (a share of the area between the cell's lines and the
    neighbours'), as far as :func:`pooled_spur_fractions` finds the gaps' share of the budget
    allows (a wall square to the lines needs a quarter of the way, a shallow one half)."""
    n = len(lines)
    spurs = np.full((n, 2, 2, 2), np.nan) if spurs is None else spurs.copy()
    f = fraction
    if f <= 0:
        return spurs
    todo = []  # (line, end, side, offset of the line, of the neighbour's)
    ys = rotate_points(lines.reshape(-1, 2), -angle)[:, 1].reshape(n, 2)  # each end's offset
    for i, side, y in ((0, 0, ghosts[0]), (n - 1, 1, ghosts[1])):
        if not math.isfinite(y):
            continue
        for e in (0, 1):
            if trimmed[i, e] and not np.isfinite(spurs[i, e, side]).all():
                todo.append((i, e, side, float(ys[i, e]), y))
    if walk_inside:
        # the cell's own gaps where :func:`end_spurs` found no straight spur (a jag of the wall
        # in the way): the same walk toward the neighbouring line's end offset
        for i, e in np.argwhere(trimmed):
            for side, j in ((0, i - 1), (1, i + 1)):
                if 0 <= j < n and not np.isfinite(spurs[i, e, side]).all():
                    todo.append((int(i), int(e), side, float(ys[i, e]), float(ys[j, e])))
    if not todo:
        return spurs

    def walk(i: int, e: int, side: int, y_line: float, y: float, frac: float) -> np.ndarray | None:
        way = walk_ring(rings, lines[i, e], angle, 1.0 if side else -1.0, y_line + frac * (y - y_line),
                        reach * spacing, 0.05 * spacing)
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


def corner_spurs(cell: Polygon, lines: np.ndarray, spurs: np.ndarray | None, corners: np.ndarray, width: float,
                 inner) -> np.ndarray | None:
    """Spurs from the outermost lines' ends into the area's ``corners`` (:func:`convex_corners`)
    near the cell that no line or spur comes near: where two walls meet, only a path into the
    corner sweeps it.

    The corner's deepest reachable point (half a swath from both walls) counts as reached
    when the pattern passes within a quarter swath of it; otherwise the nearest free spur
    slot on the outer side of the first or last line whose straight way there (inside ``inner``)
    is clear gets it. Neighbouring cells may both reach for a corner they share: that overlap is
    small. The distances and clear ways are tested for all corners at once (only which slots are
    still free depends on the corners before)."""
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
