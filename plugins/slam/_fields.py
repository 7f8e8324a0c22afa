"""Likelihood fields over a window of one or more maps: distances to, or the nearest of, occupied cells."""

from __future__ import annotations

import cv2
import numpy as np


class DistanceField:
    """Distance fields (metres to the nearest occupied cell) of one or more maps on one window."""

    def __init__(self, dist_cells: np.ndarray, origin: np.ndarray, res: float, far: float = 10.0) -> None:
        self.dist = dist_cells.reshape(-1)
        self.n, self.h, self.w = dist_cells.shape
        self.origin = np.asarray(origin, dtype=float)
        self.res = res
        self.far = far

    def lookup(self, x: np.ndarray, pts: np.ndarray, fidx: np.ndarray, sided: bool = True) -> np.ndarray:
        """Distances (m) of robot-frame ``pts`` (n, m, 2) seen from poses ``x`` (n, k, 3) in the
        fields ``fidx`` (n,): (n, k, m). Points outside the window are ``far`` (``sided``: no
        side test here, accepted for :class:`NearestPointField`'s signature)."""
        c, s = np.cos(x[..., 2])[..., None], np.sin(x[..., 2])[..., None]
        px, py = pts[:, None, :, 0], pts[:, None, :, 1]
        ix = np.floor((x[..., 0, None] + c * px - s * py - self.origin[0]) / self.res).astype(np.int64)
        iy = np.floor((x[..., 1, None] + s * px + c * py - self.origin[1]) / self.res).astype(np.int64)
        inside = (ix >= 0) & (ix < self.w) & (iy >= 0) & (iy < self.h)
        flat = (fidx[:, None, None] * self.h + np.clip(iy, 0, self.h - 1)) * self.w + np.clip(ix, 0, self.w - 1)
        d = self.dist[flat] * self.res
        return np.where(inside, d, self.far)


def distance_fields(maps: np.ndarray, threads: int = 2) -> np.ndarray:
    """Per-map distance (cells) to the nearest occupied (log-odds > 0) cell; (n, H, W) float32."""
    out = np.empty(maps.shape, dtype=np.float32)

    def one(i: int) -> None:
        out[i] = cv2.distanceTransform((maps[i] <= 0.0).astype(np.uint8), cv2.DIST_L2, 5)

    if threads > 1 and len(maps) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(threads) as ex:  # cv2 releases the GIL
            list(ex.map(one, range(len(maps))))
    else:
        for i in range(len(maps)):
            one(i)
    return out


class NearestPointField:
    """Sub-cell likelihood field: for every cell of one or more maps on one window, the point
    (cell units, window frame) of its nearest occupied cell, the mean of the returns that cell
    received (GMapping's cell mean) or its centre. A lookup measures from the endpoint itself to
    that point, so neither the endpoint nor the wall is rounded to a cell centre: a wall on a cell
    boundary, hit on both sides of it, reads where it is instead of half a cell off."""

    def __init__(self, near: np.ndarray, origin: np.ndarray, res: float, far: float = 10.0, sided: bool = True,
                 along: float | None = None) -> None:
        """``near`` (n, H, W, 4 or 2): x and y of the nearest occupied point (``FAR_POINT`` where a
        map has none) and the direction a beam reaching it from its proper side travels along (the
        mean direction of the beams that hit it, or :func:`free_sides`; zero: any side). ``sided``
        False: the directions are all zero, so only x and y are kept and looked up."""
        self.n, self.h, self.w, c = near.shape
        self.sided = sided
        if sided and c < 4:
            raise ValueError("a sided field needs the beam directions (4 columns)")
        self.cols = 4 if sided else 2
        # each cell's columns as one opaque item: a lookup is one 1-D take, much faster than
        # gathering rows of a 2-D array; the bytes (so the values) are unchanged
        near = np.ascontiguousarray(near[..., : self.cols], dtype=np.float32)
        self.packed = near.view(f"V{4 * self.cols}").reshape(-1)
        self.origin = np.asarray(origin, dtype=float)
        self.res = res
        self.far = far
        self.along = along

    def lookup(self, x: np.ndarray, pts: np.ndarray, fidx: np.ndarray, sided: bool = True) -> np.ndarray:
        """As :meth:`DistanceField.lookup`: (n, k, m) distances in metres, ``far`` outside and
        (``sided``, unless ``sided=False`` is passed) where the beam reaches the nearest occupied
        cell from its other side (the beam's direction against the cell's): the far face of a
        thick wall never matches its near face."""
        inv = 1.0 / self.res
        c = (np.cos(x[..., 2]) * inv).astype(np.float32)[..., None]
        s = (np.sin(x[..., 2]) * inv).astype(np.float32)[..., None]
        ox = ((x[..., 0] - self.origin[0]) * inv).astype(np.float32)[..., None]
        oy = ((x[..., 1] - self.origin[1]) * inv).astype(np.float32)[..., None]
        p32 = pts.astype(np.float32, copy=False)
        px = np.ascontiguousarray(p32[..., 0])[:, None, :]
        py = np.ascontiguousarray(p32[..., 1])[:, None, :]
        # fx = ox + c px - s py, fy = oy + s px + c py, evaluated in that order, in place
        fx = c * px
        fx += ox
        fx -= s * py
        fy = s * px
        fy += oy
        fy += c * py
        ix, iy = fx.astype(np.int64), fy.astype(np.int64)  # truncation: floor where inside
        inside = fx >= 0
        inside &= ix < self.w
        inside &= fy >= 0
        inside &= iy < self.h
        np.clip(ix, 0, self.w - 1, out=ix)
        np.clip(iy, 0, self.h - 1, out=iy)
        iy += fidx[:, None, None] * self.h  # the flat cell index, in iy
        iy *= self.w
        iy += ix
        q = self.packed.take(iy).view(np.float32).reshape(*iy.shape, self.cols)
        if self.sided and sided:
            inside &= (fx - ox) * q[..., 2] + (fy - oy) * q[..., 3] >= 0.0
        fx -= q[..., 0]
        fy -= q[..., 1]
        if self.along is not None:
            # the wall through the cell's mean return, across its side direction: only what lies
            # beyond ``along`` cells along it counts, so the grid's spacing of the mean returns
            # along a wall does not add to the distance (a cell without a side: the point)
            nx, ny = q[..., 2], q[..., 3]
            norm = np.sqrt(nx * nx + ny * ny)
            np.maximum(norm, np.float32(1e-12), out=norm)
            da = (fy * nx - fx * ny) / norm
            fx *= fx
            fy *= fy
            fx += fy
            fx -= da * da
            np.abs(da, out=da)
            da -= np.float32(self.along)
            np.maximum(da, 0.0, out=da)
            da *= da
            fx += da
            np.maximum(fx, 0.0, out=fx)
        else:
            fx *= fx
            fy *= fy
            fx += fy
        d = np.sqrt(fx, out=fx)
        d *= np.float32(self.res)
        np.minimum(d, self.far, out=d)
        d[~inside] = self.far
        return d


FAR_POINT = 1e6  # the nearest occupied point of a map with none


def nearest_points(occupied: np.ndarray, sums: np.ndarray | None, threads: int = 2) -> np.ndarray:
    """(n, H, W, 4) float32 for :class:`NearestPointField` (2 columns, x and y, when ``sums`` has
    no directions): per cell, the mean return of the nearest cell flagged in ``occupied`` (n, H, W)
    and its mean beam direction, from ``sums`` (n, 5, H, W: the number of returns, the sums of
    their x and y within the cell, cell units, and of their beam directions; 3 layers: any
    direction; ``None``: cell centres, any direction)."""
    pi, iy, ix = nonzero3(occupied)
    vals = None if sums is None else sums.transpose(0, 2, 3, 1)[pi, iy, ix]
    return points_field(occupied, pi, iy, ix, vals, threads)


def nonzero3(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 3-D array (same order), from the flat indices: several times faster."""
    _, h, w = a.shape
    pi, rest = np.divmod(np.flatnonzero(a), h * w)
    return (pi, *np.divmod(rest, w))


def _cell_points(iy: np.ndarray, ix: np.ndarray, vals: np.ndarray | None,
                 sides: np.ndarray | None = None) -> np.ndarray:
    """(k, 2 or 4) float32 columns of occupied cells (``ix``, ``iy``): the mean return (cell
    units) from ``vals`` (k, 3 or 5: returns, sums of x and y, of the beam directions) or the cell
    centre (``vals`` None), then the cell's side directions: ``sides`` (k, 2) if given, else the
    beam direction sums when ``vals`` has them."""
    if vals is None:
        cols = [ix + 0.5, iy + 0.5]
    else:
        cnt = np.maximum(vals[:, 0], 1.0)
        cols = [ix + vals[:, 1] / cnt, iy + vals[:, 2] / cnt]
    if sides is not None:
        cols += [sides[:, 0], sides[:, 1]]
    elif vals is not None and vals.shape[1] >= 5:
        cols += [vals[:, 3], vals[:, 4]]
    return np.column_stack(cols).astype(np.float32)


SIDE_REACH = 3  # cells: an occupied cell's free side is read in the (2 r + 1)^2 square around it


def free_sides(free: np.ndarray, pi: np.ndarray, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
    """(k, 2) float32 (x, y) per cell (``pi``, ``iy``, ``ix``) of maps ``free`` (n, H, W bool,
    observed free): the way a beam travels when it reaches the cell from its free side. In the
    square of ``SIDE_REACH`` cells around the cell, the free cells of its west half minus those of
    its east half, and of its south half minus its north half (integral images: four box sums).
    It does not depend on the beams' angles (a wall first seen grazing still has its free side
    across it), and the free gaps grazing rays leave in a wall's band of returns barely tip it;
    zero where the cell is free on both sides or none (it then matches any beam). Cells beyond
    the window are not free."""
    n, h, w = free.shape
    r = SIDE_REACH
    hh, ww = h + 2 * r + 1, w + 2 * r + 1
    acc = np.zeros((n, hh, ww), dtype=np.int32)  # acc[:, y, x]: free cells above and left of (y, x)
    pad = np.zeros((h + 2 * r, w + 2 * r), dtype=np.uint8)
    for i in range(n):
        pad[r:-r, r:-r] = free[i]
        cv2.integral(pad, acc[i], sdepth=cv2.CV_32S)
    flat = acc.reshape(-1)
    base = (pi * hh + iy + r) * ww + ix + r  # (y, x) of the padded map

    def at(dy: int, dx: int) -> np.ndarray:
        return flat.take(base + (dy * ww + dx))

    lo, hi = -r, r + 1  # rows / columns [y - r, y + r]
    top, bot = at(lo, lo), at(hi, lo)
    west = at(hi, 0) - at(lo, 0) - bot + top
    east = at(hi, hi) - at(lo, hi) - at(hi, 1) + at(lo, 1)
    south = at(0, hi) - at(lo, hi) - at(0, lo) + top
    north = at(hi, hi) - at(1, hi) - bot + at(1, lo)
    return np.column_stack((west - east, south - north)).astype(np.float32)


def points_field(occupied: np.ndarray, pi: np.ndarray, iy: np.ndarray, ix: np.ndarray,
                 vals: np.ndarray | None, threads: int = 2, sides: np.ndarray | None = None) -> np.ndarray:
    """:func:`nearest_points` from the occupied cells (``pi``, ``iy``, ``ix``: ``np.nonzero`` of
    ``occupied``, raster order per map), their channel values ``vals`` (k, 3 or 5, or None) and
    side directions ``sides`` (k, 2, or None: from ``vals``).
    ``cv2.distanceTransformWithLabels`` finds the nearest cell (its pixel labels number the zero
    pixels in raster order); each cell's columns are then taken as one opaque item."""
    n, h, w = occupied.shape
    pts = _cell_points(iy, ix, vals, sides)
    c = pts.shape[1]
    item = f"V{4 * c}"
    out = np.empty((n, h, w, c), dtype=np.float32)
    packed = out.view(item)[..., 0]  # (n, H, W) view of out
    src = pts.view(item)[:, 0]
    empty = np.array([FAR_POINT, FAR_POINT, 0.0, 0.0][:c], dtype=np.float32).view(item)
    stop = np.cumsum(np.bincount(pi, minlength=n))
    inv = (~occupied).view(np.uint8)  # 1 where free: cv2 measures to the zero pixels

    def one(i: int) -> None:
        a, b = (stop[i - 1] if i else 0), stop[i]
        if a == b:
            packed[i] = empty[0]
            return
        _, lab = cv2.distanceTransformWithLabels(
            np.ascontiguousarray(inv[i]), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
        )
        # labels count from 1: item 0 is a placeholder; every label is valid, so "clip" only
        # spares take its buffered (much slower) path
        np.take(np.concatenate((empty, src[a:b])), lab, out=packed[i], mode="clip")

    if threads > 1 and n > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(threads) as ex:  # cv2 releases the GIL
            list(ex.map(one, range(n)))
    else:
        for i in range(n):
            one(i)
    return out
