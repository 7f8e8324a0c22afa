"""The shared line grid (``line_grid: shared``): one grid of sweep lines across the whole area.

Each cell sweeps the grid lines it holds, adding inset lines only at its walls, so that cells
stacked across the sweeps do not sweep the strip along their shared sides twice.
"""

from __future__ import annotations

import math

import numpy as np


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
