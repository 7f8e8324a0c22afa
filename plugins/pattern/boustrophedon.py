"""Boustrophedon sweep pattern in each cell's Minimum-Sum-of-Altitudes direction."""

from __future__ import annotations

import math

import numpy as np
import shapely
from pydantic import Field
from shapely.geometry import LineString, Polygon

from covplan.geometry import msa_direction, rotate_points
from covplan.interfaces import Options, PatternPlanner
from covplan.types import CellPattern


class BoustrophedonParams(Options):
    angle_deg: float | None = Field(
        None, description="fixed sweep direction in degrees; default: each cell's MSA direction"
    )
    spurs: bool = Field(True, description="sweep the corners at wall-side line ends with short spurs")
    spur_fraction: float = Field(0.5, ge=0, le=1, description="spur length as a fraction of the spacing")
    overlap_edges: float = Field(
        0.25, ge=0, le=2, description="lines run this many swath widths past edges shared with other cells"
    )


def line_spans(ring: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """For a convex ring in a frame where lines are horizontal: (len(ys), 2) x-extent at each y.

    Rows where the line misses the ring are NaN. Vectorised over edges and lines.
    """
    a = ring
    b = np.roll(ring, -1, axis=0)
    y0, y1 = a[:, 1][None, :], b[:, 1][None, :]
    x0, x1 = a[:, 0][None, :], b[:, 0][None, :]
    y = ys[:, None]
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    hit = (y >= lo) & (y <= hi) & (hi > lo)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (y - y0) / (y1 - y0)
    x = np.where(hit, x0 + t * (x1 - x0), np.nan)
    # horizontal edges lying on the line contribute both end points
    flat = (np.abs(y0 - y1) <= 1e-12) & (np.abs(y - y0) <= 1e-12)
    xa = np.where(flat, np.minimum(x0, x1), np.nan)
    xb = np.where(flat, np.maximum(x0, x1), np.nan)
    allx = np.concatenate([x, xa, xb], axis=1)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.column_stack((np.nanmin(allx, axis=1), np.nanmax(allx, axis=1)))


def sweep_offsets(lo: float, hi: float, spacing: float, width: float) -> np.ndarray:
    """Line positions across [lo, hi]: outermost lines half a swath in, at most ``spacing`` apart."""
    span = hi - lo
    if span <= width + 1e-12:
        return np.array([(lo + hi) / 2.0])
    n = int(math.ceil((span - width) / spacing - 1e-9)) + 1
    return np.linspace(lo + width / 2.0, hi - width / 2.0, n)


class Boustrophedon(PatternPlanner):
    """Back-and-forth sweeps parallel to the cell's MSA edge (paper Eq. 3), spaced at most the
    sweep spacing apart, outermost lines inset by half a swath; ends trimmed half a swath short of
    walls (never of edges shared with other cells) so the swath does not spill outside the area."""

    name = "boustrophedon"
    description = "boustrophedon sweeps in each cell's Minimum-Sum-of-Altitudes direction"
    Params = BoustrophedonParams

    def __init__(self, params: BoustrophedonParams | None = None) -> None:
        super().__init__(params)
        self._inner_cache: dict | None = None

    def _angle(self, cell: Polygon) -> float:
        if self.params.angle_deg is not None:
            return math.radians(self.params.angle_deg)
        return msa_direction(cell)[1]

    def _raw_lines(self, cell: Polygon, spacing: float, width: float) -> tuple[float, np.ndarray]:
        """(angle, lines (n, 2, 2) in the world frame) clipped to the cell's hull."""
        angle = self._angle(cell)
        ring = rotate_points(np.asarray(cell.convex_hull.exterior.coords)[:-1], -angle)
        ys = sweep_offsets(ring[:, 1].min(), ring[:, 1].max(), spacing, width)
        spans = line_spans(ring, ys)
        ok = np.isfinite(spans).all(axis=1)
        ys, spans = ys[ok], spans[ok]
        local = np.stack(
            [np.column_stack((spans[:, 0], ys)), np.column_stack((spans[:, 1], ys))], axis=1
        )
        world = rotate_points(local.reshape(-1, 2), angle).reshape(-1, 2, 2)
        return angle, world

    def cost(self, cell: Polygon, spacing: float, width: float) -> float:
        """Sweep plus turn length of the pattern over the cell's hull, without spurs: O(n + lines)."""
        _, lines = self._raw_lines(cell, spacing, width)
        if len(lines) == 0:
            return 0.0
        sweep = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1).sum()
        ends = np.where((np.arange(len(lines) - 1) % 2 == 0)[:, None], lines[:-1, 1], lines[:-1, 0])
        starts = np.where((np.arange(len(lines) - 1) % 2 == 0)[:, None], lines[1:, 1], lines[1:, 0])
        return float(sweep + np.linalg.norm(starts - ends, axis=1).sum())

    #: a line may come this much (as a fraction of the inset) closer to a wall than the inset:
    #: a nearly parallel wall would otherwise drop a whole line for a millimetre
    wall_tolerance = 0.02

    def _inner(self, area: Polygon, inset: float):
        """The area shrunk by ``inset`` (prepared, cached per area and inset): where the path may run."""
        key = (id(area), inset)
        if self._inner_cache is None:
            self._inner_cache = {}
        if key not in self._inner_cache:
            if len(self._inner_cache) > 8:
                self._inner_cache.clear()
            scale = max(1.0, max(abs(c) for c in area.bounds))
            inner = area.buffer(-inset + 1e-7 * scale, join_style="mitre", mitre_limit=10.0)
            shapely.prepare(inner)
            self._inner_cache[key] = inner
        return self._inner_cache[key]

    def _clip_lines(self, raw: np.ndarray, area: Polygon, inset: float):
        """Lines clipped to the area shrunk by ``inset``; a line that misses it entirely is
        clipped with ``wall_tolerance`` slack instead (a nearly parallel wall must not drop it)."""
        lines, kept = self._clip_to(raw, self._inner(area, inset), return_index=True)
        missing = np.setdiff1d(np.arange(len(raw)), kept)
        if len(missing):
            more, idx = self._clip_to(raw[missing], self._inner(area, inset * (1 - self.wall_tolerance)),
                                      return_index=True)
            if len(more):
                kept = np.concatenate([kept, missing[idx]])
                lines = np.concatenate([lines, more]) if len(lines) else more
                order = np.argsort(kept)
                kept, lines = kept[order], lines[order]
        return lines, kept

    def pattern(
        self,
        cell: Polygon,
        spacing: float,
        width: float,
        index: int = 0,
        area: Polygon | None = None,
        clearance: float = 0.0,
    ) -> CellPattern:
        angle, raw = self._raw_lines(cell, spacing, width)
        if not cell.equals(cell.convex_hull):
            raw = self._clip_to(raw, cell)
        if area is not None and self.params.overlap_edges > 0 and len(raw):
            # run on past edges shared with other cells, so that the flat-capped swaths of two cells
            # swept at different angles leave no wedge between them (walls trim them back below)
            e = self.params.overlap_edges * width
            d = raw[:, 1] - raw[:, 0]
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            ext = np.stack([raw[:, 0] - e * d, raw[:, 1] + e * d], axis=1)
            raw = self._clip_to(ext, cell.buffer(e, join_style="mitre", mitre_limit=2.0))
        lines = raw
        spurs = None
        if area is not None and len(raw):
            # trim line ends at walls: half a swath (never less than the robot's clearance)
            inset = max(width / 2.0, clearance)
            lines, kept = self._clip_lines(raw, area, inset)
            if not len(lines) and clearance > 0:
                # a cell everywhere narrower than a swath at the walls: run where the robot fits
                inset = clearance
                lines, kept = self._clip_lines(raw, area, inset)
            inner = self._inner(area, inset * (1 - self.wall_tolerance))
            trimmed = np.linalg.norm(lines - raw[kept], axis=2) > 1e-7
            if self.params.spurs and trimmed.any():
                spurs = self._spurs(lines, trimmed, angle, spacing, inner)
        return CellPattern(index, cell, angle, [ln.copy() for ln in lines], spurs)

    @staticmethod
    def _clip_to(lines: np.ndarray, region, return_index: bool = False):
        """Each line clipped to ``region``, the longest piece kept (lines are convex-cell chords);
        lines missing the region are dropped. With ``return_index`` also the kept lines' indices."""
        if not len(lines):
            return (lines, np.zeros(0, dtype=int)) if return_index else lines
        geoms = shapely.linestrings(lines)
        clipped = shapely.intersection(geoms, region)
        out = lines.copy()
        for i, g in enumerate(clipped):
            pieces = [p for p in getattr(g, "geoms", [g]) if isinstance(p, LineString) and not p.is_empty]
            if not pieces:
                out[i] = np.nan
                continue
            best = max(pieces, key=lambda p: p.length)
            c = np.asarray(best.coords)[[0, -1]]
            if np.dot(c[1] - c[0], lines[i, 1] - lines[i, 0]) < 0:
                c = c[::-1]
            out[i] = c
        ok = np.isfinite(out).all(axis=(1, 2))
        return (out[ok], np.flatnonzero(ok)) if return_index else out[ok]

    def _spurs(self, lines: np.ndarray, trimmed: np.ndarray, angle: float, spacing: float, inner) -> np.ndarray:
        """Spur tips at the trimmed (wall-side) ends of the lines.

        The spur at end ``e`` of line ``i`` runs toward the same end of the neighbouring line, a
        ``spur_fraction`` of the way: along the wall, whatever angle the lines meet it at, so the two
        half-spurs of neighbouring lines sweep the strip the boustrophedon turn leaves out.
        Spurs leaving the inner area are shortened by halves, then dropped.
        """
        n = len(lines)
        spurs = np.full((n, 2, 2, 2), np.nan)
        f = self.params.spur_fraction
        if f <= 0 or n < 2:
            return spurs
        cand, where = [], []
        for i, e in np.argwhere(trimmed):
            for side, j in ((0, i - 1), (1, i + 1)):
                if 0 <= j < n:
                    cand.append((lines[i, e], lines[j, e]))
                    where.append((i, e, side))
        if not cand:
            return spurs
        base = np.array([c[0] for c in cand])
        toward = np.array([c[1] for c in cand])
        todo = np.ones(len(cand), dtype=bool)
        for frac in (f, f / 2, f / 4):
            if not todo.any():
                break
            tips = base + frac * (toward - base)
            segs = shapely.linestrings(np.stack([base[todo], tips[todo]], axis=1))
            ok = shapely.covers(inner, segs)
            idx = np.flatnonzero(todo)[ok]
            for k in idx:
                i, e, side = where[k]
                spurs[i, e, side] = tips[k]
            todo[idx] = False
        return spurs
