"""Coordinate frames: the caller's (the mission's area and start) and the planner's.

The planner works in metres near the origin. A mission's coordinates may be neither: surveyed
floor plans and fields come in UTM (x about 500 000, y about 5 000 000), where a double resolves
only about 1e-9 m, the size of the planner's geometric tolerances; and a field may come in lon/lat.

A :class:`PlanningFrame` is the one transform between the two. It is built once where the area
and the start are prepared (:func:`frame_for`), and undone once where the outputs are written:

    planning = (metric(caller) - origin) * unit

``metric`` is the identity for metric coordinates and, for a geographic CRS, a transverse Mercator
projection centred on the area (scale error (d / R)^2 / 2: 3e-7 at 5 km). ``origin`` is a round
number of kilometres near the area's lower-left corner, used only when the area lies beyond
:data:`LARGE_COORDINATE` of the origin (the subtraction is then exact, so nothing is lost);
``unit`` converts a projected CRS's unit (a US survey foot) to metres. A map whose origin has a
yaw adds a rotation into the map's own axes, so that its walls stay on the pixel grid.

The metre outputs are in the *output frame* ``metric(caller)``: the caller's own coordinates for
metric input, the local transverse Mercator for lon/lat input (stated in the files); a frame with
a CRS also gives lon/lat (WGS84, RFC 7946) through :meth:`PlanningFrame.to_lonlat`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from covplan.errors import CovplanError

#: coordinates farther than this from the origin (caller units) are planned in a translated frame
LARGE_COORDINATE = 1.0e4
#: the translation is a multiple of this (caller units): outputs subtract round numbers
ORIGIN_STEP = 1000.0
WGS84 = "EPSG:4326"


class FrameError(CovplanError):
    """A CRS that cannot be used (unknown to PROJ, or neither geographic nor projected)."""


@functools.lru_cache(maxsize=64)
def parse_crs(crs: str):
    """The pyproj CRS of an EPSG code or any string PROJ reads (raises :class:`FrameError`)."""
    try:
        from pyproj import CRS
        from pyproj.exceptions import CRSError
    except ImportError as exc:  # pragma: no cover - pyproj is a core dependency
        raise FrameError("a CRS needs the 'pyproj' package (pip install pyproj)") from exc
    try:
        parsed = CRS.from_user_input(crs)
    except CRSError as exc:
        reason = str(exc).split(": (", 1)[0]
        raise FrameError(f"unknown CRS '{crs}': {reason} (use an EPSG code such as 'EPSG:32632', or a PROJ string)"
                         ) from None
    if not (parsed.is_geographic or parsed.is_projected):
        raise FrameError(f"the CRS '{crs}' ({parsed.name}) is neither geographic (lon/lat) nor projected "
                         "(easting/northing): a coverage area needs one of them")
    return parsed


def normalise_crs(crs: str | int) -> str:
    """An EPSG code as ``"EPSG:n"``, anything else stripped; checked by :func:`parse_crs`."""
    text = f"EPSG:{crs}" if isinstance(crs, int) else str(crs).strip()
    if text.isdigit():
        text = f"EPSG:{text}"
    parse_crs(text)
    return text


def is_geographic(crs: str) -> bool:
    return bool(parse_crs(crs).is_geographic)


@functools.lru_cache(maxsize=64)
def _transformer(src: str, dst: str):
    from pyproj import Transformer

    return Transformer.from_crs(parse_crs(src), parse_crs(dst), always_xy=True)


def transform(points: np.ndarray, src: str, dst: str) -> np.ndarray:
    """(n, 2) points from CRS ``src`` to ``dst``, (x, y) = (easting, northing) or (lon, lat)."""
    a = np.asarray(points, float).reshape(-1, 2)
    if not len(a):
        return a.copy()
    x, y = _transformer(src, dst).transform(a[:, 0], a[:, 1])
    return np.column_stack((np.asarray(x, float), np.asarray(y, float)))


def local_tmerc(lon0: float, lat0: float) -> str:
    """The PROJ string of a transverse Mercator frame on WGS84 centred at (lon0, lat0), metres."""
    return (f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k=1 +x_0=0 +y_0=0 "
            "+ellps=WGS84 +units=m +no_defs")


def crs_urn(crs: str) -> str:
    """The name GeoJSON (2008) ``crs`` members use: ``urn:ogc:def:crs:EPSG::n``, else the string."""
    code = parse_crs(crs).to_epsg(min_confidence=100) if not crs.lstrip().startswith("+") else None
    return f"urn:ogc:def:crs:EPSG::{code}" if code else crs


@dataclass(frozen=True)
class PlanningFrame:
    """caller coordinates -> planning coordinates (metres near the origin), and back.

    ``crs``: the caller's CRS as given (None: metres in no named frame); ``projection``: the PROJ
    string of the local metric frame of a geographic ``crs``; ``origin`` (output-frame units)
    subtracted and ``unit`` (metres per output-frame unit) applied after it. ``yaw`` (rad) about
    ``pivot``: a map whose origin is rotated is planned in its own axes (the pixel grid's), the
    caller's frame being the world's: planning = R(-yaw) (metric - pivot) + pivot, then as above.
    """

    origin: tuple[float, float] = (0.0, 0.0)
    unit: float = 1.0
    crs: str | None = None
    projection: str | None = None
    yaw: float = 0.0
    pivot: tuple[float, float] = (0.0, 0.0)

    # ----- what it is ------------------------------------------------------------------

    @property
    def geographic(self) -> bool:
        """Whether the caller's coordinates are lon/lat (planned in :attr:`projection`)."""
        return self.projection is not None

    @property
    def output_crs(self) -> str | None:
        """The CRS of the metre outputs: the local projection of lon/lat input, else ``crs``."""
        return self.projection or self.crs

    @property
    def is_identity(self) -> bool:
        return self.projection is None and self.origin == (0.0, 0.0) and self.unit == 1.0 and self.yaw == 0.0

    def describe(self) -> dict[str, Any]:
        """The frame as the outputs record it (``covplan_frame``)."""
        out: dict[str, Any] = {"crs": self.output_crs, "input_crs": self.crs,
                               "planning_origin": list(self.origin), "metres_per_unit": self.unit}
        if self.yaw:
            out.update(planning_yaw_rad=self.yaw, planning_pivot=list(self.pivot))
        return out

    def note(self) -> str | None:
        """What a user should know about the frame, or None for the identity."""
        if self.is_identity:
            return None
        parts = []
        if self.geographic:
            parts.append(f"the area is lon/lat ({self.crs}): planned in a local transverse Mercator frame "
                         f"(metres; {self.projection}); the metre outputs are in it, *.wgs84.geojson in lon/lat")
        if self.origin != (0.0, 0.0):
            parts.append(f"planned in a local frame: the area's coordinates minus ({self.origin[0]:.0f}, "
                         f"{self.origin[1]:.0f}), as far coordinates lose precision; outputs are written back "
                         "in the area's frame, coordinates in notes are the local ones")
        if self.yaw:
            parts.append(f"the map's origin is rotated by {self.yaw:g} rad: planned in the map's own axes, "
                         "outputs rotated into the world frame")
        if self.unit != 1.0:
            parts.append(f"the CRS {self.crs} counts in units of {self.unit:g} m: planned in metres, "
                         "outputs written back in its units")
        return "; ".join(parts)

    # ----- the transform ---------------------------------------------------------------

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) caller coordinates -> planning metres."""
        a = np.asarray(xy, float).reshape(-1, 2)
        if self.projection is not None:
            a = transform(a, self.crs or WGS84, self.projection)
        if self.yaw:
            a = _rotate(a - np.asarray(self.pivot), -self.yaw) + np.asarray(self.pivot)
        return (a - np.asarray(self.origin)) * self.unit

    def to_output(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) planning metres -> the output frame (the caller's metric coordinates)."""
        a = np.asarray(xy, float).reshape(-1, 2)
        if self.is_identity:
            return a.copy()
        a = a / self.unit + np.asarray(self.origin)
        if self.yaw:
            a = _rotate(a - np.asarray(self.pivot), self.yaw) + np.asarray(self.pivot)
        return a

    def from_output(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) output-frame coordinates -> planning metres (inverse of :meth:`to_output`)."""
        a = np.asarray(xy, float).reshape(-1, 2)
        if self.yaw:
            a = _rotate(a - np.asarray(self.pivot), -self.yaw) + np.asarray(self.pivot)
        return (a - np.asarray(self.origin)) * self.unit

    def poses_to_output(self, xy: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Planning poses -> the output frame: positions by :meth:`to_output`, headings turned by
        the yaw (a lon/lat frame's grid convergence is left out: below a milliradian over a few km)."""
        return self.to_output(xy), np.asarray(theta, float) + self.yaw

    def records_to_output(self, records: list[dict[str, Any]], keys: tuple[str, ...]) -> list[dict[str, Any]]:
        """Copies of event records with each pose-valued key ([x, y] or [x, y, theta]) in the
        output frame (:meth:`poses_to_output`); other keys and missing poses are kept."""
        if self.is_identity:
            return records
        out = []
        for rec in records:
            rec = dict(rec)
            for k in keys:
                v = rec.get(k)
                if isinstance(v, list | tuple) and len(v) in (2, 3):
                    xy, th = self.poses_to_output(np.asarray(v[:2], float), np.asarray(v[2:], float))
                    rec[k] = [*map(float, xy[0]), *map(float, th)]
            out.append(rec)
        return out

    def to_lonlat(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) planning metres -> WGS84 lon/lat degrees (needs a CRS)."""
        if self.output_crs is None:
            raise FrameError("the area has no CRS, so the plan has no lon/lat (set area.crs)")
        return transform(self.to_output(xy), self.output_crs, WGS84)

    def geometry_to_local(self, geom):
        return shapely.transform(geom, self.to_local)

    def geometry_to_output(self, geom):
        return shapely.transform(geom, self.to_output)

    def collection_to_output(self, doc: dict[str, Any]) -> dict[str, Any]:
        """A copy of a GeoJSON object in planning metres, in the output frame, saying its CRS."""
        out = map_coords(doc, self.to_output) if not self.is_identity else dict(doc)
        if self.output_crs is not None:
            out["crs"] = {"type": "name", "properties": {"name": crs_urn(self.output_crs)}}
        out["covplan_frame"] = self.describe()
        return out

    def collection_to_lonlat(self, doc: dict[str, Any]) -> dict[str, Any]:
        """A copy of a GeoJSON object in planning metres as RFC 7946 GeoJSON (WGS84 lon/lat)."""
        out = map_coords(doc, self.to_lonlat)
        out.pop("crs", None)
        return out


IDENTITY = PlanningFrame()


def _rotate(a: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.column_stack((c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1]))


def frame_for(coords: np.ndarray, crs: str | None = None) -> PlanningFrame:
    """The planning frame of an area with vertices ``coords`` (caller coordinates) in ``crs``.

    Geographic: a transverse Mercator centred on the bounding box of ``coords``. Metric: a
    translation by whole :data:`ORIGIN_STEP` toward the lower-left corner when the area reaches
    beyond :data:`LARGE_COORDINATE`, and the CRS's unit converted to metres.
    """
    pts = np.asarray(coords, float).reshape(-1, 2)
    if not len(pts) or not np.isfinite(pts).all():
        raise FrameError("the area's coordinates are empty or not finite")
    if crs is not None and is_geographic(crs):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        if lo[0] < -180 or hi[0] > 180 or lo[1] < -90 or hi[1] > 90:
            raise FrameError(f"coordinates beyond lon/lat range (x {lo[0]:g}..{hi[0]:g}, y {lo[1]:g}..{hi[1]:g}) "
                             f"in the geographic CRS {crs}: give (lon, lat) in degrees, or a projected CRS")
        centre = (lo + hi) / 2
        return PlanningFrame(crs=crs, projection=local_tmerc(float(centre[0]), float(centre[1])))
    unit = 1.0
    if crs is not None:
        unit = float(parse_crs(crs).axis_info[0].unit_conversion_factor)
    lo = pts.min(axis=0)
    origin = (0.0, 0.0)
    if float(np.abs(pts).max()) > LARGE_COORDINATE:
        origin = tuple(float(math.floor(v / ORIGIN_STEP) * ORIGIN_STEP) for v in lo)  # type: ignore[assignment]
    return PlanningFrame(origin=origin, unit=unit, crs=crs)  # type: ignore[arg-type]


# ----- GeoJSON coordinates ----------------------------------------------------------------


def map_coords(obj: Any, fn: Callable[[np.ndarray], np.ndarray]) -> Any:
    """A copy of a GeoJSON object with ``fn`` ((n, 2) -> (n, 2)) applied to all its coordinates
    at once (one call: one projection of the whole document); a third coordinate is kept."""
    flat: list[list[float]] = []

    def collect(c: Any) -> None:
        if isinstance(c, list | tuple) and c and isinstance(c[0], int | float):
            flat.append([float(c[0]), float(c[1])])
        elif isinstance(c, list | tuple):
            for i in c:
                collect(i)

    def walk_collect(o: Any) -> None:
        if isinstance(o, dict):
            for k, v in o.items():
                if k == "coordinates":
                    collect(v)
                else:
                    walk_collect(v)
        elif isinstance(o, list):
            for i in o:
                walk_collect(i)

    walk_collect(obj)
    mapped = iter(np.asarray(fn(np.asarray(flat, float).reshape(-1, 2))).tolist()) if flat else iter(())

    def conv(c: Any) -> Any:
        if isinstance(c, list | tuple) and c and isinstance(c[0], int | float):
            return [*next(mapped), *c[2:]]
        return [conv(i) for i in c]

    def walk(o: Any) -> Any:
        if isinstance(o, dict):
            return {k: (conv(v) if k == "coordinates" else walk(v)) for k, v in o.items()}
        if isinstance(o, list):
            return [walk(i) for i in o]
        return o

    return walk(obj)
