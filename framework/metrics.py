"""Plan metrics: lengths, turns, coverage of the swath, spill outside the area."""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from covplan.geometry import heading_changes, polyline_length, turning
from covplan.types import PassPattern, Plan

#: vertices per piece of :func:`swath`
SWATH_PIECE = 32


def swath(path: np.ndarray, width: float, quad_segs: int = 16):
    """The area swept by a path: the polyline buffered by half the width, flat caps (arcs of
    ``quad_segs`` segments per quarter circle: fewer give a quicker estimate, never larger).

    Buffered in pieces of :data:`SWATH_PIECE` segments with a disc at every joint (the round
    join there) and united: the same region as one buffer of the whole polyline, to the arcs'
    discretisation (measured within 3e-7 of the area), but GEOS buffers a long self-overlapping
    coverage route far faster in pieces (4060 vertices: 28 s as one buffer, 1.1 s in pieces).
    """
    p = np.asarray(path, dtype=float)
    if len(p) < 2:
        return Point(p[0]).buffer(width / 2.0, quad_segs=quad_segs)
    if len(p) <= SWATH_PIECE + 1:
        return LineString(p).buffer(width / 2.0, quad_segs=quad_segs, cap_style="flat")
    cut = np.r_[np.arange(0, len(p) - 1, SWATH_PIECE), len(p) - 1]
    rows = np.concatenate([np.arange(a, b + 1) for a, b in zip(cut[:-1], cut[1:], strict=True)])
    which = np.repeat(np.arange(len(cut) - 1), np.diff(cut) + 1)
    # quad_segs as the method's default (the vectorised function's is 8)
    pieces = shapely.buffer(shapely.linestrings(p[rows], indices=which), width / 2.0, quad_segs=quad_segs, cap_style="flat")
    bad = ~shapely.is_valid(pieces)
    if bad.any():  # GEOS can return a self-intersecting buffer of a long zigzag piece
        pieces[bad] = shapely.make_valid(pieces[bad])
    joints = shapely.buffer(shapely.points(p[cut[1:-1]]), width / 2.0, quad_segs=quad_segs)
    return shapely.union_all(np.concatenate([pieces, joints]))


def coverage_figures(path: np.ndarray, area: Polygon, width: float) -> dict[str, float]:
    """coverage_ratio, outside_ratio and overlap_ratio of a path's swath over ``area``.

    overlap_ratio = (path length x width - swath area) / area: the share swept more than once.
    """
    sw = swath(path, width)
    a = area.area
    inside = sw.intersection(area).area
    return {
        "coverage_ratio": inside / a,
        "outside_ratio": (sw.area - inside) / a,
        "overlap_ratio": max(0.0, polyline_length(path) * width - sw.area) / a,
    }


def plan_metrics(plan: Plan, spacing: float, width: float) -> dict[str, float]:
    lengths = {"sweep": 0.0, "turn": 0.0, "transit": 0.0}
    transit_turns = 0
    for seg in plan.segments:
        lengths[seg.kind] += seg.length
        if seg.kind == "transit":
            transit_turns += heading_changes(seg.points)
    reversals = sum(plan.patterns[v.cell].turnarounds for v in plan.visits)
    path = plan.path
    area = plan.area
    lower = area.area / spacing
    total = polyline_length(path)
    sharp, turned = turning(path)
    m = {
        "path_length_m": total,
        "sweep_length_m": lengths["sweep"],
        "turn_length_m": lengths["turn"],
        "transit_length_m": lengths["transit"],
        "turns": float(reversals + transit_turns),
        # what the robot drives beyond the length: corners it stops at, and the turning in all
        "sharp_turns": float(sharp),
        "turning_rev": turned / (2.0 * math.pi),
        "n_cells": float(sum(not isinstance(p, PassPattern) for p in plan.patterns)),
        "n_vertices": float(len(area.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in area.interiors)),
        "n_holes": float(len(area.interiors)),
        "area_m2": area.area,
        "lower_bound_length_m": lower,
        "length_ratio": total / lower if lower > 0 else float("nan"),
    }
    m.update(coverage_figures(path, plan.covered_area, width))
    m["efficiency"] = m["length_ratio"] / m["coverage_ratio"] if m["coverage_ratio"] > 0 else float("inf")
    return m
