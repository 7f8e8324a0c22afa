"""Plan metrics: lengths, turns, coverage of the swath, spill outside the area."""

from __future__ import annotations

import numpy as np
from shapely.geometry import LineString, Point, Polygon

from covplan.geometry import heading_changes, polyline_length
from covplan.types import Plan


def swath(path: np.ndarray, width: float):
    """The area swept by a path: the polyline buffered by half the width, flat caps."""
    if len(path) < 2:
        return Point(path[0]).buffer(width / 2.0)
    return LineString(path).buffer(width / 2.0, cap_style="flat")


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
    reversals = sum(max(0, len(plan.patterns[v.cell].lines) - 1) for v in plan.visits)
    path = plan.path
    area = plan.area
    lower = area.area / spacing
    total = polyline_length(path)
    m = {
        "path_length_m": total,
        "sweep_length_m": lengths["sweep"],
        "turn_length_m": lengths["turn"],
        "transit_length_m": lengths["transit"],
        "turns": float(reversals + transit_turns),
        "n_cells": float(len(plan.cells)),
        "n_vertices": float(len(area.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in area.interiors)),
        "n_holes": float(len(area.interiors)),
        "area_m2": area.area,
        "lower_bound_length_m": lower,
        "length_ratio": total / lower if lower > 0 else float("nan"),
    }
    m.update(coverage_figures(path, area, width))
    m["efficiency"] = m["length_ratio"] / m["coverage_ratio"] if m["coverage_ratio"] > 0 else float("inf")
    return m
