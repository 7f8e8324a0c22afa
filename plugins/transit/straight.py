"""Straight transit links: the segment, refused when it leaves the area."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from covplan.errors import PlanningError
from covplan.interfaces import Options, TransitPlanner


class StraightParams(Options):
    pass


class Straight(TransitPlanner):
    """The straight segment between two points; an error when it leaves the area."""

    name = "straight"
    description = "straight segments; fails when a link would leave the area"
    Params = StraightParams

    def prepare(self, area: Polygon, seed: int) -> None:
        super().prepare(area, seed)
        scale = max(1.0, max(abs(c) for c in area.bounds))
        self._free = area.buffer(1e-7 * scale)
        shapely.prepare(self._free)

    def link(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        seg = np.array([a, b], dtype=float)
        if not np.allclose(a, b) and not self._free.covers(LineString(seg)):
            raise PlanningError(
                f"straight transit from ({a[0]:.3f}, {a[1]:.3f}) to ({b[0]:.3f}, {b[1]:.3f}) leaves the area; "
                "use transit: {plugin: visibility}"
            )
        return seg

    def cost(self, a: np.ndarray, b: np.ndarray) -> float:
        return float(np.hypot(*(np.asarray(b) - np.asarray(a))))

    def cost_matrix(self, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
        d = np.asarray(sources)[:, None, :] - np.asarray(targets)[None, :, :]
        return np.hypot(d[..., 0], d[..., 1])
