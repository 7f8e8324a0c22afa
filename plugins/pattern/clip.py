"""Sweep lines clipped to a cell and to the walls, and run on past shared edges and along walls."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon


def near_lines(region, lines: np.ndarray, reach: float = 0.0):
    """``region`` clipped to the bounding box of ``lines`` (n, 2, 2) grown by ``reach`` plus a
    margin: an overlay of the lines (extended by up to ``reach``) with it gives what one with the
    whole region would (the box's sides lie away from every line), without the cost of the
    region's every edge, per line (a 1000-vertex area: most of a cell's pattern time)."""
    pts = lines.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    m = reach + 0.05 * float(np.max(hi - lo)) + 1e-6 * max(1.0, float(np.abs(pts).max()))
    rect = (lo[0] - m, lo[1] - m, hi[0] + m, hi[1] + m)
    try:
        return shapely.clip_by_rect(region, *rect)
    except shapely.errors.GEOSException:  # GEOS's fast clip fails on some valid inputs (a ring of 3)
        return shapely.intersection(region, shapely.box(*rect))


def oriented(c: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """A piece's end points (2, 2) ordered along ``direction``."""
    return c[::-1] if np.dot(c[1] - c[0], direction) < 0 else c



def clip_to(lines: np.ndarray, region, return_index: bool = False, bridge=None, pieces: float | None = None):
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


def clip_lines(raw: np.ndarray, region, fallback, bridge, least: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """(lines, index of each kept line in ``raw``): lines clipped to ``region`` (the area shrunk by
    the inset); a line that misses it entirely is clipped to ``fallback`` (shrunk by a little
    less: a nearly parallel wall must not drop a line for a millimetre) instead.

    A line the shrunk area splits into collinear pieces (a wall corner or a hole's corner
    comes within the inset of its middle) is kept whole from its first piece to its last where
    the robot still fits along it (``bridge``: the area shrunk by the clearance): only the swath's
    edge grazes the corner, where keeping the longest piece would leave the rest of the line
    unswept. Elsewhere it keeps its longest piece and, with ``least``, every other one at least
    that long (:func:`clip_to`)."""
    lines, kept = clip_to(raw, near_lines(region, raw), return_index=True, bridge=bridge, pieces=least)
    lost = np.ones(len(raw), dtype=bool)
    lost[kept] = False
    missing = np.flatnonzero(lost)
    if len(missing):
        more, idx = clip_to(raw[missing], near_lines(fallback, raw[missing]), return_index=True, bridge=bridge,
                            pieces=least)
        if len(more):
            kept = np.concatenate([kept, missing[idx]])
            lines = np.concatenate([lines, more]) if len(lines) else more
            order = np.argsort(kept, kind="stable")
            kept, lines = kept[order], lines[order]
    return lines, kept


def run_on_past_edges(raw: np.ndarray, ids: np.ndarray, cell: Polygon, extend: float, reach: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Lines run on by ``extend`` at both ends and clipped to the cell grown by ``reach``
    (mitred), with their sweep line indices (``ids``): the flat-capped swaths of two cells swept
    at different angles then leave no wedge between them along a shared edge (walls trim them
    back afterwards)."""
    d = raw[:, 1] - raw[:, 0]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    ext = np.stack([raw[:, 0] - extend * d, raw[:, 1] + extend * d], axis=1)
    out, k = clip_to(ext, cell.buffer(reach, join_style="mitre", mitre_limit=2.0), return_index=True)
    return out, ids[k]


def run_on_along_walls(raw: np.ndarray, band, reach: float) -> np.ndarray:
    """The first and last lines extended along the wall they follow, through shared cell
    edges, up to ``reach``, as long as they stay within ``band`` (the part of the area near its
    walls).

    A cell cut off a room corner by a diagonal (ear clipping makes them) leaves the corner to
    a neighbour whose sweeps meet it at an acute angle and cannot reach it; the line along the
    wall can. The walls trim it back to half a swath afterwards."""
    out = raw.copy()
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
