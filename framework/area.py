"""Area preparation: load (inline, GeoJSON, WKT, ROS map), validate, orient, simplify.

The result of :func:`prepare_area` is a valid shapely ``Polygon`` with its outer ring CCW and its
holes CW, simplified by a topology-preserving Douglas-Peucker.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import MultiPolygon, Point, Polygon, mapping, shape
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from shapely.validation import explain_validity, make_valid

from covplan.errors import GeometryError, MissionError
from covplan.frames import (
    IDENTITY,
    WGS84,
    FrameError,
    PlanningFrame,
    frame_for,
    is_geographic,
    normalise_crs,
)
from covplan.geometry import point_segment_distance


@dataclass
class PreparedArea:
    """The area to plan over and what was done to get it.

    ``polygon`` and ``start`` are in the planning frame (:attr:`frame`); ``raw`` is the area as
    loaded, in the caller's coordinates.
    """

    polygon: Polygon
    raw: Polygon
    notes: list[str] = field(default_factory=list)
    source: str = "inline"
    frame: PlanningFrame = IDENTITY
    start: np.ndarray | None = None
    #: a map's obstacles too small to make cells (``min_hole_area``), in the planning frame: the
    #: route keeps clear of them (``specks: avoid``); empty for other areas
    specks: BaseGeometry = field(default_factory=Polygon)
    #: the area as given, in the planning frame: before its simplification (a map's free cells
    #: exactly, specks as holes)
    raw_local: Polygon = field(default_factory=Polygon)


@dataclass
class LoadedArea:
    """An area as read, in the caller's coordinates, with the CRS they are in (None: metres)."""

    polygon: Polygon
    source: str
    crs: str | None = None
    #: a map whose origin has a yaw: the polygon in the map's own axes, the yaw and its pivot
    native: Polygon | None = None
    yaw: float = 0.0
    pivot: tuple[float, float] = (0.0, 0.0)
    #: a map's obstacles under ``min_hole_area`` that the polygon leaves out (noise cells, a table
    #: leg), and its free cells exactly (specks as holes), in the polygon's coordinates
    #: (``native``: in the map's own axes)
    specks: BaseGeometry | None = None
    exact: Polygon | None = None
    native_specks: BaseGeometry | None = None
    native_exact: Polygon | None = None


def load_area(spec, base_dir: Path, start: tuple[float, float] | None = None) -> LoadedArea:
    """The raw polygon of an :class:`covplan.mission.AreaSpec` (not yet validated), in the
    caller's coordinates, and their CRS: ``area.crs``, else a GeoJSON's own (its ``crs`` member, or
    RFC 7946 lon/lat), else None (metres)."""
    crs = getattr(spec, "crs", None)
    if spec.polygon is not None:
        return LoadedArea(_polygon_from_rings(spec.polygon, spec.holes), "inline", crs)
    path = Path(spec.file).expanduser()
    if not path.is_absolute():
        path = base_dir / path
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        if crs is not None and is_geographic(crs):
            raise MissionError(f"a map_server map is in metres, so area.crs must be a projected CRS, not "
                               f"'{crs}' (lon/lat)", field="area.crs")
        return _map_area(path, spec, start, crs)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"cannot read the area file {path}: {exc.strerror or exc}", field="area.file") from None
    if suffix in (".geojson", ".json"):
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise MissionError(f"not valid JSON: {exc.msg}", file=path, line=exc.lineno) from None
        poly = polygon_from_geojson(text, spec.feature, path)
        if crs is None and isinstance(doc, dict):
            crs = geojson_crs(doc, text, path)
        kind = "geojson-lonlat" if crs is not None and is_geographic(crs) else "geojson"
        return LoadedArea(poly, f"{kind}:{path}", crs)
    if suffix == ".wkt":
        try:
            geom = shapely.from_wkt(text.strip())
        except shapely.errors.GEOSException as exc:
            raise MissionError(f"not valid WKT: {exc}", file=path, field="area.file") from None
        return LoadedArea(_single_polygon(geom, path), f"wkt:{path}", crs)
    raise MissionError(
        f"unknown area file type '{suffix}' (use .geojson, .json, .wkt or a map_server .yaml)",
        field="area.file",
    )


def _map_area(path: Path, spec, start: tuple[float, float] | None, crs: str | None) -> LoadedArea:
    """A map's free space in the world frame; with an origin yaw, also in the map's own axes."""
    from covplan.grid import read_map_yaml

    meta = read_map_yaml(path)
    if not meta.yaw:
        free = map_free_space(path, spec, start, meta)
        return LoadedArea(free.polygon, f"map:{path}", crs, specks=free.specks, exact=free.exact)
    pivot = np.asarray(meta.origin)
    native_start = None
    if start is not None:
        c, s = math.cos(meta.yaw), math.sin(meta.yaw)
        d = np.asarray(start, dtype=float) - pivot
        native_start = (float(c * d[0] + s * d[1] + pivot[0]), float(-s * d[0] + c * d[1] + pivot[1]))
    free = map_free_space(path, spec, native_start, meta)
    world, world_specks, world_exact = (shapely.affinity.rotate(g, meta.yaw, origin=tuple(pivot), use_radians=True)
                                        for g in free)
    return LoadedArea(world, f"map:{path}", crs, free.polygon, meta.yaw, meta.origin, world_specks, world_exact,
                      free.specks, free.exact)


def geojson_crs(doc: dict, text: str, path: Path | None = None) -> str | None:
    """The CRS of a GeoJSON document: its (2008-style) ``crs`` member, else WGS84 lon/lat where
    the coordinates read as lon/lat (RFC 7946: see :func:`covplan.export.is_lonlat_geojson`),
    else None (metres). A ``crs`` PROJ cannot read is an error at its line."""
    from covplan.export import declared_crs_name, is_lonlat_geojson

    name = declared_crs_name(doc)
    if name is not None:
        try:
            return normalise_crs(_crs84_as_epsg(name))
        except FrameError as exc:
            line = next((i + 1 for i, ln in enumerate(text.splitlines()) if '"crs"' in ln), None)
            raise MissionError(str(exc), file=path, line=line, field="crs") from None
    return WGS84 if is_lonlat_geojson(doc) else None


def _crs84_as_epsg(name: str) -> str:
    """OGC CRS84 (lon/lat on WGS84, the RFC 7946 CRS) as PROJ knows it."""
    return WGS84 if name.strip().lower().endswith("crs84") else name


def _polygon_from_rings(outer, holes) -> Polygon:
    if len(outer) < 3:
        raise GeometryError(f"the boundary has {len(outer)} vertices; a polygon needs at least 3")
    for i, h in enumerate(holes):
        if len(h) < 3:
            raise GeometryError(f"hole {i} has {len(h)} vertices; a hole needs at least 3")
    return Polygon(outer, holes)


def geojson_features(text: str, path: Path | None = None) -> list[tuple[str, Polygon]]:
    """Every (id, polygon) of a GeoJSON document (FeatureCollection, Feature or geometry)."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(f"not valid JSON: {exc.msg}", file=path, line=exc.lineno) from None
    feats = doc.get("features") if doc.get("type") == "FeatureCollection" else [doc]
    out = []
    for i, f in enumerate(feats or []):
        geom = f.get("geometry") if f.get("type") == "Feature" else f
        props = (f.get("properties") or {}) if f.get("type") == "Feature" else {}
        if not geom or geom.get("type") not in ("Polygon", "MultiPolygon"):
            continue
        fid = str(props.get("id", props.get("name", i)))
        out.append((fid, _single_polygon(shape(geom), path)))
    if not out:
        raise MissionError("the GeoJSON holds no Polygon or MultiPolygon", file=path)
    return out


def polygon_from_geojson(text: str, feature: str | int | None, path: Path | None = None) -> Polygon:
    feats = geojson_features(text, path)
    if feature is None:
        return feats[0][1]
    for i, (fid, poly) in enumerate(feats):
        if fid == str(feature) or (isinstance(feature, int) and i == feature):
            return poly
    raise MissionError(
        f"no feature '{feature}' in the GeoJSON (ids: {', '.join(f for f, _ in feats[:20])})",
        file=path,
        field="area.feature",
    )


def _single_polygon(geom, path: Path | None) -> Polygon:
    if isinstance(geom, Polygon):
        return geom
    if isinstance(geom, MultiPolygon):
        parts = sorted(geom.geoms, key=lambda g: g.area, reverse=True)
        return parts[0]
    raise MissionError(f"expected a Polygon or MultiPolygon, got {geom.geom_type}", file=path)


# ----- validation -------------------------------------------------------------------------


def _nearest_vertex(poly: Polygon, where: Point) -> str:
    best = (math.inf, "")
    rings = [("boundary", poly.exterior)] + [(f"hole {i}", r) for i, r in enumerate(poly.interiors)]
    for ring_name, ring in rings:
        coords = np.asarray(ring.coords)[:-1]
        d = np.hypot(coords[:, 0] - where.x, coords[:, 1] - where.y)
        k = int(np.argmin(d))
        if d[k] < best[0]:
            best = (float(d[k]), f"{ring_name} vertex {k} ({coords[k, 0]:g}, {coords[k, 1]:g})")
    return best[1]


def _offending_edges(ring: np.ndarray, where: Point) -> str:
    """Name the edges of a ring passing through (near) a reported problem point."""
    names = []
    n = len(ring)
    for j in range(n):
        a, b = ring[j], ring[(j + 1) % n]
        ab = b - a
        t = np.clip(np.dot([where.x - a[0], where.y - a[1]], ab) / max(np.dot(ab, ab), 1e-300), 0, 1)
        p = a + t * ab
        if math.hypot(p[0] - where.x, p[1] - where.y) < 1e-6 * max(1.0, np.abs(ring).max()):
            names.append(f"edge {j}-{(j + 1) % n}")
    return " and ".join(names[:3])


def validate_polygon(poly: Polygon) -> None:
    """Raise GeometryError saying what is wrong with ``poly`` and where."""
    if poly.is_empty:
        raise GeometryError("the area is empty")
    if poly.is_valid:
        if poly.area <= 0:
            raise GeometryError("the area has zero area (collinear or repeated vertices)")
        return
    _check_ring_area("the boundary", poly.exterior)
    for i, r in enumerate(poly.interiors):
        _check_ring_area(f"hole {i}", r)
    reason = explain_validity(poly)
    outer = Polygon(poly.exterior)
    if not outer.is_valid:
        loc = _problem_point(reason)
        ring = np.asarray(poly.exterior.coords)[:-1]
        edges = _offending_edges(ring, loc) if loc else ""
        raise GeometryError(
            f"the boundary is not a simple polygon: {reason}"
            + (f" ({edges} cross)" if edges else "")
            + (f"; nearest vertex: {_nearest_vertex(poly, loc)}" if loc else "")
            + "; fix the vertices or set area.repair: true"
        )
    holes = [Polygon(r) for r in poly.interiors]
    for i, h in enumerate(holes):
        if not h.is_valid:
            raise GeometryError(f"hole {i} is not a simple polygon: {explain_validity(h)}")
        if not outer.contains(h):
            kind = "outside" if not outer.intersects(h) else "not entirely inside"
            raise GeometryError(
                f"hole {i} is {kind} the boundary ({_outside_part(h, outer)}); set area.repair: true to clip it"
            )
    for i in range(len(holes)):
        for j in range(i + 1, len(holes)):
            common = holes[i].intersection(holes[j])
            if common.area > 0:
                q = common.representative_point()
                raise GeometryError(
                    f"holes {i} and {j} overlap (around ({q.x:g}, {q.y:g}), {common.area:g} m^2); "
                    "merge them or set area.repair: true"
                )
    raise GeometryError(f"the area is not a valid polygon: {reason}; set area.repair: true to fix it")


def _check_ring_area(name: str, ring) -> None:
    """Reject a ring whose vertices are all collinear or repeated: GEOS calls that a
    self-intersection, which sends the user looking for crossing edges that are not there."""
    pts = np.unique(np.asarray(ring.coords)[:-1], axis=0)
    scale = max(1.0, float(np.ptp(pts, axis=0).max()))
    if len(pts) < 3 or shapely.MultiPoint(pts).convex_hull.area <= 1e-12 * scale**2:
        a, b = pts[0], pts[-1]  # sorted lexicographically: the two ends of the line
        raise GeometryError(
            f"{name} has zero area: its {len(ring.coords) - 1} vertices are collinear or repeated "
            f"(from ({a[0]:g}, {a[1]:g}) to ({b[0]:g}, {b[1]:g}))"
        )


def _outside_part(hole: Polygon, outer: Polygon) -> str:
    """Where a hole leaves the boundary: its first vertex outside, else a point of the part outside."""
    pts = np.asarray(hole.exterior.coords)[:-1]
    out = np.flatnonzero(~shapely.covers(outer, shapely.points(pts)))
    if len(out):
        k = int(out[0])
        return f"its vertex {k} ({pts[k, 0]:g}, {pts[k, 1]:g}) lies outside"
    q = hole.difference(outer).representative_point()
    return f"it crosses the boundary around ({q.x:g}, {q.y:g})"


def _problem_point(reason: str) -> Point | None:
    import re

    m = re.search(r"\[\s*([-0-9.eE+]+)\s+([-0-9.eE+]+)", reason)
    return Point(float(m.group(1)), float(m.group(2))) if m else None


def repair_polygon(poly: Polygon) -> tuple[Polygon, list[str]]:
    """``make_valid`` and keep the largest polygon; returns it and what changed."""
    notes = []
    outer = Polygon(poly.exterior)
    # the area before: the valid reading of the boundary (a bow-tie's two lobes), minus nothing
    before = poly.area if poly.is_valid else (outer.area if outer.is_valid else make_valid(outer).area)
    kept = ""
    if not outer.is_valid:
        pieces = make_valid(outer)
        outer = _largest(pieces)
        n_pieces = len(getattr(pieces, "geoms", [pieces]))
        if n_pieces > 1:
            kept = f"; the boundary fell into {n_pieces} pieces, kept the largest"
    holes = [_largest(make_valid(Polygon(r))) for r in poly.interiors]
    holes = [h for h in holes if h.area > 0]
    fixed = outer
    if holes:
        fixed = outer.difference(shapely.union_all(holes))
    fixed = _largest(fixed)
    notes.append(
        f"repaired: {explain_validity(poly)}; area {before:.3f} -> {fixed.area:.3f} m^2, "
        f"{len(poly.exterior.coords) - 1} -> {len(fixed.exterior.coords) - 1} boundary vertices, "
        f"{len(poly.interiors)} -> {len(fixed.interiors)} holes{kept}"
    )
    return fixed, notes


def _largest(geom) -> Polygon:
    polys = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon)]
    polys += [p for g in getattr(geom, "geoms", []) if isinstance(g, MultiPolygon) for p in g.geoms]
    if not polys:
        raise GeometryError("nothing of the area is left after repair")
    return max(polys, key=lambda p: p.area)


def normalise(poly: Polygon) -> Polygon:
    """Outer ring CCW, holes CW, no repeated vertices."""
    return orient(shapely.remove_repeated_points(poly, 1e-12), sign=1.0)


def simplify(poly: Polygon, tolerance: float) -> Polygon:
    """Topology-preserving Douglas-Peucker; collinear vertices always go."""
    out = shapely.simplify(poly, max(tolerance, 1e-9), preserve_topology=True)
    if isinstance(out, Polygon) and len(out.interiors) == len(poly.interiors):
        out = _keep_ring_origins(poly, out, tolerance)
    out = _largest(out) if not isinstance(out, Polygon) else out
    if not out.is_valid:
        out = _largest(make_valid(out))
    return normalise(out)


#: how far (a share of the tolerance) a dropped vertex may lie inside its chord in
#: :func:`simplify_inside`: a pixel map's staircase wall then needs a chord per few steps, not one
#: per inner corner, and the chord adds at most this depth, which the plan's clearance takes up
INSIDE_SHARE = 0.2


def simplify_inside(poly: Polygon, tolerance: float) -> Polygon:
    """One-sided Douglas-Peucker: each ring keeps a subsequence of its vertices such that every
    vertex it drops lies within ``tolerance`` outside the chord that replaces it and none inside.
    The chords then cut off only bulges into the walls, never a dent: the simplified area lies
    within ``poly``, so a route kept off its walls is kept off the real ones (plain Douglas-Peucker
    cuts across dents as often, and adds area there). A ring whose simplification would cross
    another is cut by it; what could still stick out is cut off by an intersection with ``poly``."""
    if tolerance <= 0:
        return normalise(shapely.simplify(poly, 0.0))
    poly = normalise(poly)
    scale = max(1.0, *map(abs, poly.bounds))
    rings = [_inside_ring(np.asarray(r.coords)[:-1], tolerance, INSIDE_SHARE * tolerance + 1e-9 * scale)
             for r in (poly.exterior, *poly.interiors)]
    out = Polygon(rings[0], rings[1:])
    if not out.is_valid:  # rings that now cross or touch keep their own vertices
        raw_rings = [np.asarray(r.coords)[:-1] for r in (poly.exterior, *poly.interiors)]
        lines = [shapely.LinearRing(r) for r in rings]
        tree = shapely.STRtree(lines)
        a, b = tree.query(lines, predicate="intersects")
        for k in np.unique(np.concatenate([a[a != b], b[a != b]])):
            rings[int(k)] = raw_rings[int(k)]
        out = Polygon(rings[0], rings[1:])
    if not out.is_valid:
        # a ring touching itself (cells meeting at a corner) is no valid polygon on its own
        solid = [make_valid(Polygon(r)) for r in rings]
        out = solid[0].difference(shapely.union_all(solid[1:]))
        out = _largest(make_valid(out)) if not isinstance(out, Polygon) or not out.is_valid else out
    return normalise(out) if isinstance(out, Polygon) and not out.is_empty else normalise(poly)


def _inside_ring(a: np.ndarray, tolerance: float, eps: float) -> np.ndarray:
    """The vertices of the ring ``a`` (open, the area on its left) that one-sided Douglas-Peucker
    keeps: from the first vertex and the one farthest from it, each chord split at the vertex
    that most violates it (inside it by more than ``eps``, else outside by more than ``tolerance``)."""
    n = len(a)
    if n <= 3:
        return a
    far = int(np.argmax(np.hypot(*(a - a[0]).T)))
    closed = np.vstack([a, a[:1]])
    keep = np.zeros(n + 1, dtype=bool)
    keep[[0, far, n]] = True
    stack = [(0, far), (far, n)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        d = closed[j] - closed[i]
        length = float(np.hypot(*d))
        mid = closed[i + 1:j]
        if length <= eps:
            side = np.hypot(*(mid - closed[i]).T)  # a closed loop: split at its farthest point
            bad = side > tolerance
        else:
            side = (d[0] * (mid[:, 1] - closed[i, 1]) - d[1] * (mid[:, 0] - closed[i, 0])) / length
            bad = (side > eps) | (-side > tolerance)
        if not bad.any():
            continue
        worst = np.where(side > eps, side / tolerance + 1e6, np.abs(side) / tolerance) if length > eps else side
        k = i + 1 + int(np.argmax(np.where(bad, worst, -np.inf)))
        keep[k] = True
        stack += [(i, k), (k, j)]
    out = a[keep[:n]]
    return out if len(out) >= 3 else a  # a sliver of a ring: as it is


def simplified_excess_depth(raw: Polygon, simplified: Polygon) -> float:
    """How far the simplification reaches outside ``raw`` into a wall: the depth (from the
    simplified boundary) of the deepest sliver a chord bridging a dent added. A path kept more
    than this from the simplified walls stays inside ``raw``; 0 where nothing was added."""
    if not raw.is_valid or raw.is_empty:
        return 0.0
    excess = simplified.difference(raw)
    tiny = 1e-12 * max(raw.area, 1e-300)
    if excess.is_empty or excess.area <= tiny:
        return 0.0
    # a zero-area piece (a degenerate hole ring of ``raw``, rounding where two cells touch) is no
    # wall: deep inside the area, it would push the whole path off the walls
    excess = shapely.union_all([g for g in shapely.get_parts(excess) if g.area > tiny])
    # a sliver lies between a chord and the wall's vertices: its deepest points are vertices
    pts = shapely.points(shapely.get_coordinates(excess))
    return float(shapely.distance(simplified.boundary, pts).max())


def _keep_ring_origins(raw: Polygon, out: Polygon, tolerance: float) -> Polygon:
    """Put back each ring's first vertex where GEOS (>= 3.12) dropped it out of tolerance.

    GEOS removes a ring's first vertex when it lies within the tolerance of the chord between its
    simplified neighbours, without re-checking the vertices already removed beside it: those then
    lie up to twice the tolerance off (0.17 m at 0.10 m on the shared maps). With the first vertex
    back, the ring is Douglas-Peucker's with a fixed origin, every input vertex within tolerance.
    """
    rings = []
    changed = False
    for r_raw, r_out in zip([raw.exterior, *raw.interiors], [out.exterior, *out.interiors], strict=True):
        a = np.asarray(r_raw.coords)[:-1]
        b = np.asarray(r_out.coords)[:-1]
        if (b == a[0]).all(axis=1).any():  # the first vertex is still there: nothing to undo
            rings.append(b)
            continue
        kept = np.isin(a[:, 0] + 1j * a[:, 1], b[:, 0] + 1j * b[:, 1])
        if not kept[0] and kept.sum() >= 2 and kept.sum() == len(b):  # kept: a subsequence of a
            after = int(np.argmax(kept))
            before = len(a) - 1 - int(np.argmax(kept[::-1]))
            span = np.vstack([a[before:], a[: after + 1]])
            if point_segment_distance(span, a[before], a[after]).max() > tolerance:
                kept[0] = True
                b = a[kept]
                changed = True
        rings.append(b)
    if not changed:
        return out
    fixed = Polygon(rings[0], rings[1:])
    return fixed if fixed.is_valid else out


def prepare_area(spec, base_dir: Path, start: tuple[float, float] | None = None,
                 frame: PlanningFrame | None = None) -> PreparedArea:
    """Load, validate (or repair), orient and simplify the mission's area, in the planning frame.

    The planning frame (:func:`covplan.frames.frame_for`: lon/lat projected to metres, far
    coordinates moved near the origin) is applied here, to the area and the start, and nowhere
    else; ``frame`` imposes one (a simulator's world in its area's frame). Validation reads the
    caller's coordinates, so that its messages name the vertices as the user gave them.
    """
    loaded = load_area(spec, base_dir, start)
    raw, source = loaded.polygon, loaded.source
    frame = _planning_frame(loaded, frame)
    poly = frame.geometry_to_local(raw) if not frame.is_identity else raw
    specks = loaded.specks if loaded.specks is not None else Polygon()
    exact = loaded.exact
    if not frame.is_identity:
        specks, exact = (None if g is None else frame.geometry_to_local(g) for g in (specks, exact))
    if loaded.native is not None and (frame.yaw, frame.pivot) == (loaded.yaw, loaded.pivot):
        # the map's own axes: its walls stay on the pixel grid (no rotation there and back)
        axes = PlanningFrame(frame.origin, frame.unit)
        poly = axes.geometry_to_local(loaded.native)
        specks, exact = (None if g is None else axes.geometry_to_local(g)
                         for g in (loaded.native_specks, loaded.native_exact))
    local_start = None if start is None else frame.to_local(np.asarray(start, dtype=float))[0]
    notes: list[str] = []
    if spec.repair and (not poly.is_valid or poly.area <= 0):
        poly, notes = repair_polygon(poly)
    else:
        validate_polygon(raw)
    if poly is not raw:
        validate_polygon(poly)
    poly = normalise(poly)
    n_before = len(poly.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in poly.interiors)
    unsimplified = poly
    simplifier = simplify_inside if spec.simplify == "inside" else simplify
    poly = simplifier(poly, spec.simplify_tolerance)
    n_after = len(poly.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in poly.interiors)
    if n_after != n_before:
        notes.append(f"Douglas-Peucker ({spec.simplify_tolerance} m): {n_before} -> {n_after} vertices")
    if frame.note():
        notes.append(frame.note())
    if local_start is not None and not frame.is_identity:
        _check_start(poly, local_start, start, frame)
    elif spec.polygon is not None and frame.crs is None:
        notes.extend(_degrees_hint(raw))
    return PreparedArea(poly, raw, notes, source, frame, local_start, specks if specks is not None else Polygon(),
                        exact if exact is not None else unsimplified)


def _planning_frame(loaded: LoadedArea, frame: PlanningFrame | None) -> PlanningFrame:
    """The frame of a loaded area: its own (:func:`frame_for`), or the one imposed, which must fit."""
    if frame is None:
        poly = loaded.native if loaded.native is not None else loaded.polygon
        coords = [np.asarray(r.coords) for r in (poly.exterior, *poly.interiors)]
        try:
            frame = frame_for(np.vstack(coords), loaded.crs)
        except FrameError as exc:
            raise MissionError(str(exc), field="area.crs") from None
        return dataclasses.replace(frame, yaw=loaded.yaw, pivot=loaded.pivot) if loaded.yaw else frame
    if loaded.crs != frame.crs and (loaded.crs is not None or frame.geographic):
        raise MissionError(f"this area is in {loaded.crs or 'metres (no CRS)'}, and it must be in the mission "
                           f"area's CRS ({frame.crs or 'metres, no CRS'}): set the same 'crs'", field="crs")
    return frame


def _check_start(area: Polygon, local: np.ndarray, given, frame: PlanningFrame) -> None:
    """Refuse a start far beyond the area: read in the area's CRS, it was given in another frame."""
    minx, miny, maxx, maxy = area.bounds
    reach = max(1000.0, 10.0 * math.hypot(maxx - minx, maxy - miny))
    d = area.distance(Point(local))
    if d > reach:
        crs = frame.crs or "the area's frame"
        raise MissionError(f"the start ({given[0]:g}, {given[1]:g}) lies {d / 1000:.3g} km from the area: "
                           f"the start is read in the area's coordinates ({crs}), give it in them", field="start")


def _degrees_hint(poly: Polygon) -> list[str]:
    """A note where an inline area in metres (no CRS) reads like lon/lat degrees."""
    minx, miny, maxx, maxy = poly.bounds
    span = max(maxx - minx, maxy - miny)
    far = max(abs(minx), abs(miny)) > 1.0
    if minx >= -180 and maxx <= 180 and miny >= -90 and maxy <= 90 and 0 < span < 0.01 and far:
        return [f"the area spans {span:.3g} m, {max(abs(minx), abs(miny)):.3g} m from the origin: if its "
                "coordinates are lon/lat degrees, set area.crs: EPSG:4326"]
    return []


# ----- occupancy-grid maps ----------------------------------------------------------------


def polygon_from_map(path: Path, spec, start: tuple[float, float] | None, meta=None) -> Polygon:
    """The free space of a map_server map that is connected to ``start``, as a polygon with holes,
    in the map's own axes (its origin's yaw not applied; ``start`` in them too).
    See :func:`map_free_space`, which also gives the specks this polygon leaves out."""
    return map_free_space(path, spec, start, meta).polygon


class MapFreeSpace(NamedTuple):
    """A map's free space as :func:`map_free_space` reads it."""

    polygon: Polygon  #: the free cells' edges, small obstacles filled: the area to plan over
    specks: BaseGeometry  #: the obstacles under ``min_hole_area`` it fills, as exact cells
    exact: Polygon  #: the same free cells exactly (cell edges), the specks as holes


def map_free_space(path: Path, spec, start: tuple[float, float] | None, meta=None) -> MapFreeSpace:
    """The free space of a map_server map connected to ``start``, in the map's own axes (its
    origin's yaw not applied; ``start`` in them too).

    Steps: free mask (unknown as obstacle unless told otherwise) -> morphological opening by
    ``clean_radius`` -> the 8-connected component holding the start (the largest one when the
    start is not on free space) -> its cells' edges (boundary and holes), holes smaller
    than ``min_hole_area`` filled (they come back apart as the specks: obstacles that make no
    cell but that a route must not run through) -> optional erosion (of the specks: growth).
    """
    import cv2
    from scipy import ndimage

    from covplan.area_update import cell_runs_polygon
    from covplan.grid import FREE, UNKNOWN, load_map, read_map_yaml

    grid = load_map(meta if meta is not None else read_map_yaml(path))
    st = grid.states()
    free = st == FREE if spec.unknown_as_obstacle else st <= UNKNOWN
    res = grid.resolution
    mask = free.astype(np.uint8)
    r = int(round(spec.clean_radius / res))
    if r > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        # the free cells the opening took next to what it kept come back: a room's corner cells
        # (a disc cannot reach into them, and the simplified outline would then cut a strip off
        # both walls), not the hairlines and noise it is for
        mask = mask & cv2.dilate(opened, np.ones((3, 3), np.uint8))
    labels, n = ndimage.label(mask, structure=np.ones((3, 3)))
    if n == 0:
        raise GeometryError(f"the map {path.name} has no free space left after cleaning")
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    chosen = int(np.argmax(sizes))
    if start is not None:
        ix, iy = grid.world_to_cell(np.array(start))[0]
        if 0 <= iy < labels.shape[0] and 0 <= ix < labels.shape[1] and labels[iy, ix] > 0:
            chosen = int(labels[iy, ix])
    comp = (labels == chosen).astype(np.uint8)
    exact = cell_runs_polygon(comp.astype(bool), grid.origin, res)
    # fill holes smaller than min_hole_area before tracing (cheaper than dropping rings later)
    holes_lab, nh = ndimage.label(1 - comp)
    specks: BaseGeometry = Polygon()
    if nh:
        hsizes = np.bincount(holes_lab.ravel()) * res * res
        border = np.unique(np.concatenate([holes_lab[0], holes_lab[-1], holes_lab[:, 0], holes_lab[:, -1]]))
        small = hsizes < spec.min_hole_area
        small[border] = False
        small[0] = False
        filled = small[holes_lab]
        comp[filled] = 1
        if filled.any():
            specks = cell_runs_polygon(filled, grid.origin, res)
    # the cells' own edges (not contours through their centres, which bevel every corner: plain
    # Douglas-Peucker then keeps one end of each bevel and tilts a square pillar by degrees)
    geom = exact if specks.is_empty else shapely.union(exact, specks, grid_size=res / 64)
    if not isinstance(geom, Polygon):  # cells touching at a corner only: joined, as 8-connected
        geom = geom.buffer(1e-6 * res, join_style="mitre")
    if spec.erode > 0:
        geom = geom.buffer(-spec.erode)
        exact = exact.buffer(-spec.erode, join_style="mitre")
        specks = specks.buffer(spec.erode, join_style="mitre")
    polys = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and g.area > 0]
    polys = [p for p in polys if p.area >= spec.min_component_area] or polys
    if not polys:
        raise GeometryError(f"the free space of {path.name} vanished after cleaning/erosion")
    poly = max(polys, key=lambda p: p.area)
    if start is not None:
        for p in polys:
            if p.covers(Point(start)):
                poly = p
                break
    if not poly.is_valid:
        poly = _largest(make_valid(poly))
    # the component is 8-connected, its cells' polygon 4-connected: cells touching at a corner
    # come apart; a micrometre's growth joins them (no robot passes such a corner either way)
    exact = exact.intersection(poly.buffer(res, join_style="mitre"))
    if not isinstance(exact, Polygon):
        exact = exact.buffer(1e-6 * res, join_style="mitre")
    exact = _largest(exact)
    return MapFreeSpace(poly, specks.intersection(poly) if not specks.is_empty else specks, exact)


def to_geojson_geometry(poly: Polygon) -> dict:
    return mapping(poly)
