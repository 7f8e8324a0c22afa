"""A raster that rejects segments leaving a polygon before the exact test: a quick, exact "no".

The raster marks the pixels that lie wholly outside the polygon; each segment is sampled along
its length, coarse to fine. The visibility graph asks whether hundreds of thousands of segments
lie in the area, and GEOS's prepared ``covers`` costs microseconds a segment on a polygon of
hundreds of holes. A segment with a point in a pixel that is wholly outside cannot lie in the
polygon, so such segments need no exact test; the others, and every free one, still get it.
"Wholly outside": no pixel within two of it is filled (OpenCV fills a pixel by its centre) or
crossed by a ring (so a free sliver thinner than a pixel still counts); a wall thinner than five
pixels is left to the exact test, never a false "no".
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Polygon

#: pixels along the raster's longer side (memory: its square, one byte a pixel)
RASTER_SIDE = 4096
#: samples along a segment at each level, finest last (a level only sees the survivors; three
#: levels reject nearly all that finer sampling would)
LEVELS = (4, 16, 64)


class OutsideRaster:
    """The pixels wholly outside ``polygon`` (a polygon with holes), for :meth:`blocked`."""

    def __init__(self, polygon: Polygon, side: int = RASTER_SIDE) -> None:
        import cv2

        x0, y0, x1, y1 = polygon.bounds
        self.res = max(x1 - x0, y1 - y0, 1e-9) / (side - 8)
        self.origin = np.array([x0 - 4 * self.res, y0 - 4 * self.res])
        w = int(math.ceil((x1 - x0) / self.res)) + 8
        h = int(math.ceil((y1 - y0) / self.res)) + 8
        inside = np.zeros((h, w), dtype=np.uint8)
        shift = 8  # sub-pixel bits of cv2's fixed-point vertices

        def ring_px(ring) -> np.ndarray:
            q = (np.asarray(ring.coords)[:, :2] - self.origin) / self.res - 0.5
            return np.round(q * (1 << shift)).astype(np.int32)

        rings = [ring_px(polygon.exterior)] + [ring_px(r) for r in polygon.interiors]
        cv2.fillPoly(inside, rings[:1], 1, lineType=cv2.LINE_8, shift=shift)
        if len(rings) > 1:
            cv2.fillPoly(inside, rings[1:], 0, lineType=cv2.LINE_8, shift=shift)
        # every pixel a ring passes through counts as inside too: a free sliver thinner than a
        # pixel covers no pixel centre, but its rings pass through the pixels it crosses
        cv2.polylines(inside, rings, True, 1, lineType=cv2.LINE_4, shift=shift)
        # then two pixels of margin for the rasterisation's rounding
        outside = (inside == 0).astype(np.uint8)
        self.outside = cv2.erode(outside, np.ones((5, 5), np.uint8), borderValue=1).astype(bool)
        self.shape = self.outside.shape
        self.flat = self.outside.ravel()

    def _hit(self, pts: np.ndarray) -> np.ndarray:
        """Which points lie in a wholly outside pixel (off the raster: its border pixels, which
        lie beyond the polygon's box and are outside)."""
        h, w = self.shape
        i = np.clip(((pts[..., 0] - self.origin[0]) / self.res).astype(np.int64), 0, w - 1)
        j = np.clip(((pts[..., 1] - self.origin[1]) / self.res).astype(np.int64), 0, h - 1)
        return self.flat[j * w + i]

    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """For segments a[i]-b[i]: True where a point of it lies wholly outside the polygon."""
        out = np.zeros(len(a), dtype=bool)
        alive = np.arange(len(a))
        length = np.hypot(*(b - a).T)
        for k in LEVELS:
            if not len(alive):
                break
            t = (np.arange(k) + 0.5) / k
            pts = a[alive, None, :] + t[None, :, None] * (b[alive] - a[alive])[:, None, :]
            hit = self._hit(pts).any(axis=1)
            out[alive[hit]] = True
            alive = alive[~hit]
            # a segment whose samples are already closer than a pixel has nothing more to show
            alive = alive[length[alive] / k > self.res]
        return out
