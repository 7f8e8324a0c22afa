"""Sweep lines clipped to a cell and to the walls: which pieces of a line stay."""

from __future__ import annotations

import numpy as np
import shapely


def near_lines(region, lines: np.ndarray, reach: float = 0.0):
    """``region`` clipped to the bounding box of ``lines`` (n, 2, 2) grown by ``reach`` plus a
    margin: an overlay of the lines (extended by up to ``reach``) with it gives what one with the
    whole region would (the box's sides lie away from every line), without the cost of the
    region's every edge, per line (a 1000-vertex area: most of a cell's pattern time)."""
    pts = lines.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    m = reach + 0.05 * float(np.max(hi - lo)) + 1e-6 * max(1.0, float(np.abs(pts).max()))
    return shapely.clip_by_rect(region, lo[0] - m, lo[1] - m, hi[0] + m, hi[1] + m)


def oriented(c: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """A piece's end points (2, 2) ordered along ``direction``."""
    return c[::-1] if np.dot(c[1] - c[0], direction) < 0 else c
