"""Occupancy grids: log-odds cells, ROS map_server import/export (PGM/PNG + YAML)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from covplan.errors import MissionError
from covplan.outputs import atomic_write_bytes

FREE, UNKNOWN, OCCUPIED = 0, 1, 2
_LOGODDS_MAX = 10.0


@dataclass
class OccupancyGrid:
    """A 2D occupancy grid.

    ``log_odds[iy, ix]`` is the log-odds of cell (ix, iy); row 0 is the lowest y (unlike the ROS
    image, whose first row is the top). ``origin`` is the world position of the lower-left corner
    of cell (0, 0), ``resolution`` the cell side in metres. A cell never observed has log-odds 0.
    """

    log_odds: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196

    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape  # type: ignore[return-value]

    def probabilities(self) -> np.ndarray:
        return 1.0 - 1.0 / (1.0 + np.exp(np.clip(self.log_odds, -50, 50)))

    def states(self) -> np.ndarray:
        """FREE / UNKNOWN / OCCUPIED per cell, by the grid's thresholds (map_server trinary).

        Compared in log-odds (p > t <=> l > logit(t)): no exponential over the whole grid.
        """
        lo = self.log_odds
        out = np.full(lo.shape, UNKNOWN, dtype=np.uint8)
        out[lo > np.log(self.occupied_thresh / (1.0 - self.occupied_thresh))] = OCCUPIED
        out[lo < np.log(self.free_thresh / (1.0 - self.free_thresh))] = FREE
        return out

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Integer (ix, iy) of world points (n, 2); may fall outside the grid."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.floor((xy - np.asarray(self.origin)) / self.resolution).astype(np.int64)

    def in_grid(self, cells: np.ndarray) -> np.ndarray:
        """Which integer (ix, iy) cells (any leading shape, last axis 2) lie on the grid."""
        h, w = self.shape
        return (cells[..., 0] >= 0) & (cells[..., 0] < w) & (cells[..., 1] >= 0) & (cells[..., 1] < h)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World x (w,) and y (h,) of the cell centres."""
        h, w = self.shape
        xs = self.origin[0] + (np.arange(w) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(h) + 0.5) * self.resolution
        return xs, ys

    def to_image(self) -> np.ndarray:
        """The ROS image (top row = highest y): 0 occupied, 254 free, 205 unknown."""
        st = self.states()
        img = np.full(st.shape, 205, dtype=np.uint8)
        img[st == FREE] = 254
        img[st == OCCUPIED] = 0
        return np.flipud(img)

    def save_ros(self, yaml_path: str | Path) -> Path:
        """Write ``<stem>.pgm`` and ``<stem>.yaml`` in the map_server format; returns the YAML path."""
        yaml_path = Path(yaml_path).with_suffix(".yaml")
        pgm_path = yaml_path.with_suffix(".pgm")
        img = self.to_image()
        header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii")
        atomic_write_bytes(pgm_path, header + img.tobytes())
        meta = {
            "image": pgm_path.name,
            "resolution": float(self.resolution),
            "origin": [float(self.origin[0]), float(self.origin[1]), 0.0],
            "negate": 0,
            "occupied_thresh": float(self.occupied_thresh),
            "free_thresh": float(self.free_thresh),
            "mode": "trinary",
        }
        atomic_write_bytes(yaml_path, yaml.safe_dump(meta, sort_keys=False).encode())
        return yaml_path

    @classmethod
    def load_ros(cls, yaml_path: str | Path) -> OccupancyGrid:
        """Read a map_server map the way map_server does (trinary; ``negate`` honoured)."""
        yaml_path = Path(yaml_path)
        try:
            meta = yaml.safe_load(yaml_path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise MissionError(f"cannot read the map YAML: {exc}", file=yaml_path) from None
        if not isinstance(meta, dict):
            raise MissionError("a map YAML must be a mapping", file=yaml_path)
        for key in ("image", "resolution", "origin"):
            if key not in meta:
                raise MissionError(f"the map YAML lacks '{key}'", file=yaml_path, field=key)
        image_path = Path(meta["image"])
        if not image_path.is_absolute():
            image_path = yaml_path.parent / image_path
        try:
            from PIL import Image

            with Image.open(image_path) as im:
                arr = np.asarray(im.convert("L") if im.mode not in ("L", "I", "I;16") else im, dtype=float)
                if im.mode in ("RGB", "RGBA"):
                    arr = np.asarray(im.convert("RGB"), dtype=float).mean(axis=2)
        except OSError as exc:
            raise MissionError(f"cannot read the map image {image_path}: {exc}", file=yaml_path, field="image") from None
        if arr.max(initial=0) > 255:
            arr = arr * 255.0 / arr.max()
        negate = int(meta.get("negate", 0))
        p = arr / 255.0 if negate else (255.0 - arr) / 255.0
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
        lo = np.zeros(p.shape)
        lo[p > occ_t] = _LOGODDS_MAX
        lo[p < free_t] = -_LOGODDS_MAX
        origin = meta["origin"]
        return cls(np.flipud(lo).copy(), float(meta["resolution"]), (float(origin[0]), float(origin[1])), occ_t, free_t)


def _drop_small(mask: np.ndarray, min_cells: int) -> np.ndarray:
    """``mask`` without its 8-connected blobs of fewer than ``min_cells`` cells, and with its
    holes (4-connected, not touching the border) of fewer than ``min_cells`` cells filled."""
    from scipy import ndimage

    labels, n = ndimage.label(mask, structure=np.ones((3, 3)))
    if n:
        sizes = np.bincount(labels.ravel())
        small = sizes < min_cells
        small[0] = False
        mask = mask & ~small[labels]
    holes, n = ndimage.label(~mask)
    if n:
        sizes = np.bincount(holes.ravel())
        small = sizes < min_cells
        small[0] = False
        border = np.unique(np.concatenate([holes[0], holes[-1], holes[:, 0], holes[:, -1]]))
        small[border] = False
        mask = mask | small[holes]
    return mask


def mask_to_polygons(mask: np.ndarray, origin: tuple[float, float], resolution: float, min_cells: int = 1):
    """Polygons (with holes) tracing the True cells of ``mask`` (row 0 = lowest y).

    OpenCV traces the boundary through cell centres; the result is grown by half a cell (mitre
    joins) so it follows the cells' outer edges (one-cell-wide blobs included). Blobs and holes of
    fewer than ``min_cells`` cells are left out. Returns a shapely (Multi)Polygon.
    """
    import cv2
    import shapely
    from shapely.geometry import LineString, MultiPoint, Polygon

    mask = np.asarray(mask, dtype=bool)
    if min_cells > 1:
        mask = _drop_small(mask, min_cells)
    m = np.pad(mask.astype(np.uint8), 1)
    contours, hierarchy = cv2.findContours(m, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return Polygon()
    hierarchy = hierarchy[0]
    off = np.array(origin) + (0.5 - 1.0) * resolution  # cell centre, undoing the padding

    def ring(c: np.ndarray) -> np.ndarray:
        return c.reshape(-1, 2).astype(float) * resolution + off

    half = resolution / 2
    shells, holes_of = [], []
    for i, c in enumerate(contours):
        if hierarchy[i][3] != -1:
            continue
        holes = []
        ch = hierarchy[i][2]
        while ch != -1:
            if len(contours[ch]) >= 3 and cv2.contourArea(contours[ch]) > 0:
                holes.append(ring(contours[ch]))
            ch = hierarchy[ch][0]
        pts = ring(c)
        if len(pts) < 3 or cv2.contourArea(c) == 0:  # a single cell or a one-cell-wide line
            thin = MultiPoint(pts) if len(pts) < 2 else LineString(pts)
            shells.append(thin.buffer(half, cap_style="square", join_style="mitre"))
            continue
        shells.append(Polygon(pts))
        holes_of.append((len(shells) - 1, holes))
    if not shells:
        return Polygon()
    arr = np.array(shells, dtype=object)
    fixed = shapely.make_valid(arr)
    grown = shapely.buffer(fixed, half, join_style="mitre", mitre_limit=2.0)
    all_holes = [(k, h) for k, hs in holes_of for h in hs]
    if all_holes:
        hpolys = shapely.make_valid(np.array([Polygon(h) for _, h in all_holes], dtype=object))
        shrunk = shapely.buffer(hpolys, -half, join_style="mitre", mitre_limit=2.0)
        by_shell: dict[int, list] = {}
        for (k, _), g in zip(all_holes, shrunk, strict=True):
            if not g.is_empty:
                by_shell.setdefault(k, []).append(g)
        for k, gs in by_shell.items():
            grown[k] = grown[k].difference(shapely.union_all(gs))
    return shapely.union_all(grown)
