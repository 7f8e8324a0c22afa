"""Export a run's path for other tools: GeoJSON, CSV, WKT, Nav2 poses, KML and GPX.

Every writer has a matching reader (``read_<fmt>``) returning the path vertices, so the formats can
be checked to round-trip. Coordinates are the plan's frame (metres) except for ``kml``/``gpx`` and
a geographic run's ``geojson``, which are WGS84 lon/lat.

Geographic areas: a GeoJSON area in lon/lat is planned in a local transverse Mercator projection
centred on the bounding box of every coordinate of the file (:func:`local_projection_for`);
:func:`project_geojson_to_local` is the one function both the area loader and the exporters use,
so the frames agree. A run is geographic when ``mission.resolved.yaml`` records ``area.crs``
(a PROJ string of the local frame) or an ``area.file`` that is GeoJSON in lon/lat.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from covplan.errors import CovplanError

FORMATS: dict[str, str] = {
    "geojson": "geojson",
    "csv": "csv",
    "wkt": "wkt",
    "nav2": "nav2.yaml",
    "kml": "kml",
    "gpx": "gpx",
}
GEOGRAPHIC_FORMATS = ("kml", "gpx")
KML_NS = "http://www.opengis.net/kml/2.2"
GPX_NS = "http://www.topografix.com/GPX/1/1"
_CRS84_NAMES = ("crs84", "epsg:4326", "epsg::4326", "wgs84")


class ExportError(CovplanError):
    """A run that cannot be exported in the requested format."""


# ----- the route ------------------------------------------------------------------------


@dataclass
class Route:
    """A run's route: vertices, per-vertex heading (rad, CCW from +x) and segment kind/index/cell.

    ``kinds[i]`` is the kind of the edge leaving vertex ``i`` (the last vertex repeats the kind of
    the edge arriving at it); ``headings[i]`` is that edge's direction.
    """

    points: np.ndarray
    headings: np.ndarray
    kinds: list[str]
    segments: list[int | None]
    cells: list[int | None]
    start: np.ndarray


def load_route(run_dir: Path) -> Route:
    """The route of ``run_dir/path.geojson`` with headings and the segment of each vertex."""
    path_file = Path(run_dir) / "path.geojson"
    if not path_file.exists():
        raise ExportError(f"{run_dir} has no path.geojson (is it a covplan run directory?)")
    doc = json.loads(path_file.read_text(encoding="utf-8"))
    return route_from_collection(doc)


def route_from_collection(doc: dict[str, Any]) -> Route:
    """A :class:`Route` from a path FeatureCollection (the ``path.geojson`` contract)."""
    feats = doc.get("features", [])
    line = next((f for f in feats if f.get("properties", {}).get("role") == "path"), None)
    if line is None:
        raise ExportError("path.geojson has no feature with properties.role == 'path'")
    points = np.asarray(line["geometry"]["coordinates"], dtype=float).reshape(-1, 2)
    start_f = next((f for f in feats if f.get("properties", {}).get("role") == "start"), None)
    start = np.asarray(start_f["geometry"]["coordinates"], float) if start_f else points[0].copy()
    segs = sorted(
        (f for f in feats if f.get("properties", {}).get("role") == "segment"),
        key=lambda f: f["properties"].get("order", 0),
    )
    n = len(points)
    kinds: list[str] = ["transit"] * n
    seg_of: list[int | None] = [None] * n
    cell_of: list[int | None] = [None] * n
    # Walk the segments the way Plan.path joins them: vertex j+1 is reached by the edge j -> j+1.
    j = 0
    for f in segs:
        pts = np.asarray(f["geometry"]["coordinates"], float).reshape(-1, 2)
        if len(pts) and j < n and np.allclose(pts[0], points[j]):
            pts = pts[1:]
        for p in pts:
            if j + 1 >= n:
                break
            j += 1
            if not np.allclose(p, points[j], atol=1e-9):
                raise ExportError(f"path.geojson: segment {f['properties'].get('order')} does not follow the path")
            kinds[j - 1] = f["properties"].get("kind", "transit")
            seg_of[j - 1] = f["properties"].get("order")
            cell_of[j - 1] = f["properties"].get("cell")
    if n > 1:
        kinds[-1], seg_of[-1], cell_of[-1] = kinds[-2], seg_of[-2], cell_of[-2]
    return Route(points, vertex_headings(points), kinds, seg_of, cell_of, start)


def vertex_headings(points: np.ndarray) -> np.ndarray:
    """Per vertex, the direction of the edge leaving it (the last vertex keeps the previous one).

    Zero-length edges inherit the previous heading.
    """
    n = len(points)
    h = np.zeros(n)
    if n < 2:
        return h
    d = np.diff(points, axis=0)
    prev = math.atan2(d[0, 1], d[0, 0]) if np.hypot(*d[0]) > 0 else 0.0
    for i in range(n - 1):
        if np.hypot(*d[i]) > 1e-12:
            prev = math.atan2(d[i, 1], d[i, 0])
        h[i] = prev
    h[-1] = h[-2]
    return h


# ----- geographic frames ----------------------------------------------------------------


@dataclass(frozen=True)
class LocalProjection:
    """A local metric frame: transverse Mercator on WGS84 centred at (lon0, lat0), metres."""

    lon0: float
    lat0: float

    @property
    def proj(self) -> str:
        return (
            f"+proj=tmerc +lat_0={self.lat0!r} +lon_0={self.lon0!r} +k=1 +x_0=0 +y_0=0 "
            "+ellps=WGS84 +units=m +no_defs"
        )

    @classmethod
    def from_proj(cls, proj: str) -> LocalProjection:
        parts = dict(p.lstrip("+").split("=", 1) for p in proj.split() if "=" in p)
        if parts.get("proj") != "tmerc" or "lat_0" not in parts or "lon_0" not in parts:
            raise ExportError(f"unsupported local frame '{proj}' (expected a covplan tmerc frame)")
        return cls(float(parts["lon_0"]), float(parts["lat_0"]))

    def _transformer(self, inverse: bool):
        return _transformer(self.proj, inverse)

    def to_local(self, lonlat: np.ndarray) -> np.ndarray:
        """(n, 2) lon/lat degrees -> (n, 2) metres."""
        a = np.asarray(lonlat, float).reshape(-1, 2)
        x, y = self._transformer(False).transform(a[:, 0], a[:, 1])
        return np.column_stack((x, y))

    def to_lonlat(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) metres -> (n, 2) lon/lat degrees."""
        a = np.asarray(xy, float).reshape(-1, 2)
        lon, lat = self._transformer(True).transform(a[:, 0], a[:, 1])
        return np.column_stack((lon, lat))


@functools.lru_cache(maxsize=16)
def _transformer(proj: str, inverse: bool):
    try:
        from pyproj import Transformer
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ExportError("geographic areas need the 'pyproj' package (pip install pyproj)") from exc
    src, dst = ("EPSG:4326", proj) if not inverse else (proj, "EPSG:4326")
    return Transformer.from_crs(src, dst, always_xy=True)


def _map_coords(obj: Any, fn) -> Any:
    """A copy of a GeoJSON object with ``fn`` ((n, 2) -> (n, 2)) applied to all coordinates at once."""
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


def _all_coords(obj: Any) -> Iterable[tuple[float, float]]:
    if isinstance(obj, dict):
        if "coordinates" in obj:
            yield from _flatten(obj["coordinates"])
        for key in ("features", "geometries"):
            for item in obj.get(key) or []:
                yield from _all_coords(item)
        if obj.get("type") == "Feature" and obj.get("geometry"):
            yield from _all_coords(obj["geometry"])


def _flatten(c: Any) -> Iterable[tuple[float, float]]:
    if isinstance(c, list | tuple) and c and isinstance(c[0], int | float):
        yield float(c[0]), float(c[1])
    elif isinstance(c, list | tuple):
        for item in c:
            yield from _flatten(item)


def _declared_crs(doc: dict[str, Any]) -> str | None:
    crs = doc.get("crs")
    if not isinstance(crs, dict):
        return None
    name = (crs.get("properties") or {}).get("name")
    return str(name).lower() if name else None


def is_lonlat_geojson(doc: dict[str, Any]) -> bool:
    """Whether a GeoJSON document's coordinates are geographic lon/lat.

    A ``crs`` member decides (CRS84/EPSG:4326 yes, anything else no). Without one, RFC 7946 says
    lon/lat, but metric areas written by other tools omit it too, so the coordinates are taken as
    lon/lat when they lie within [-180, 180] x [-90, 90] and span less than 0.5 degree (about
    55 km): a coverage area in degrees spans far less than a degree, one in metres at least a metre.
    """
    declared = _declared_crs(doc)
    if declared is not None:
        return any(n in declared for n in _CRS84_NAMES)
    pts = np.array(list(_all_coords(doc)), dtype=float).reshape(-1, 2)
    if not len(pts):
        return False
    lon_ok = np.all(np.abs(pts[:, 0]) <= 180.0)
    lat_ok = np.all(np.abs(pts[:, 1]) <= 90.0)
    span = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]))
    return bool(lon_ok and lat_ok and 0.0 < span < 0.5)


def local_projection_for(doc: dict[str, Any]) -> LocalProjection:
    """The local frame of a lon/lat GeoJSON: centred on the bounding box of all its coordinates."""
    pts = np.array(list(_all_coords(doc)), dtype=float).reshape(-1, 2)
    if not len(pts):
        raise ExportError("the GeoJSON has no coordinates")
    lon0 = float((pts[:, 0].min() + pts[:, 0].max()) / 2)
    lat0 = float((pts[:, 1].min() + pts[:, 1].max()) / 2)
    return LocalProjection(lon0, lat0)


def project_geojson_to_local(doc: dict[str, Any]) -> tuple[dict[str, Any], LocalProjection]:
    """A copy of a lon/lat GeoJSON with every coordinate in its local metric frame, and the frame."""
    proj = local_projection_for(doc)
    out = _map_coords(doc, proj.to_local)
    out.pop("crs", None)
    return out, proj


def run_projection(run_dir: Path) -> tuple[LocalProjection | None, str]:
    """The run's local geographic frame, or None with the reason it is not geographic."""
    resolved = Path(run_dir) / "mission.resolved.yaml"
    if not resolved.exists():
        return None, f"{run_dir} has no mission.resolved.yaml"
    mission = yaml.safe_load(resolved.read_text(encoding="utf-8")) or {}
    area = mission.get("area") or {}
    if isinstance(area.get("crs"), str):
        return LocalProjection.from_proj(area["crs"]), "area.crs"
    file = area.get("file")
    if not file:
        return None, "the area is an inline polygon in metres (no geographic CRS)"
    p = Path(file)
    if not p.is_absolute():
        p = Path(run_dir) / p
    if p.suffix.lower() not in (".geojson", ".json"):
        return None, f"the area file {p.name} is not GeoJSON, so it has no geographic CRS"
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        return None, f"the area file {p} cannot be read ({exc})"
    if not is_lonlat_geojson(doc):
        return None, f"the area file {p.name} is GeoJSON in metres, not lon/lat"
    return local_projection_for(doc), str(p)


def _require_projection(run_dir: Path, fmt: str, route: Route) -> LocalProjection:
    proj, why = run_projection(run_dir)
    if proj is None:
        raise ExportError(
            f"'{fmt}' needs geographic coordinates, and this run has none: {why}. "
            "KML and GPX hold WGS84 lon/lat only; plan an area given as GeoJSON in lon/lat "
            "(or use --format geojson, csv, wkt or nav2 for metric paths)"
        )
    span = float(np.ptp(route.points, axis=0).max()) if len(route.points) > 1 else 1.0
    if span < 0.5 and np.all(np.abs(route.points) <= 180):
        raise ExportError(
            f"the area is in lon/lat but the path spans {span:.3g} units: the plan was made in "
            "degrees rather than in the local metric frame, so it cannot be exported as lon/lat"
        )
    return proj


# ----- writers --------------------------------------------------------------------------


def export_run(run_dir: Path, fmt: str, out: Path | None = None) -> Path:
    """Write the run's path in ``fmt`` (one of :data:`FORMATS`); returns the file written.

    The default file is ``run_dir/export/path.<ext>``.
    """
    run_dir = Path(run_dir)
    fmt = fmt.lower()
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format '{fmt}' (known: {', '.join(FORMATS)})")
    route = load_route(run_dir)
    out = Path(out) if out else run_dir / "export" / f"path.{FORMATS[fmt]}"
    if fmt == "geojson":
        proj, _ = run_projection(run_dir)
        doc = json.loads((run_dir / "path.geojson").read_text(encoding="utf-8"))
        text = geojson_text(doc, proj if proj is not None and _looks_metric(route) else None)
    elif fmt == "csv":
        text = csv_text(route)
    elif fmt == "wkt":
        text = wkt_text(route)
    elif fmt == "nav2":
        text = nav2_text(route)
    else:
        proj = _require_projection(run_dir, fmt, route)
        lonlat = proj.to_lonlat(route.points)
        start = proj.to_lonlat(route.start.reshape(1, 2))[0]
        name = _mission_name(run_dir)
        text = kml_text(lonlat, start, name) if fmt == "kml" else gpx_text(lonlat, start, name)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out


def _looks_metric(route: Route) -> bool:
    return not (len(route.points) > 1 and float(np.ptp(route.points, axis=0).max()) < 0.5)


def _mission_name(run_dir: Path) -> str:
    try:
        return str((yaml.safe_load((run_dir / "mission.resolved.yaml").read_text()) or {}).get("name", "covplan"))
    except OSError:
        return "covplan"


def geojson_text(doc: dict[str, Any], proj: LocalProjection | None = None) -> str:
    """The path FeatureCollection normalised: path, start, then segments in order; floats only.

    With ``proj`` every coordinate is converted to lon/lat (RFC 7946).
    """
    feats = doc.get("features", [])
    rank = {"path": 0, "start": 1, "segment": 2}
    feats = sorted(
        feats,
        key=lambda f: (rank.get(f.get("properties", {}).get("role"), 3), f.get("properties", {}).get("order", 0)),
    )

    out = [
        {
            "type": "Feature",
            "properties": dict(f.get("properties") or {}),
            "geometry": {"type": f["geometry"]["type"], "coordinates": f["geometry"]["coordinates"]},
        }
        for f in feats
    ]
    fc: dict[str, Any] = {"type": "FeatureCollection", "features": out}
    fc = _map_coords(fc, proj.to_lonlat if proj is not None else (lambda a: a))
    if proj is not None:
        fc["covplan_local_frame"] = proj.proj
    return json.dumps(fc, indent=1) + "\n"


def csv_text(route: Route) -> str:
    """One row per path vertex: x, y, heading (rad), kind of the edge leaving it, segment, cell."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["x", "y", "heading", "kind", "segment", "cell"])
    for (x, y), h, k, s, c in zip(route.points, route.headings, route.kinds, route.segments, route.cells, strict=True):
        w.writerow([repr(float(x)), repr(float(y)), repr(float(h)), k, "" if s is None else s, "" if c is None else c])
    return buf.getvalue()


def wkt_text(route: Route) -> str:
    """The route as one WKT LINESTRING at full double precision."""
    pts = ", ".join(f"{float(x)!r} {float(y)!r}" for x, y in route.points)
    return f"LINESTRING ({pts})\n"


def heading_to_quaternion(h: float) -> dict[str, float]:
    """A yaw rotation as a geometry_msgs/Quaternion-shaped dict."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(h / 2.0), "w": math.cos(h / 2.0)}


def nav2_text(route: Route, frame_id: str = "map", stamp: tuple[int, int] = (0, 0)) -> str:
    """The route as a ``nav_msgs/msg/Path`` in YAML, with ROS 2's field names: a ``header``
    (``stamp`` {sec, nanosec}, ``frame_id``) and ``poses``, one ``geometry_msgs/msg/PoseStamped``
    per vertex, oriented along the edge leaving it (a yaw quaternion).

    The stamps default to time zero, which tf2 (and so Nav2's FollowPath) reads as "the latest
    transform": a file written now can be sent any time later, where a wall-clock stamp would ask
    for a transform long gone from the buffer. The document is what ``ros2 topic pub`` and
    ``ros2 action send_goal`` take as the message.
    """
    sec, nanosec = int(stamp[0]), int(stamp[1])

    def header() -> dict[str, Any]:
        return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id}

    poses = [
        {
            "header": header(),
            "pose": {
                "position": {"x": float(x), "y": float(y), "z": 0.0},
                "orientation": heading_to_quaternion(float(h)),
            },
        }
        for (x, y), h in zip(route.points, route.headings, strict=True)
    ]
    doc = {"header": header(), "poses": poses}
    comment = (
        "# covplan path as a nav_msgs/msg/Path (ROS 2 field names), e.g. the path of Nav2's\n"
        "# FollowPath action: ros2 action send_goal /follow_path nav2_msgs/action/FollowPath \"{path: ...}\"\n"
    )
    return comment + yaml.safe_dump(doc, sort_keys=False)


def kml_text(lonlat: np.ndarray, start: np.ndarray, name: str) -> str:
    """A KML document: the route LineString and the start Point, WGS84 lon/lat."""
    ET.register_namespace("", KML_NS)
    k = f"{{{KML_NS}}}"
    root = ET.Element(f"{k}kml")
    doc = ET.SubElement(root, f"{k}Document")
    ET.SubElement(doc, f"{k}name").text = name
    pm = ET.SubElement(doc, f"{k}Placemark")
    ET.SubElement(pm, f"{k}name").text = "path"
    ls = ET.SubElement(pm, f"{k}LineString")
    ET.SubElement(ls, f"{k}tessellate").text = "1"
    ET.SubElement(ls, f"{k}coordinates").text = " ".join(f"{lo!r},{la!r},0" for lo, la in lonlat.tolist())
    sp = ET.SubElement(doc, f"{k}Placemark")
    ET.SubElement(sp, f"{k}name").text = "start"
    pt = ET.SubElement(sp, f"{k}Point")
    ET.SubElement(pt, f"{k}coordinates").text = f"{float(start[0])!r},{float(start[1])!r},0"
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def gpx_text(lonlat: np.ndarray, start: np.ndarray, name: str) -> str:
    """A GPX 1.1 document: the start as a waypoint and the path as a route (rtept per vertex)."""
    ET.register_namespace("", GPX_NS)
    g = f"{{{GPX_NS}}}"
    root = ET.Element(f"{g}gpx", {"version": "1.1", "creator": "covplan"})
    wpt = ET.SubElement(root, f"{g}wpt", {"lat": repr(float(start[1])), "lon": repr(float(start[0]))})
    ET.SubElement(wpt, f"{g}name").text = "start"
    rte = ET.SubElement(root, f"{g}rte")
    ET.SubElement(rte, f"{g}name").text = name
    for lo, la in lonlat.tolist():
        ET.SubElement(rte, f"{g}rtept", {"lat": repr(la), "lon": repr(lo)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ----- readers (used by the round-trip tests, useful to anyone) ---------------------------


def read_geojson(path: Path) -> np.ndarray:
    """The path vertices of an exported GeoJSON (in its own coordinates)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    return route_from_collection(doc).points


def read_csv(path: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(points, headings, kinds) of an exported CSV."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    pts = np.array([[float(r["x"]), float(r["y"])] for r in rows]).reshape(-1, 2)
    return pts, np.array([float(r["heading"]) for r in rows]), [r["kind"] for r in rows]


def read_wkt(path: Path) -> np.ndarray:
    import shapely

    geom = shapely.from_wkt(Path(path).read_text(encoding="utf-8").strip())
    return np.asarray(geom.coords, float)


def read_nav2(path: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(points, headings from the quaternions, frame ids of the poses) of an exported Nav2 path:
    a ``nav_msgs/Path`` mapping (or a bare list of PoseStamped, as older covplan wrote)."""
    doc = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    poses = doc["poses"] if isinstance(doc, dict) else doc
    pts = np.array([[p["pose"]["position"]["x"], p["pose"]["position"]["y"]] for p in poses], float)
    q = [p["pose"]["orientation"] for p in poses]
    h = np.array([math.atan2(2 * o["w"] * o["z"] + 2 * o["x"] * o["y"], 1 - 2 * (o["y"] ** 2 + o["z"] ** 2)) for o in q])
    return pts.reshape(-1, 2), h, [p["header"]["frame_id"] for p in poses]


def read_kml(path: Path) -> np.ndarray:
    """The lon/lat vertices of the first LineString of a KML file."""
    root = ET.parse(path).getroot()
    node = root.find(f".//{{{KML_NS}}}LineString/{{{KML_NS}}}coordinates")
    if node is None or not node.text:
        raise ExportError(f"{path}: no LineString coordinates")
    return np.array([[float(v) for v in t.split(",")[:2]] for t in node.text.split()], float)


def read_gpx(path: Path) -> np.ndarray:
    """The lon/lat vertices of the first route (or else track) of a GPX file."""
    root = ET.parse(path).getroot()
    pts = root.findall(f".//{{{GPX_NS}}}rte/{{{GPX_NS}}}rtept") or root.findall(f".//{{{GPX_NS}}}trkpt")
    return np.array([[float(p.get("lon")), float(p.get("lat"))] for p in pts], float).reshape(-1, 2)
