"""Occupancy grids: log-odds cells, ROS map_server import/export (PGM/PNG + YAML)."""

from __future__ import annotations

from dataclasses import dataclass, field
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
        """Read a map_server map the way map_server does (:func:`read_map_yaml`, :func:`load_map`).

        A grid has no rotation: a map whose origin has a yaw is refused here (the area loader
        honours it, planning in the map's axes and writing the outputs in the world frame).
        """
        meta = read_map_yaml(yaml_path)
        if meta.yaw != 0.0:
            raise MissionError(f"the map's origin has a yaw of {meta.yaw:g} rad, and an occupancy grid here has "
                               "no rotation: use the map as a mission area (its yaw is honoured there), or "
                               "rotate the image and set the yaw to 0", file=meta.yaml_path, line=meta.line("origin"),
                               field="origin")
        return load_map(meta)


MAP_MODES = ("trinary", "scale", "raw")


@dataclass(frozen=True)
class MapYaml:
    """A map_server map's YAML, checked: the image, the pose of its lower-left pixel (x, y, yaw:
    counter-clockwise), how pixels read (``mode``, ``negate``, the thresholds)."""

    yaml_path: Path
    image: Path
    resolution: float
    origin: tuple[float, float]
    yaw: float
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str
    lines: dict = field(default_factory=dict, compare=False, repr=False)

    def line(self, key: str) -> int | None:
        return self.lines.get((key,))


def read_map_yaml(yaml_path: str | Path) -> MapYaml:
    """Read and check a map_server YAML; an error names the file, the line and the field."""
    from covplan.mission import read_yaml

    yaml_path = Path(yaml_path)
    meta, lines = read_yaml(yaml_path)
    if not isinstance(meta, dict):
        raise MissionError("a map YAML must be a mapping", file=yaml_path, line=1)

    def fail(key: str, msg: str):
        raise MissionError(msg, file=yaml_path, line=lines.get((key,)), field=key)

    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MissionError(f"the map YAML lacks '{key}'", file=yaml_path, field=key)
    if not isinstance(meta["image"], str) or not meta["image"]:
        fail("image", "'image' must name the image file")
    res = meta["resolution"]
    if isinstance(res, bool) or not isinstance(res, int | float) or not res > 0:
        fail("resolution", f"'resolution' must be a positive number of metres per pixel, not {res!r}")
    origin = meta["origin"]
    if (not isinstance(origin, list) or len(origin) not in (2, 3)
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin)):
        fail("origin", f"'origin' must be [x, y, yaw] (metres, metres, radians), not {origin!r}")
    yaw = float(origin[2]) if len(origin) == 3 else 0.0
    if not all(np.isfinite(v) for v in (*origin[:2], yaw)):
        fail("origin", f"'origin' must be finite, not {origin!r}")
    mode = meta.get("mode", "trinary")
    if not isinstance(mode, str) or mode.lower() not in MAP_MODES:
        fail("mode", f"unknown map mode {mode!r} (map_server knows {', '.join(MAP_MODES)}; trinary is the default)")
    mode = mode.lower()
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        fail("negate", f"'negate' must be 0 or 1, not {negate!r}")
    thresh = {}
    for key, default in (("occupied_thresh", 0.65), ("free_thresh", 0.196)):
        v = meta.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
            fail(key, f"'{key}' must be a probability in [0, 1], not {v!r}")
        thresh[key] = float(v)
    if thresh["free_thresh"] >= thresh["occupied_thresh"]:
        fail("free_thresh", f"'free_thresh' ({thresh['free_thresh']:g}) must be below 'occupied_thresh' "
                            f"({thresh['occupied_thresh']:g})")
    if mode == "raw" and negate:
        fail("negate", "'negate: 1' with 'mode: raw' is read differently by ROS 1 map_server (negated) and "
                       "Nav2 (ignored); write the raw values un-negated and set negate: 0")
    image = Path(meta["image"])
    if not image.is_absolute():
        image = yaml_path.parent / image
    return MapYaml(yaml_path, image, float(res), (float(origin[0]), float(origin[1])), yaw, bool(negate),
                   thresh["occupied_thresh"], thresh["free_thresh"], mode, lines)


def _read_pixels(meta: MapYaml) -> tuple[np.ndarray, np.ndarray | None]:
    """The image's shade (mean of its colour channels, 0 black .. 1 white) and its opacity
    (0 .. 1, None without an alpha channel), top row first."""
    from PIL import Image

    try:
        with Image.open(meta.image) as im:
            im.load()
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I"):
                arr = np.asarray(im, dtype=float)
                return arr / (65535.0 if mode != "I" or arr.max(initial=0) > 255 else 255.0), None
            if mode == "F":
                arr = np.asarray(im, dtype=float)
                return arr / max(float(arr.max(initial=0)), 1.0) if arr.max(initial=0) > 1 else arr, None
            has_alpha = mode in ("RGBA", "LA", "PA") or (mode == "P" and "transparency" in im.info)
            rgba = np.asarray(im.convert("RGBA"), dtype=float) / 255.0
    except OSError as exc:
        raise MissionError(f"cannot read the map image {meta.image}: {exc}", file=meta.yaml_path,
                           line=meta.line("image"), field="image") from None
    return rgba[..., :3].mean(axis=2), (rgba[..., 3] if has_alpha else None)


def load_map(meta: MapYaml) -> OccupancyGrid:
    """The occupancy grid of a checked map YAML, pixels read as map_server (Nav2) reads them.

    ``occ`` = 1 - shade (``negate``: shade). trinary: occupied above ``occupied_thresh``, free
    below ``free_thresh``, unknown between (colour channels averaged, alpha ignored, as the map
    format documents). scale: the same, but a pixel not fully opaque is unknown and the values
    between the thresholds keep their probability (unknown to the planner). raw: the pixel value
    itself is the occupancy in percent (0 free .. 100 occupied, above 100 unknown), classified by
    the thresholds. The grid's origin is the map's (x, y); its yaw is the caller's to apply.
    """
    shade, alpha = _read_pixels(meta)
    occ_t, free_t = meta.occupied_thresh, meta.free_thresh
    lo = np.zeros(shade.shape)
    if meta.mode == "raw":
        value = np.round(shade * 255.0)
        known = value <= 100
        p = np.clip(value / 100.0, 1e-12, 1 - 1e-12)
        lo[known] = np.clip(np.log(p / (1 - p)), -_LOGODDS_MAX, _LOGODDS_MAX)[known]
        lo[known & (p > occ_t)] = _LOGODDS_MAX
        lo[known & (p < free_t)] = -_LOGODDS_MAX
    else:
        occ = shade if meta.negate else 1.0 - shade
        if meta.mode == "scale":
            p = np.clip(occ, 1e-12, 1 - 1e-12)
            lo = np.log(p / (1 - p))
        lo[occ > occ_t] = _LOGODDS_MAX
        lo[occ < free_t] = -_LOGODDS_MAX
        if meta.mode == "scale" and alpha is not None:
            opaque = alpha >= 1.0
            lo[~opaque] = 0.0
    if meta.mode == "scale":  # between the thresholds: unknown to the grid's states()
        between = (lo < _LOGODDS_MAX) & (lo > -_LOGODDS_MAX)
        lo[between] = np.clip(lo[between], np.log(free_t / (1 - free_t)), np.log(occ_t / (1 - occ_t)))
    return OccupancyGrid(np.flipud(lo).copy(), meta.resolution, meta.origin, occ_t, free_t)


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
