"""Regions the pattern derives from an area once: walls, inset areas, wall band, corners, grid phase.

A decomposition hands the pattern the same area for every cell; these regions cost more than a
cell's lines (a buffer of every wall), so each is built on first use and kept with the area.
"""

from __future__ import annotations

import shapely
from shapely.geometry import Polygon

from covplan_plugins.pattern.grid import grid_phase
from covplan_plugins.pattern.spurs import convex_corners


class AreaGeometry:
    """One area's derived regions (prepared shapely geometry), each built on first use."""

    def __init__(self, area: Polygon) -> None:
        self.area = area
        self._built: dict = {}

    def _memo(self, key: tuple, build):
        if key not in self._built:
            self._built[key] = build()
        return self._built[key]

    def boundary(self):
        """The area's walls (prepared)."""

        def build():
            walls = self.area.boundary
            shapely.prepare(walls)
            return walls

        return self._memo(("boundary",), build)

    def inner(self, inset: float, rounded: bool = False):
        """The area shrunk by ``inset`` (prepared): where the path may run.

        Mitred (a hole's sharp corner keeps the path up to ten insets off), or ``rounded`` (exactly
        the inset from every wall point; the shared grid: a line ending near a hole's corner has no
        turn of its own sweeping the band its early end leaves along the hole)."""

        def build():
            area = self.area
            scale = max(1.0, max(abs(c) for c in area.bounds))
            if rounded:
                inner = area.buffer(-inset + 1e-7 * scale, quad_segs=4)
            else:
                inner = area.buffer(-inset + 1e-7 * scale, join_style="mitre", mitre_limit=10.0)
            shapely.prepare(inner)
            return inner

        return self._memo(("inner", inset, rounded), build)

    def rings(self, region) -> list:
        """The boundary rings of ``region`` (one of this area's :meth:`inner` regions)."""

        def build():
            return [r for g in shapely.get_parts(region) for r in (g.exterior, *g.interiors)]

        return self._memo(("rings", id(region)), build)

    def wall_band(self, width: float):
        """The part of the area within 0.75 swath of its boundary (prepared)."""

        def build():
            band = self.area.intersection(self.area.boundary.buffer(0.75 * width))
            shapely.prepare(band)
            return band

        return self._memo(("band", width), build)

    def corners(self, inset: float, width: float, min_turn_deg: float = 0.0):
        """The area's convex corners with their deepest reachable points (:func:`convex_corners`)."""
        return self._memo(("corners", inset, width, min_turn_deg),
                          lambda: convex_corners(self.area, inset, width, min_turn_deg))

    def grid_phase(self, angle: float, width: float) -> tuple[float, float]:
        """The shared grid's first offset and offset tolerance along ``angle`` (:func:`grid_phase`)."""
        return self._memo(("grid", angle, width), lambda: grid_phase(self.area, angle, width))


class AreaCache:
    """:class:`AreaGeometry` per area object, for the last few areas. An entry holds its area, so
    a new area that reuses a freed one's id() is never served the old one's geometry."""

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self._held: dict[int, AreaGeometry] = {}

    def __call__(self, area: Polygon) -> AreaGeometry:
        held = self._held.get(id(area))
        if held is None or held.area is not area:
            if len(self._held) > self.size:
                self._held.clear()
            held = self._held[id(area)] = AreaGeometry(area)
        return held
