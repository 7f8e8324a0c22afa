"""Occupancy mapping shared by the SLAM plugins: scan geometry, ray sampling, a growable grid."""

from __future__ import annotations

import math

import numpy as np

from covplan.grid import OccupancyGrid
from covplan.types import Pose2D, Scan

LO_MIN, LO_MAX = -5.0, 5.0


def scan_beams(scan: Scan, max_urange: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The beams of a scan in the robot frame: ``(hits, hit_ranges, rays)``.

    ``hits`` (n, 2) are the endpoints of returns closer than ``max_urange``, ``hit_ranges`` their
    ranges; ``rays`` (m, 3) is (cos, sin, length) of the free part of every beam with a return:
    its range, or ``max_urange`` for a longer one. A beam with no return (NaN, zero, or at the
    sensor's maximum) says nothing: it may be a dropout in front of a wall, so it clears nothing
    (as GMapping ignores readings beyond its maxRange).
    """
    a = np.asarray(scan.angles, dtype=float)
    r = np.asarray(scan.ranges, dtype=float)
    valid = np.isfinite(r) & (r > 0) & (r < scan.max_range)
    hit = valid & (r < max_urange)
    c, s = np.cos(a), np.sin(a)
    hits = np.column_stack((r[hit] * c[hit], r[hit] * s[hit]))
    free_len = np.where(hit, r, max_urange)
    rays = np.column_stack((c, s, free_len))[valid]
    return hits, r[hit], rays


def ray_samples(rays: np.ndarray, step: float) -> np.ndarray:
    """Points (k, 2), robot frame, spaced ``step`` along each free ray, stopping ``step/2`` short
    of its end (so the endpoint cell is not cleared)."""
    length = np.maximum(rays[:, 2] - 0.5 * step, 0.0)
    n = np.ceil(length / step).astype(np.int64)
    total = int(n.sum())
    if total == 0:
        return np.zeros((0, 2))
    beam = np.repeat(np.arange(len(rays)), n)
    start = np.repeat(np.cumsum(n) - n, n)
    k = np.arange(total) - start
    d = k * step
    return np.column_stack((d * rays[beam, 0], d * rays[beam, 1]))


def transform(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Robot-frame points (k, 2) to the world at ``pose`` (x, y, theta)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        (pose[0] + c * points[:, 0] - s * points[:, 1], pose[1] + s * points[:, 0] + c * points[:, 1])
    )


class GrowingGrid:
    """A dense log-odds grid that grows (in ``chunk`` metre steps) to hold what it is given."""

    def __init__(self, resolution: float, l_occ: float = 0.9, l_free: float = -0.4, chunk: float = 10.0) -> None:
        self.res = float(resolution)
        self.l_occ, self.l_free = float(l_occ), float(l_free)
        self.chunk = max(1, int(round(chunk / self.res)))
        self.lo = np.zeros((0, 0), dtype=np.float32)
        self.ix0 = self.iy0 = 0  # global cell index of lo[0, 0]

    def _ensure(self, ixy: np.ndarray) -> None:
        lo_x, lo_y = ixy.min(axis=0)
        hi_x, hi_y = ixy.max(axis=0)
        h, w = self.lo.shape
        if w and lo_x >= self.ix0 and lo_y >= self.iy0 and hi_x < self.ix0 + w and hi_y < self.iy0 + h:
            return
        c = self.chunk
        if not w:
            nx0, ny0 = (lo_x // c) * c, (lo_y // c) * c
            nx1, ny1 = (hi_x // c + 1) * c, (hi_y // c + 1) * c
        else:
            nx0 = min(self.ix0, (lo_x // c) * c)
            ny0 = min(self.iy0, (lo_y // c) * c)
            nx1 = max(self.ix0 + w, (hi_x // c + 1) * c)
            ny1 = max(self.iy0 + h, (hi_y // c + 1) * c)
        new = np.zeros((int(ny1 - ny0), int(nx1 - nx0)), dtype=np.float32)
        if w:
            new[self.iy0 - ny0 : self.iy0 - ny0 + h, self.ix0 - nx0 : self.ix0 - nx0 + w] = self.lo
        self.lo, self.ix0, self.iy0 = new, int(nx0), int(ny0)

    def integrate(self, scan: Scan, pose: Pose2D | np.ndarray, max_urange: float) -> None:
        """Add one scan taken at ``pose``: free cells along the rays, occupied at the returns."""
        p = pose.as_array() if isinstance(pose, Pose2D) else np.asarray(pose, dtype=float)
        hits, _, rays = scan_beams(scan, max_urange)
        free = transform(ray_samples(rays, self.res), p)
        occ = transform(hits, p)
        allp = np.vstack((free, occ, p[None, :2]))
        cells = np.floor(allp / self.res).astype(np.int64)
        self._ensure(cells)
        h, w = self.lo.shape
        fc = cells[: len(free)]
        oc = cells[len(free) : len(free) + len(occ)]
        fi = (fc[:, 1] - self.iy0) * w + (fc[:, 0] - self.ix0)
        oi = (oc[:, 1] - self.iy0) * w + (oc[:, 0] - self.ix0)
        flat = self.lo.reshape(-1)
        before = flat[oi]
        flat[fi] = np.clip(flat[fi] + self.l_free, LO_MIN, LO_MAX)  # duplicates count once
        flat[oi] = np.clip(before + self.l_occ, LO_MIN, LO_MAX)

    def to_grid(self) -> OccupancyGrid:
        if not self.lo.size:
            return OccupancyGrid(np.zeros((1, 1)), self.res, (0.0, 0.0))
        return OccupancyGrid(
            self.lo.astype(float), self.res, (self.ix0 * self.res, self.iy0 * self.res)
        )


class PoseMapper:
    """Integrates scans into a :class:`GrowingGrid` each time the pose moved enough."""

    def __init__(self, resolution: float, max_urange: float, linear: float, angular: float) -> None:
        self.grid = GrowingGrid(resolution)
        self.max_urange = max_urange
        self.linear, self.angular = linear, angular
        self.last: np.ndarray | None = None

    def maybe_integrate(self, scan: Scan, pose: np.ndarray) -> bool:
        p = np.asarray(pose, dtype=float)
        if self.last is not None:
            d = p - self.last
            dth = abs((d[2] + math.pi) % (2 * math.pi) - math.pi)
            if math.hypot(d[0], d[1]) < self.linear and dth < self.angular:
                return False
        self.grid.integrate(scan, p, self.max_urange)
        self.last = p
        return True
