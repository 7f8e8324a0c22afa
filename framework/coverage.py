"""The area coverage function (paper Sec. V): what the robot's swath has covered, and the gain of
candidate motions (the delta-A maximisation)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon


@dataclass
class CoverageGrid:
    """A boolean grid over the area's bounding box: ``covered`` cells swept by the swath so far.

    ``target`` marks the cells whose centres lie in the target area; ``A_cov`` is the covered
    target area in m^2, recorded with its time in ``history`` as the robot moves.
    """

    target: np.ndarray
    resolution: float
    origin: tuple[float, float]
    width: float
    covered: np.ndarray = field(init=False)
    history: list[tuple[float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.covered = np.zeros_like(self.target, dtype=bool)
        self._n_covered = 0  # covered target cells, counted as sweeps add them
        self._cell_area = self.resolution**2
        self._target_area = float(self.target.sum()) * self._cell_area

    @classmethod
    def for_area(cls, area: Polygon, width: float, resolution: float = 0.05) -> CoverageGrid:
        minx, miny, maxx, maxy = area.bounds
        pad = width
        origin = (minx - pad, miny - pad)
        w = int(math.ceil((maxx - minx + 2 * pad) / resolution))
        h = int(math.ceil((maxy - miny + 2 * pad) / resolution))
        xs = origin[0] + (np.arange(w) + 0.5) * resolution
        ys = origin[1] + (np.arange(h) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys)
        target = shapely.contains_xy(area, gx, gy)
        return cls(target, resolution, origin, width)

    @property
    def target_area(self) -> float:
        """The area to cover, m^2 (the target cells' area)."""
        return self._target_area

    @property
    def a_cov(self) -> float:
        """Covered target area, m^2."""
        return self._n_covered * self._cell_area

    @property
    def ratio(self) -> float:
        return self.a_cov / self._target_area if self._target_area > 0 else 0.0

    def _window(self, p: np.ndarray, q: np.ndarray) -> tuple[slice, slice, np.ndarray, np.ndarray]:
        r = self.width / 2.0
        lo = np.minimum(p, q) - r
        hi = np.maximum(p, q) + r
        i0 = max(0, int((lo[0] - self.origin[0]) / self.resolution))
        j0 = max(0, int((lo[1] - self.origin[1]) / self.resolution))
        i1 = min(self.target.shape[1], int((hi[0] - self.origin[0]) / self.resolution) + 1)
        j1 = min(self.target.shape[0], int((hi[1] - self.origin[1]) / self.resolution) + 1)
        xs = self.origin[0] + (np.arange(i0, i1) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(j0, j1) + 0.5) * self.resolution
        return slice(j0, j1), slice(i0, i1), xs, ys

    def swath_mask(self, p: np.ndarray, q: np.ndarray) -> tuple[tuple[slice, slice], np.ndarray]:
        """Cells within width/2 of the segment p-q (round ends), in a window of the grid."""
        sy, sx, xs, ys = self._window(p, q)
        gx, gy = np.meshgrid(xs, ys)
        d = q - p
        L2 = float(d @ d)
        if L2 == 0:
            dist2 = (gx - p[0]) ** 2 + (gy - p[1]) ** 2
        else:
            t = np.clip(((gx - p[0]) * d[0] + (gy - p[1]) * d[1]) / L2, 0.0, 1.0)
            dist2 = (gx - p[0] - t * d[0]) ** 2 + (gy - p[1] - t * d[1]) ** 2
        return (sy, sx), dist2 <= (self.width / 2.0) ** 2

    def sweep(self, p: np.ndarray, q: np.ndarray, t: float | None = None) -> float:
        """Mark the swath of a motion from p to q; returns the newly covered target area (m^2)."""
        (sy, sx), mask = self.swath_mask(np.asarray(p, float), np.asarray(q, float))
        new = mask & ~self.covered[sy, sx] & self.target[sy, sx]
        self.covered[sy, sx] |= mask
        n_new = int(new.sum())
        self._n_covered += n_new
        gain = n_new * self._cell_area
        if t is not None:
            self.history.append((t, self.a_cov))
        return gain

    def gain(self, p: np.ndarray, q: np.ndarray) -> float:
        """delta-A of a motion from p to q: target area it would newly cover (m^2), without marking."""
        (sy, sx), mask = self.swath_mask(np.asarray(p, float), np.asarray(q, float))
        return float((mask & ~self.covered[sy, sx] & self.target[sy, sx]).sum()) * self._cell_area

    def gain_with(self, p: np.ndarray, q: np.ndarray, then: tuple[np.ndarray, np.ndarray]) -> float:
        """delta-A of the motion p-q followed by the motion ``then``: target area the two swaths
        newly cover together (their overlap counted once), m^2."""
        p2, q2 = (np.asarray(v, float) for v in then)
        lo = np.minimum.reduce([p, q, p2, q2])
        hi = np.maximum.reduce([p, q, p2, q2])
        sy, sx, xs, ys = self._window(lo, hi)
        gx, gy = np.meshgrid(xs, ys)
        mask = self._near(gx, gy, np.asarray(p, float), np.asarray(q, float)) | self._near(gx, gy, p2, q2)
        return float((mask & ~self.covered[sy, sx] & self.target[sy, sx]).sum()) * self._cell_area

    def _near(self, gx: np.ndarray, gy: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        d = q - p
        L2 = float(d @ d)
        t = np.clip(((gx - p[0]) * d[0] + (gy - p[1]) * d[1]) / L2, 0.0, 1.0) if L2 > 0 else 0.0
        return (gx - p[0] - t * d[0]) ** 2 + (gy - p[1] - t * d[1]) ** 2 <= (self.width / 2.0) ** 2

    def best_offset(self, p: np.ndarray, q: np.ndarray, offsets: np.ndarray,
                    blocked=None, then: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, float]:
        """The lateral offset (m) of segment p-q that maximises delta-A, and that gain.

        Candidates are the segment shifted sideways by each of ``offsets``; ``blocked(p, q)`` may veto
        a candidate (e.g. it would leave the free space). With ``then`` (the next sweep, as planned)
        the gain counts both swaths together, so a shift that only moves the overlap into a gap
        before the next sweep gains nothing, while one that fills a gap left by a drifted previous
        sweep does. Ties keep the smallest |offset|.
        """
        d = np.asarray(q, float) - np.asarray(p, float)
        n = np.linalg.norm(d)
        if n == 0:
            return 0.0, 0.0
        normal = np.array([-d[1], d[0]]) / n
        best = (0.0, -1.0)
        for off in sorted(offsets, key=abs):
            a, b = p + off * normal, q + off * normal
            if blocked is not None and blocked(a, b):
                continue
            g = self.gain(a, b) if then is None else self.gain_with(a, b, then)
            if g > best[1] + 1e-12:
                best = (float(off), g)
        return best

    def covered_polygon(self, simplify: float | None = None):
        """The covered cells as (multi)polygon geometry, for re-planning over what is left."""
        from covplan.grid import mask_to_polygons

        geom = mask_to_polygons(self.covered & self.target, self.origin, self.resolution)
        return geom.simplify(simplify) if simplify else geom


#: the coverage a plan aims at by default: this, or the reachable share less a margin
COVERAGE_TARGET = 0.995
REACH_MARGIN = 0.005


def reachable_region(area: Polygon, width: float, clearance: float = 0.0, within=None):
    """What a swath-wide disc can reach with its centre where the path runs: the area shrunk by
    max(half the swath, the robot's radius) (and kept ``within`` a region, e.g. the piece of the
    robot's space it can drive in), grown again by half the swath, within the area. Less than the
    area where passages are narrower than that or corners sharper than the disc."""
    inset = max(0.5 * width, clearance)
    core = area.buffer(-inset, quad_segs=8)
    if within is not None and not core.is_empty:
        core = core.intersection(within)
    if core.is_empty:
        # an area narrower than that everywhere: the disc at each part's pole of inaccessibility,
        # where the robot fits there
        from shapely.ops import polylabel

        discs = []
        for part in shapely.get_parts(area):
            if not isinstance(part, Polygon) or part.is_empty:
                continue
            pole = polylabel(part, tolerance=max(1e-4 * width, 1e-9))
            if pole.distance(part.exterior) >= clearance and all(pole.distance(r) >= clearance for r in part.interiors):
                discs.append(pole.buffer(0.5 * width, quad_segs=8).intersection(part))
        return shapely.union_all(discs) if discs else core
    return core.buffer(0.5 * width, quad_segs=8).intersection(area)


def coverage_target(area: Polygon, width: float, clearance: float = 0.0, within=None) -> tuple[float, float]:
    """(reachable share, default coverage target): the target is min(:data:`COVERAGE_TARGET`,
    reachable - :data:`REACH_MARGIN`), so a plan is held to what its swath can reach."""
    if area.area <= 0:
        return 0.0, 0.0
    reach = float(reachable_region(area, width, clearance, within).area / area.area)
    return reach, max(0.0, min(COVERAGE_TARGET, reach - REACH_MARGIN))
