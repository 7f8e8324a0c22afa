"""Contract checks for plugin authors: run them from your own plugin's test suite.

Each function raises ``AssertionError`` with a message saying which invariant failed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from shapely.geometry import LineString, Polygon

from covplan.geometry import is_convex, partition_mismatch
from covplan.interfaces import Decomposer, PlanContext, Stitcher, TransitPlanner
from covplan.types import CellPattern, Visit


def check_partition(area: Polygon, cells: Sequence[Polygon], rel_tol: float = 1e-9) -> None:
    """The cells' union is the area (to ``rel_tol`` of its area) and their interiors are disjoint."""
    assert cells, "no cells"
    for i, c in enumerate(cells):
        assert isinstance(c, Polygon) and c.is_valid and c.area > 0, f"cell {i} is not a valid polygon with area"
    a = area.area
    diff = partition_mismatch(area, cells, rel_tol)
    assert diff <= rel_tol * a * 10 + 1e-12, f"union differs from the area by {diff:.3g} m^2 (area {a:.6g})"
    total = sum(c.area for c in cells)
    assert abs(total - a) <= max(rel_tol * a * 10, 1e-9), f"cells sum to {total:.9g} m^2, area is {a:.9g}: overlap"


def check_decomposition(decomposer: Decomposer, area: Polygon, context: PlanContext, convex: bool = True) -> list[Polygon]:
    """Run ``decomposer`` on ``area``; check the partition and (optionally) convexity."""
    cells = decomposer.decompose(area, context)
    check_partition(area, cells)
    if convex:
        bad = [i for i, c in enumerate(cells) if not is_convex(c, tol=1e-7)]
        assert not bad, f"cells {bad[:10]} are not convex"
    return cells


def check_stitching(stitcher: Stitcher, patterns: Sequence[CellPattern], start: np.ndarray,
                    transit: TransitPlanner) -> list[Visit]:
    """Every cell visited exactly once with a valid variant."""
    visits = stitcher.stitch(patterns, start, transit)
    cells = sorted(v.cell for v in visits)
    assert cells == list(range(len(patterns))), f"cells visited {cells}, expected each of 0..{len(patterns) - 1} once"
    assert all(v.variant in (0, 1, 2, 3) for v in visits), "variants must be 0..3"
    return visits


def check_transit(transit: TransitPlanner, area: Polygon, pairs: Sequence[tuple[np.ndarray, np.ndarray]],
                  tol: float = 1e-6) -> None:
    """Every link starts and ends at its query points and lies in the area (within ``tol``)."""
    transit.prepare(area, 0)
    grown = area.buffer(tol)
    for a, b in pairs:
        p = transit.link(np.asarray(a, float), np.asarray(b, float))
        assert np.allclose(p[0], a, atol=tol) and np.allclose(p[-1], b, atol=tol), "link endpoints differ from the query"
        assert grown.covers(LineString(p)) if len(p) > 1 else True, f"link {a} -> {b} leaves the area"


def rect_pattern(index: int, x: float, y: float, w: float, h: float, n_lines: int, vertical: bool) -> CellPattern:
    """A w x h rectangle at (x, y) swept by ``n_lines`` lines along x (or y when vertical)."""
    from shapely.geometry import box

    lines = []
    for t in np.linspace(0.15, 0.85, n_lines):
        if vertical:
            lines.append(np.array([[x + t * w, y + 0.1 * h], [x + t * w, y + 0.9 * h]]))
        else:
            lines.append(np.array([[x + 0.1 * w, y + t * h], [x + 0.9 * w, y + t * h]]))
    return CellPattern(index, box(x, y, x + w, y + h), np.pi / 2 if vertical else 0.0, lines)


def rectangle_patterns(n: int, rng: np.random.Generator, pitch: float = 4.0,
                       size: tuple[float, float] = (1.5, 3.0)) -> list[CellPattern]:
    """``n`` synthetic cells for stitcher tests and benchmarks: rectangles on a jittered grid of
    ``pitch`` metres, sides drawn from ``size``, each with 1-4 sweep lines along x or y."""
    side = int(np.ceil(np.sqrt(n)))
    pats = []
    for i in range(n):
        gx, gy = divmod(i, side)
        x, y = gx * pitch + rng.uniform(0, 0.5), gy * pitch + rng.uniform(0, 0.5)
        w, h = rng.uniform(size[0], size[1], 2)
        k = int(rng.integers(1, 5))
        vertical = bool(rng.integers(0, 2))
        pats.append(rect_pattern(i, x, y, w, h, k, vertical))
    return pats


def pillar_room(n: int, seed: int) -> tuple[list[CellPattern], np.ndarray, Polygon]:
    """A stitching instance at scale: ``n`` :func:`rectangle_patterns` cells on a jittered 5 m
    grid in a room with a pillar between every 2 x 2 block (so many straight joins are blocked
    and transits bend); (patterns, start point in a corner, area oriented CCW)."""
    from shapely.geometry.polygon import orient

    rng = np.random.default_rng(seed)
    pats = rectangle_patterns(n, rng, pitch=5.0, size=(2.0, 3.5))
    side = int(np.ceil(np.sqrt(n)))
    size = side * 5.0
    pillars = [
        [(gx * 5 + 4.1, gy * 5 + 4.1), (gx * 5 + 4.1, gy * 5 + 4.9), (gx * 5 + 4.9, gy * 5 + 4.9), (gx * 5 + 4.9, gy * 5 + 4.1)]
        for gx in range(side - 1)
        for gy in range(side - 1)
    ]
    area = orient(Polygon([(-1, -1), (size, -1), (size, size), (-1, size)], pillars), 1.0)
    return pats, np.array([-0.5, -0.5]), area
