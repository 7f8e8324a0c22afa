"""The shared line grid (``line_grid: shared``): one grid of sweep lines across the whole area.

Each cell sweeps the grid lines it holds, adding inset lines only at its walls, so that cells
stacked across the sweeps do not sweep the strip along their shared sides twice.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Polygon

from covplan.geometry import ring_coords, rotate_points
from covplan_plugins.pattern.lines import (
    line_spans,
    non_convex,
    ring_ccw,
    run_into_tails,
    wall_edges,
)


def grid_offsets(lo: float, hi: float, phase: float, spacing: float, width: float, sides: tuple[str, str],
                 next_out: tuple[float, float], tol: float, slack: float = 0.0) -> np.ndarray:
    """Line positions across a cell spanning [lo, hi] on the shared grid ``phase + k * spacing``:
    the grid lines in [lo - tol, hi - tol) (a line on a side shared by two cells is the upper one's).

    ``sides`` (bottom, top) are "shared" (slices: the neighbour's lines continue the grid), "wall",
    "mixed" (a slice continued by a wall) or "dip" (a non-convex cell's wall dipping past a slice
    of that side by less than half a swath: the grid lines stay, as the neighbour across the slice
    relies on them, and a line half a swath in is added only where the nearest leaves a strip along
    the dip wider than ``slack`` of the span). At a wall, grid lines within half a swath of it go
    (the wall would trim them); at a wall or a mixed side a line half a swath in is added where the
    nearest grid line at least that far in (or, past a shared side, ``next_out``: the neighbour's
    first) leaves a strip along it wider than ``slack`` of the span; a mixed side keeps its nearer
    grid line, which sweeps the shared part for the neighbour. A cell between walls at most a swath
    apart gets one line in its middle, as :func:`sweep_offsets` gives it."""
    if sides == ("wall", "wall") and hi - lo <= width + 1e-12:
        return np.array([(lo + hi) / 2.0])
    k = np.arange(math.floor((lo - phase) / spacing) - 1, math.ceil((hi - phase) / spacing) + 2)
    ys = phase + spacing * k
    ys = ys[(ys >= lo - tol) & (ys < hi - tol)]
    extra = []
    for kind, side, sign, beyond in ((sides[0], lo, 1.0, next_out[1]), (sides[1], hi, -1.0, next_out[0])):
        if kind == "shared":
            continue
        inset = side + sign * min(width / 2.0, (hi - lo) / 2.0)
        if kind == "dip":
            held = sign * (ys - side) >= -tol
            near = (ys[held].min() if sign > 0 else ys[held].max()) if held.any() else beyond
            if sign * (near - inset) > max(tol, slack * (hi - lo)):
                extra.append(inset)
            continue
        deep = sign * (ys - inset) >= -tol
        if kind == "wall":
            ys = ys[deep]
            deep = deep[deep]
        near = (ys[deep].min() if sign > 0 else ys[deep].max()) if deep.any() else beyond
        if sign * (near - inset) > max(tol, slack * (hi - lo)):
            extra.append(inset)
    return np.unique(np.concatenate([ys, extra])) if extra else ys


def wall_side_chord(ring: np.ndarray, top: bool, width: float, max_tilt: float, walls: np.ndarray,
                    min_length: float) -> np.ndarray | None:
    """The longest wall edge (``walls``) on one side of a convex CCW ring in the sweep frame (the
    upper chain for ``top``), at least ``min_length`` long and tilted from the lines by more than
    nothing and at most ``max_tilt``, offset half a swath inward: (2, 2), left to right. Unlike
    :func:`outer_side_line` it is not clipped to the ring: a sliver between a slice and a nearly
    parallel wall is thinner than half a swath, and the line sweeping its wall runs beside it."""
    d = np.roll(ring, -1, axis=0) - ring
    length = np.hypot(d[:, 0], d[:, 1])
    on_side = (d[:, 0] < 0) if top else (d[:, 0] > 0)
    tilt = np.arctan2(np.abs(d[:, 1]), np.abs(d[:, 0]))
    ok = on_side & walls & (tilt > 1e-9) & (tilt <= max_tilt) & (length >= min_length)
    if not ok.any():
        return None
    k = int(np.flatnonzero(ok)[np.argmax(length[ok])])
    normal = np.array([-d[k, 1], d[k, 0]]) / length[k]  # inward: left of a CCW edge
    chord = np.array([ring[k], ring[k] + d[k]]) + width / 2.0 * normal
    return chord[np.argsort(chord[:, 0])]


def grid_angle(cell: Polygon, boundary, angle_deg: float | None, quantum: float) -> float | None:
    """The shared grid's direction: ``angle_deg``, else that of the cell's longest edge not on
    ``boundary`` (the walls; every such edge of a BCD cell is a slice), modulo 180 degrees and
    rounded to ``quantum`` radians, so that every cell of a BCD (whose slices' world coordinates
    carry rounding) finds the same one. None for a cell of walls only (the whole area): it has no
    neighbour to share lines with."""
    ring = ring_ccw(cell)
    d = np.roll(ring, -1, axis=0) - ring
    length = np.hypot(d[:, 0], d[:, 1])
    length[wall_edges(ring, boundary)] = 0.0
    if not length.max() > 0:
        return None
    if angle_deg is not None:
        return math.radians(angle_deg)
    k = int(np.argmax(length))
    a = round((math.atan2(d[k, 1], d[k, 0]) % math.pi) / quantum) * quantum
    return 0.0 if a >= math.pi - quantum / 2 else a


def grid_phase(area: Polygon, angle: float, width: float) -> tuple[float, float]:
    """(the shared grid's first offset: half a swath above the area's lowest point across the
    lines, the tolerance of offsets: 1e-7 of the area's size) in the frame turned by -angle."""
    ext = rotate_points(ring_coords(area), -angle)
    size = float(np.ptp(ext, axis=0).max())
    return float(ext[:, 1].min()) + width / 2.0, 1e-7 * max(size, 1e-300)


def side_kinds(f: np.ndarray, shared: np.ndarray, lo: float, hi: float, tol: float, width: float,
               concave: bool) -> list[str]:
    """The kinds of a cell's bottom and top sides for :func:`grid_offsets` (``f``: its ring in the
    frame turned by -angle, ``shared``: which of its edges are no walls): "shared" where the side
    is made of edges along the lines that are no walls (slices), "mixed" where such a slice is
    continued by a wall edge, "dip" where a non-convex cell's wall dips past a slice by at most
    half a swath, else "wall" (a vertex, a wall edge)."""
    g = np.roll(f, -1, axis=0)
    kinds = []
    slices = shared & (np.abs(g[:, 1] - f[:, 1]) <= 10 * tol) & (np.abs(g[:, 0] - f[:, 0]) > tol)
    for side, sign in ((lo, 1.0), (hi, -1.0)):
        on = (np.abs(f[:, 1] - side) <= 10 * tol) & (np.abs(g[:, 1] - side) <= 10 * tol)
        on &= np.abs(g[:, 0] - f[:, 0]) > tol
        kind = "wall" if not (on & shared).any() else "shared" if shared[on].all() else "mixed"
        depth = sign * (f[:, 1] - side)
        if kind == "wall" and concave and (slices & (depth <= width / 2.0 + tol)).any():
            kind = "dip"  # a wall dipping past a slice within half a swath: the neighbour relies on the grid
        kinds.append(kind)
    return kinds


def grid_lines(cell: Polygon, spacing: float, width: float, angle: float, phase: float, tol: float, boundary,
               max_tilt: float, slack: float = 0.0) -> tuple[np.ndarray, tuple[float, float]]:
    """The cell's lines on the shared grid ``phase + k * spacing`` across the lines along ``angle``
    (:func:`grid_angle`, :func:`grid_phase`): the grid lines across the cell's hull, clipped to it,
    inset lines at its wall sides (:func:`side_kinds`, :func:`grid_offsets`) and a line half a
    swath in from a wall within ``max_tilt`` of the lines (:func:`wall_side_chord`), in the world
    frame. Also the offsets of the neighbours' nearest grid lines past the shared or mixed sides
    (bottom, top; NaN at walls) in the frame turned by -angle, for the ghost spurs."""
    ring = rotate_points(ring_ccw(cell.convex_hull), -angle)
    lo, hi = ring[:, 1].min(), ring[:, 1].max()
    own = ring_ccw(cell)
    kinds = side_kinds(rotate_points(own, -angle), ~wall_edges(own, boundary), lo, hi, tol, width,
                       non_convex(cell))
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
    if max_tilt > 0:
        # a wall nearly along the lines: a line follows it half a swath in (the grid lines
        # cross it at a shallow angle, or, beside a sliver cell, miss it)
        hull_walls = wall_edges(rotate_points(ring, angle), boundary)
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
    return world, ghosts
