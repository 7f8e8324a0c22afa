"""Perimeter passes: one pass round every wall and obstacle at the pattern's inset.

The pass runs along the boundary rings of the area shrunk by the inset (exactly that far from
every wall point), so its swath sweeps the band along the walls, corners included, that spurs and
fills would otherwise reach with an out-and-back turn each. The cells' lines then end where their
swath meets the pass's.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon


def perimeter_paths(inner, keep_inside, region: Polygon | None, tolerance: float, min_length: float
                    ) -> list[np.ndarray]:
    """The pass paths ((n, 2) polylines, closed ones ending where they start): the boundary rings
    of ``inner`` (the area shrunk by the inset), each simplified by up to ``tolerance`` where the
    simplified ring stays in ``keep_inside`` (shrunk by a little less). Within ``region`` (a
    re-plan's cells) only the pieces of the rings inside it; pieces shorter than ``min_length``
    are dropped."""
    paths: list[np.ndarray] = []
    for part in shapely.get_parts(inner):
        if not isinstance(part, Polygon) or part.is_empty:
            continue
        for ring in (part.exterior, *part.interiors):
            line = LineString(ring.coords)
            if tolerance > 0:
                simple = line.simplify(tolerance, preserve_topology=True)
                if len(simple.coords) >= 4 and keep_inside.covers(simple):
                    line = simple
            pieces = [line]
            if region is not None:
                cut = line.intersection(region)
                merged = shapely.line_merge(cut) if not cut.is_empty and cut.geom_type != "LineString" else cut
                pieces = [g for g in shapely.get_parts(merged) if isinstance(g, LineString)]
            for g in pieces:
                if g.length >= min_length and len(g.coords) >= 2:
                    paths.append(np.asarray(g.coords, dtype=float))
    return paths


def pass_band(path: np.ndarray, width: float, area: Polygon) -> Polygon:
    """What a pass along ``path`` sweeps within the area (its largest piece): its cell."""
    band = LineString(path).buffer(width / 2.0, quad_segs=4, cap_style="flat").intersection(area)
    parts = [g for g in shapely.get_parts(band) if isinstance(g, Polygon) and not g.is_empty]
    if not parts:
        return Polygon()
    return max(parts, key=lambda g: g.area)
