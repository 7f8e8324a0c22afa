"""Coordinate frames: far (UTM-like) coordinates plan exactly like the same area at the origin,
lon/lat areas and starts are projected, the outputs are written back in the caller's frame."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon

from covplan.errors import MissionError
from covplan.frames import WGS84, PlanningFrame, frame_for, local_tmerc, transform
from covplan.mission import load_mission
from covplan.outputs import caller_frame_collections, write_plan_outputs
from covplan.planner import plan_mission

TOL_M = 1e-6


def _mission(polygon, holes=(), start=None, crs=None, **extra) -> dict:
    area: dict = {"polygon": [list(map(float, p)) for p in polygon]}
    if holes:
        area["holes"] = [[list(map(float, p)) for p in h] for h in holes]
    if crs is not None:
        area["crs"] = crs
    m = {"name": "frames", "seed": 3, "area": area, "robot": {"coverage_width": 0.5}, **extra}
    if start is not None:
        m["start"] = [float(start[0]), float(start[1])]
    return m


def _path(doc: dict) -> np.ndarray:
    f = next(f for f in doc["features"] if f["properties"]["role"] == "path")
    return np.asarray(f["geometry"]["coordinates"], float)


def _outside_length(route: np.ndarray, area: Polygon) -> float:
    return float(LineString(route).difference(area).length)


# ----- the transform ------------------------------------------------------------------------


def test_small_coordinates_keep_the_identity_frame():
    frame = frame_for(np.array([[0.0, 0.0], [12.0, 8.0]]))
    assert frame.is_identity and frame.note() is None


def test_far_coordinates_are_moved_by_a_round_origin_and_back_exactly():
    pts = np.array([[512_345.678, 5_123_456.789], [512_400.5, 5_123_500.25]])
    frame = frame_for(pts)
    assert frame.origin == (512_000.0, 5_123_000.0)
    local = frame.to_local(pts)
    assert np.abs(local).max() < 1000
    np.testing.assert_array_equal(frame.to_output(local), pts)  # the subtraction is exact


def test_a_us_foot_crs_is_planned_in_metres():
    frame = frame_for(np.array([[1_000_000.0, 200_000.0], [1_000_100.0, 200_100.0]]), "EPSG:2263")
    local = frame.to_local(np.array([[1_000_000.0, 200_000.0], [1_000_100.0, 200_000.0]]))
    assert math.isclose(local[1, 0] - local[0, 0], 100 * 0.3048006096, rel_tol=1e-9)


# ----- UTM-like offsets: the property ---------------------------------------------------------


@st.composite
def star_polygons(draw):
    """A star polygon, rotated and scaled, with an optional hole, its vertices on a grid of
    2^-20 m (so that a UTM-like offset of whole metres adds to them exactly)."""
    n = draw(st.integers(5, 14))
    radii = draw(st.lists(st.floats(4.0, 10.0), min_size=n, max_size=n))
    angle = draw(st.floats(0.0, 2 * math.pi))
    scale = draw(st.floats(0.6, 2.0))
    corner = np.array([draw(st.floats(0.0, 500.0)), draw(st.floats(0.0, 500.0))])
    t = 2 * math.pi * np.arange(n) / n
    ring = np.column_stack((np.cos(t), np.sin(t))) * np.asarray(radii)[:, None]
    c, s = math.cos(angle), math.sin(angle)
    ring = ring @ np.array([[c, s], [-s, c]]) * scale
    holes = []
    if draw(st.booleans()):
        holes = [np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * 0.8 * scale]
    shift = corner - ring.min(axis=0)
    snap = 2.0**20
    return np.round((ring + shift) * snap) / snap, [np.round((h + shift) * snap) / snap for h in holes]


#: UTM-like offsets: whole kilometres of easting and northing (zone-wide eastings, both hemispheres)
UTM_OFFSETS = st.tuples(st.integers(166, 834), st.integers(1_000, 9_300)).map(lambda km: (km[0] * 1e3, km[1] * 1e3))
#: any offset of that size, not a round number
ANY_OFFSETS = st.tuples(st.floats(166_000.0, 834_000.0), st.floats(1_000_000.0, 9_300_000.0))
PROPERTY = settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow],
                    phases=[Phase.explicit, Phase.generate])


def _plans(ring, holes, off):
    origin_plan = plan_mission(_mission(ring, holes, start=ring[0]))
    far_ring, far_holes = ring + off, [h + off for h in holes]
    far_plan = plan_mission(_mission(far_ring, far_holes, start=far_ring[0]))
    return origin_plan, far_plan, Polygon(far_ring, far_holes)


@PROPERTY
@given(shape=star_polygons(), offset=UTM_OFFSETS)
def test_utm_offsets_plan_exactly_like_the_origin(shape, offset):
    ring, holes = shape
    off = np.asarray(offset)
    origin_plan, far_plan, given_far = _plans(ring, holes, off)
    assert far_plan.frame.origin == tuple(off)  # the local frame is the caller's minus the offset
    docs = caller_frame_collections(far_plan)
    route = _path(docs["path.geojson"])
    np.testing.assert_allclose(far_plan.path, origin_plan.path, atol=TOL_M)
    np.testing.assert_allclose(route, origin_plan.path + off, atol=TOL_M)
    assert far_plan.metrics["outside_ratio"] == pytest.approx(origin_plan.metrics["outside_ratio"], abs=1e-9)
    assert _outside_length(route, given_far) <= _outside_length(origin_plan.path, Polygon(ring, holes)) + TOL_M
    cells = [shapely.geometry.shape(f["geometry"]) for f in docs["cells.geojson"]["features"]]
    every = origin_plan.decomposition  # cells.geojson holds the unswept cells too
    assert len(cells) == len(every)
    assert sum(c.area for c in cells) == pytest.approx(sum(c.area for c in every), rel=1e-9)


@PROPERTY
@given(shape=star_polygons(), offset=ANY_OFFSETS)
def test_any_far_offset_keeps_the_route_inside(shape, offset):
    """Offsets that are no round number: the far area itself differs from the origin one by the
    rounding of its coordinates (1e-10 m), so the plan may differ where a decision sits on a
    tie; it stays inside the area and covers it as the origin plan does."""
    ring, holes = shape
    off = np.asarray(offset)
    origin_plan, far_plan, given_far = _plans(ring, holes, off)
    route = _path(caller_frame_collections(far_plan)["path.geojson"])
    assert _outside_length(route, given_far) <= _outside_length(origin_plan.path, Polygon(ring, holes)) + 1e-3
    if far_plan.metrics.get("auto_choice") == origin_plan.metrics.get("auto_choice"):
        assert far_plan.metrics["outside_ratio"] <= origin_plan.metrics["outside_ratio"] + 1e-3
    else:  # another candidate won the tie: a perimeter pass's swath overlaps the walls by design
        assert far_plan.metrics["outside_ratio"] <= 0.02
    assert far_plan.metrics["coverage_ratio"] == pytest.approx(origin_plan.metrics["coverage_ratio"], abs=2e-3)


def test_utm_room_keeps_its_wall_inset(tmp_path):
    """The demo room at UTM coordinates: none of the route outside (the inset was lost to
    float precision), and every output in the caller's frame."""
    room = np.array([[0, 0], [12, 0], [12, 8], [6, 8], [6, 5], [0, 5]], float)
    hole = np.array([[2, 1], [3, 1], [3, 2], [2, 2]], float)
    off = np.array([500_000.0, 5_000_000.0])
    plan = plan_mission(_mission(room + off, [hole + off], start=off))
    write_plan_outputs(tmp_path, plan, {"name": "utm"})
    doc = json.loads((tmp_path / "path.geojson").read_text())
    route = _path(doc)
    assert np.all(route[:, 0] >= off[0]) and np.all(route[:, 1] >= off[1])
    assert _outside_length(route, Polygon(room + off, [hole + off])) < TOL_M
    assert plan.metrics["outside_ratio"] < 0.005
    assert doc["covplan_frame"]["planning_origin"] == [500_000.0, 5_000_000.0]
    start = next(f for f in doc["features"] if f["properties"]["role"] == "start")
    assert start["geometry"]["coordinates"] == [500_000.0, 5_000_000.0]
    cells = json.loads((tmp_path / "cells.geojson").read_text())["features"]
    union = shapely.union_all([shapely.geometry.shape(f["geometry"]) for f in cells])
    assert union.symmetric_difference(Polygon(room + off, [hole + off])).area < 1e-6
    assert not (tmp_path / "path.wgs84.geojson").exists()  # no CRS: no lon/lat


# ----- geographic areas ------------------------------------------------------------------


LON0, LAT0 = 5.66, 51.98  # a 69 m x 67 m field


def _field_lonlat() -> np.ndarray:
    dlon, dlat = 69 / (111_320 * math.cos(math.radians(LAT0))), 67 / 111_250
    return np.array([[LON0, LAT0], [LON0 + dlon, LAT0], [LON0 + dlon, LAT0 + dlat], [LON0, LAT0 + dlat]])


def _field_file(tmp_path: Path) -> Path:
    ring = _field_lonlat().tolist()
    doc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"name": "field"},
           "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]}}]}
    p = tmp_path / "field.geojson"
    p.write_text(json.dumps(doc))
    return p


def _lonlat_mission(tmp_path: Path, area: dict, start) -> Path:
    m = {"name": "field", "area": area, "start": [float(v) for v in start], "robot": {"coverage_width": 2.0}}
    p = tmp_path / "field.yaml"
    p.write_text(yaml.safe_dump(m))
    return p


@pytest.mark.parametrize("how", ["file", "inline"])
def test_lonlat_start_is_projected_like_the_area(tmp_path, how):
    ring = _field_lonlat()
    area = ({"file": str(_field_file(tmp_path))} if how == "file"
            else {"polygon": ring.tolist(), "crs": "EPSG:4326"})  # noqa: E501
    plan = plan_mission(load_mission(_lonlat_mission(tmp_path, area, ring[0])))
    assert plan.frame.geographic
    local_corner = plan.frame.to_local(ring[:1])[0]
    np.testing.assert_allclose(plan.path[0], local_corner, atol=1e-9)  # starts at the south-west corner
    assert plan.area.area == pytest.approx(69 * 67, rel=0.01)
    assert plan.metrics["coverage_ratio"] > 0.95


def test_inline_and_file_lonlat_give_the_same_plan(tmp_path):
    ring = _field_lonlat()
    a = plan_mission(load_mission(_lonlat_mission(tmp_path, {"file": str(_field_file(tmp_path))}, ring[0])))
    b = plan_mission(load_mission(_lonlat_mission(tmp_path, {"polygon": ring.tolist(), "crs": 4326}, ring[0])))
    np.testing.assert_allclose(a.path, b.path, atol=1e-9)


def test_lonlat_mission_writes_rfc7946_beside_metre_files(tmp_path):
    ring = _field_lonlat()
    m = load_mission(_lonlat_mission(tmp_path, {"polygon": ring.tolist(), "crs": "EPSG:4326"}, ring[0]))
    plan = plan_mission(m)
    out = tmp_path / "run"
    write_plan_outputs(out, plan, m.resolved("test"))
    metres = json.loads((out / "path.geojson").read_text())
    lonlat = json.loads((out / "path.wgs84.geojson").read_text())
    assert "crs" not in lonlat  # RFC 7946: WGS84 lon/lat, no crs member
    assert metres["crs"]["properties"]["name"] == plan.frame.projection
    assert metres["covplan_frame"]["input_crs"] == "EPSG:4326"
    ll = _path(lonlat)
    np.testing.assert_allclose(ll[0], ring[0], atol=1e-9)
    np.testing.assert_allclose(transform(ll, WGS84, metres["crs"]["properties"]["name"]), _path(metres), atol=1e-6)
    cells = json.loads((out / "cells.wgs84.geojson").read_text())["features"]
    for f in cells:
        assert Polygon(f["geometry"]["coordinates"][0]).exterior.is_ccw  # right-hand rule
    from covplan.export import export_run, read_gpx

    gpx = read_gpx(export_run(out, "gpx"))
    np.testing.assert_allclose(gpx, ll, atol=1e-9)


def test_metre_start_with_a_lonlat_area_is_refused_at_its_line(tmp_path):
    ring = _field_lonlat()
    p = _lonlat_mission(tmp_path, {"polygon": ring.tolist(), "crs": "EPSG:4326"}, [350.0, 20.0])
    with pytest.raises(MissionError) as info:
        load_mission(p)
    e = info.value
    assert e.field == "start" and e.file == str(p)
    assert p.read_text().splitlines()[e.line - 1].startswith("start:")
    # a start in lon/lat range but thousands of km away: also refused, when planning
    p = _lonlat_mission(tmp_path, {"file": str(_field_file(tmp_path))}, [12.0, 30.0])
    with pytest.raises(MissionError) as info:
        plan_mission(load_mission(p))
    assert info.value.field == "start" and "km from the area" in str(info.value)


def test_bad_crs_names_file_line_and_field(tmp_path):
    ring = _field_lonlat()
    p = _lonlat_mission(tmp_path, {"polygon": ring.tolist(), "crs": "EPSG:99999"}, ring[0])
    with pytest.raises(MissionError) as info:
        load_mission(p)
    e = info.value
    assert e.field == "area.crs" and e.file == str(p) and "EPSG:99999" in e.message
    assert p.read_text().splitlines()[e.line - 1].strip().startswith("crs:")


def test_bad_crs_in_a_geojson_names_the_file(tmp_path):
    doc = json.loads(_field_file(tmp_path).read_text())
    doc = {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "EPSG:nope"}},
           "features": doc["features"]}
    f = tmp_path / "bad.geojson"
    f.write_text(json.dumps(doc, indent=1))
    with pytest.raises(MissionError) as info:
        plan_mission(load_mission(_lonlat_mission(tmp_path, {"file": str(f)}, _field_lonlat()[0])))
    assert info.value.file == str(f) and info.value.field == "crs" and info.value.line == 3


def test_lonlat_beyond_range_is_refused():
    with pytest.raises(MissionError) as info:
        plan_mission(_mission([[500000, 0], [500010, 0], [500010, 10]], crs="EPSG:4326"))
    assert info.value.field == "area.crs" and "lon/lat range" in str(info.value)


def test_projected_crs_writes_lonlat_too(tmp_path):
    """An area in UTM zone 31N with its CRS: outputs in UTM, saying so, and in lon/lat."""
    ll = _field_lonlat()
    utm = transform(ll, WGS84, "EPSG:32631")
    plan = plan_mission(_mission(utm, start=utm[0], crs="EPSG:32631"))
    assert plan.frame.origin != (0.0, 0.0)
    docs = caller_frame_collections(plan)
    assert docs["path.geojson"]["crs"]["properties"]["name"] == "urn:ogc:def:crs:EPSG::32631"
    np.testing.assert_allclose(_path(docs["path.geojson"])[0], utm[0], atol=1e-9)
    np.testing.assert_allclose(_path(docs["path.wgs84.geojson"])[0], ll[0], atol=1e-9)


def test_world_in_another_crs_is_refused(tmp_path):
    from covplan.area import prepare_area
    from covplan.mission import AreaSpec

    frame = PlanningFrame(crs=WGS84, projection=local_tmerc(LON0, LAT0))
    with pytest.raises(MissionError, match="CRS"):
        prepare_area(AreaSpec(polygon=[(0, 0), (5, 0), (5, 5)]), tmp_path, frame=frame)


# ----- a real field: project, plan, write lon/lat, read back ------------------------------------


def test_real_field_round_trips_through_lonlat(tmp_path, shared_data):
    """A Fields2Cover field (stored in local UTM metres, zone in ``projected_via``) placed back in
    its UTM zone, written as RFC 7946 lon/lat, planned from that file, written in lon/lat, read
    back: the area and the route agree to 1 mm (1e-8 degree is about 1 mm)."""
    src = shared_data("areas", "fields2cover_fields.geojson")
    feats = json.loads(src.read_text())["features"]
    feat = next(f for f in feats if f["properties"].get("real_world") and f["properties"].get("projected_via"))
    zone = feat["properties"]["projected_via"]
    rings = [np.asarray(r, float) for r in feat["geometry"]["coordinates"]]
    easting, northing = 500_000.0, 5_800_000.0  # inside the zone; the stored bbox min is at (0, 0)
    lonlat_rings = [transform(r + [easting, northing], zone, WGS84) for r in rings]
    area_file = tmp_path / "field.geojson"
    area_file.write_text(json.dumps({"type": "FeatureCollection", "features": [{
        "type": "Feature", "properties": {"id": feat["properties"]["id"]},
        "geometry": {"type": "Polygon", "coordinates": [r.tolist() for r in lonlat_rings]}}]}))
    m = {"name": "field", "area": {"file": str(area_file)}, "start": lonlat_rings[0][0].tolist(),
         "robot": {"coverage_width": 3.0}, "decomposition": "bcd"}
    mission = load_mission(m)
    plan = plan_mission(mission)
    out = tmp_path / "run"
    write_plan_outputs(out, plan, mission.resolved("test"))
    # the area: lon/lat -> local metres -> lon/lat, to 1e-9 degree (0.1 mm)
    for ring in lonlat_rings:
        np.testing.assert_allclose(plan.frame.to_lonlat(plan.frame.to_local(ring)), ring, atol=1e-9, rtol=0)
    # the cells: the lon/lat file read back is the metre file to 1 mm, and covers the area given
    cells_ll = json.loads((out / "cells.wgs84.geojson").read_text())["features"]
    cells_m = json.loads((out / "cells.geojson").read_text())["features"]
    assert len(cells_ll) == len(cells_m) == len(plan.decomposition)  # unswept cells listed too
    for a, b in zip(cells_ll, cells_m, strict=True):
        back = plan.frame.to_local(np.asarray(a["geometry"]["coordinates"][0]))
        assert np.abs(back - np.asarray(b["geometry"]["coordinates"][0])).max() < 1e-3
    union = shapely.union_all([shapely.geometry.shape(f["geometry"]) for f in cells_ll])
    local_given = plan.frame.geometry_to_local(Polygon(lonlat_rings[0], lonlat_rings[1:]))
    # the cells partition the area simplified at 0.1 m: within that of the given outline
    assert plan.frame.geometry_to_local(union).symmetric_difference(local_given).area < 0.1 * local_given.length
    # the route: metre file and lon/lat file agree to 1 mm, the start is the given corner
    route_ll = _path(json.loads((out / "path.wgs84.geojson").read_text()))
    route_m = _path(json.loads((out / "path.geojson").read_text()))
    back = plan.frame.to_local(route_ll)
    assert np.abs(back - route_m).max() < 1e-3
    np.testing.assert_allclose(route_ll[0], lonlat_rings[0][0], atol=1e-8)
    # lengths in the local frame are true ground lengths (to 1e-6)
    from pyproj import Geod

    _, _, geod = Geod(ellps="WGS84").inv(route_ll[:-1, 0], route_ll[:-1, 1], route_ll[1:, 0], route_ll[1:, 1])
    assert float(np.sum(geod)) == pytest.approx(plan.metrics["path_length_m"], rel=1e-5)
    assert plan.metrics["outside_ratio"] < 0.02


def test_online_records_are_written_in_the_caller_frame(tmp_path):
    """trajectory.csv rows and event poses go through the plan's frame (a map's yaw turns them)."""
    from covplan.online import TrajectoryWriter

    frame = PlanningFrame(origin=(500_000.0, 5_000_000.0), yaw=math.pi / 2, pivot=(1.0, 0.0))
    w = TrajectoryWriter(tmp_path / "trajectory.csv", frame)
    w.write((0.5, 2.0, 0.0, 0.1, 2.0, 1.0, 0.2, 0.3, 0.0))
    w.close()
    row = [float(v) for v in (tmp_path / "trajectory.csv").read_text().splitlines()[1].split(",")]
    out, th = frame.poses_to_output(np.array([[2.0, 0.0], [2.0, 1.0]]), np.array([0.1, 0.2]))
    np.testing.assert_allclose(row[1:3], out[0], atol=1e-4)
    np.testing.assert_allclose(row[4:6], out[1], atol=1e-4)
    np.testing.assert_allclose([row[3], row[6]], th, atol=1e-5)
    np.testing.assert_allclose(frame.from_output(out), [[2.0, 0.0], [2.0, 1.0]], atol=1e-9)
    rec = frame.records_to_output([{"t": 1.0, "est": [2.0, 0.0, 0.1], "true": None}], ("est", "true"))[0]
    np.testing.assert_allclose(rec["est"], [*out[0], th[0]], atol=1e-9)
    assert rec["true"] is None and rec["t"] == 1.0
