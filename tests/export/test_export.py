"""Every export format round-trips: written, read back, compared with the run's path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from covplan.export import (
    ExportError,
    LocalProjection,
    export_run,
    is_lonlat_geojson,
    load_route,
    project_geojson_to_local,
    read_csv,
    read_geojson,
    read_gpx,
    read_kml,
    read_nav2,
    read_wkt,
    run_projection,
    vertex_headings,
)

TOL = 1e-6  # metres


def path_of(run_dir: Path) -> np.ndarray:
    doc = json.loads((run_dir / "path.geojson").read_text())
    f = next(f for f in doc["features"] if f["properties"]["role"] == "path")
    return np.asarray(f["geometry"]["coordinates"], float)


def metrics_of(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


def test_geojson_round_trip(plan_run: Path, tmp_path: Path) -> None:
    out = export_run(plan_run, "geojson", tmp_path / "p.geojson")
    np.testing.assert_allclose(read_geojson(out), path_of(plan_run), atol=TOL)
    doc = json.loads(out.read_text())
    roles = [f["properties"]["role"] for f in doc["features"]]
    assert roles[:2] == ["path", "start"] and set(roles[2:]) == {"segment"}
    orders = [f["properties"]["order"] for f in doc["features"][2:]]
    assert orders == sorted(orders)
    assert "covplan_local_frame" not in doc


def test_csv_round_trip_headings_and_kinds(plan_run: Path) -> None:
    out = export_run(plan_run, "csv")
    assert out == plan_run / "export" / "path.csv"
    assert out.read_text().splitlines()[0] == "x,y,heading,kind,segment,cell"
    pts, headings, kinds = read_csv(out)
    xy = path_of(plan_run)
    np.testing.assert_allclose(pts, xy, atol=TOL)
    assert len(kinds) == len(xy) and set(kinds) == {"sweep", "turn", "transit"}
    # headings: the direction of the edge leaving each vertex
    d = np.diff(xy, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-12
    np.testing.assert_allclose(headings[:-1][moving], np.arctan2(d[moving, 1], d[moving, 0]), atol=1e-12)
    # kinds: edge lengths per kind add up to the plan's sweep/turn/transit lengths
    m = metrics_of(plan_run)
    lengths = np.hypot(d[:, 0], d[:, 1])
    for kind in ("sweep", "turn", "transit"):
        got = sum(length for length, k in zip(lengths, kinds[:-1], strict=True) if k == kind)
        assert got == pytest.approx(m[f"{kind}_length_m"], abs=1e-6), kind


def test_wkt_round_trip(plan_run: Path) -> None:
    out = export_run(plan_run, "wkt")
    assert out.read_text().startswith("LINESTRING (")
    np.testing.assert_allclose(read_wkt(out), path_of(plan_run), atol=TOL)


def test_nav2_is_a_nav_msgs_path(plan_run: Path) -> None:
    out = export_run(plan_run, "nav2")
    doc = yaml.safe_load(out.read_text())
    # nav_msgs/msg/Path: std_msgs/Header header, geometry_msgs/PoseStamped[] poses (ROS 2 names)
    assert list(doc) == ["header", "poses"]
    assert list(doc["header"]) == ["stamp", "frame_id"] and doc["header"]["frame_id"] == "map"
    assert doc["header"]["stamp"] == {"sec": 0, "nanosec": 0}
    poses = doc["poses"]
    assert isinstance(poses, list) and len(poses) == len(path_of(plan_run))
    p0 = poses[0]
    assert list(p0) == ["header", "pose"] and list(p0["pose"]) == ["position", "orientation"]
    assert list(p0["pose"]["position"]) == ["x", "y", "z"]
    assert list(p0["pose"]["orientation"]) == ["x", "y", "z", "w"]
    pts, headings, frames = read_nav2(out)
    np.testing.assert_allclose(pts, path_of(plan_run), atol=TOL)
    assert set(frames) == {"map"}
    assert all(p["pose"]["position"]["z"] == 0.0 for p in poses)
    q = np.array([[p["pose"]["orientation"][k] for k in "xyzw"] for p in poses])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    expect = vertex_headings(path_of(plan_run))
    diff = (headings - expect + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(diff, 0.0, atol=1e-9)


def _ros_message(store, typename: str, value):
    """Build a rosbags message of ``typename`` from a plain dict, refusing any missing or extra field."""
    from rosbags.typesys.store import Nodetype

    _, fields = store.fielddefs[typename]
    names = [name for name, _ in fields]
    assert sorted(value) == sorted(names), (typename, sorted(value), names)
    kwargs = {}
    for name, (node, spec) in fields:
        v = value[name]
        if node == Nodetype.NAME:
            kwargs[name] = _ros_message(store, spec, v)
        elif node in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            (sub_node, sub), _ = spec
            assert sub_node == Nodetype.NAME
            kwargs[name] = [_ros_message(store, sub, item) for item in v]
        else:
            kwargs[name] = v
    return store.types[typename](**kwargs)


def test_nav2_path_is_read_by_ros_message_definitions(plan_run: Path) -> None:
    """The export builds and round-trips (CDR) as ROS 2 Humble's nav_msgs/msg/Path."""
    pytest.importorskip("rosbags", reason="needs rosbags (pure Python ROS message definitions)")
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    doc = yaml.safe_load(export_run(plan_run, "nav2").read_text())
    msg = _ros_message(store, "nav_msgs/msg/Path", doc)
    back = store.deserialize_cdr(store.serialize_cdr(msg, "nav_msgs/msg/Path"), "nav_msgs/msg/Path")
    assert back.header.frame_id == "map" and len(back.poses) == len(path_of(plan_run))
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in back.poses])
    np.testing.assert_allclose(xy, path_of(plan_run), atol=TOL)


def test_nav2_reader_accepts_the_older_pose_list(tmp_path: Path, plan_run: Path) -> None:
    doc = yaml.safe_load(export_run(plan_run, "nav2").read_text())
    old = tmp_path / "old.nav2.yaml"
    old.write_text(yaml.safe_dump(doc["poses"]))
    np.testing.assert_allclose(read_nav2(old)[0], path_of(plan_run), atol=TOL)


def test_route_kinds_follow_segments(plan_run: Path) -> None:
    route = load_route(plan_run)
    doc = json.loads((plan_run / "path.geojson").read_text())
    segs = [f for f in doc["features"] if f["properties"]["role"] == "segment"]
    assert set(s for s in route.segments if s is not None) == {f["properties"]["order"] for f in segs}
    assert route.kinds[0] == segs[0]["properties"]["kind"]


@pytest.mark.parametrize("fmt", ["kml", "gpx"])
def test_kml_gpx_need_geographic_input(plan_run: Path, fmt: str) -> None:
    with pytest.raises(ExportError, match="needs geographic coordinates.*inline polygon in metres"):
        export_run(plan_run, fmt)


def test_unknown_format(plan_run: Path) -> None:
    with pytest.raises(ExportError, match="unknown export format 'shp'"):
        export_run(plan_run, "shp")


# ----- geographic areas -------------------------------------------------------------------

LON0, LAT0 = 11.5755, 48.1372  # a 60 m x 40 m field


def lonlat_area(tmp_path: Path) -> Path:
    dlon, dlat = 60 / (111_320 * math.cos(math.radians(LAT0))), 40 / 110_574
    ring = [[LON0, LAT0], [LON0 + dlon, LAT0], [LON0 + 1.1 * dlon, LAT0 + 0.6 * dlat],
            [LON0 + 0.5 * dlon, LAT0 + dlat], [LON0, LAT0 + 0.6 * dlat], [LON0, LAT0]]
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "field"}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]}
    p = tmp_path / "field.geojson"
    p.write_text(json.dumps(doc))
    return p


@pytest.fixture(scope="module")
def geo_run(tmp_path_factory) -> Path:
    """A run planned in the local metric frame of a lon/lat GeoJSON area.

    Until the area loader projects lon/lat GeoJSON itself, the test does what it will do: project
    with :func:`project_geojson_to_local`, plan in metres, record the lon/lat file as the area.
    """
    from rundirs import make_plan_run, tiny_mission

    d = tmp_path_factory.mktemp("geo_run")
    src = lonlat_area(d)
    local, _ = project_geojson_to_local(json.loads(src.read_text()))
    ring = local["features"][0]["geometry"]["coordinates"][0][:-1]
    mission = tiny_mission([list(map(float, c)) for c in ring], name="field")
    mission["start"] = ring[0]
    mission["robot"]["coverage_width"] = 2.0
    make_plan_run(d, mission, figures=False)
    resolved = yaml.safe_load((d / "mission.resolved.yaml").read_text())
    resolved["area"] = {"file": str(src), "feature": None}
    (d / "mission.resolved.yaml").write_text(yaml.safe_dump(resolved))
    return d


def test_lonlat_detection(tmp_path: Path) -> None:
    doc = json.loads(lonlat_area(tmp_path).read_text())
    assert is_lonlat_geojson(doc)
    metric = {"type": "Polygon", "coordinates": [[[0, 0], [12, 0], [12, 8], [0, 8], [0, 0]]]}
    assert not is_lonlat_geojson(metric)
    assert not is_lonlat_geojson({**doc, "crs": {"type": "name", "properties": {"name": "EPSG:32632"}}})
    big = {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]]}
    assert is_lonlat_geojson({**big, "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}})


def test_local_projection_is_metric(tmp_path: Path) -> None:
    from pyproj import Geod

    doc = json.loads(lonlat_area(tmp_path).read_text())
    local, proj = project_geojson_to_local(doc)
    ll = np.asarray(doc["features"][0]["geometry"]["coordinates"][0])
    xy = np.asarray(local["features"][0]["geometry"]["coordinates"][0])
    _, _, dist = Geod(ellps="WGS84").inv(ll[:-1, 0], ll[:-1, 1], ll[1:, 0], ll[1:, 1])
    np.testing.assert_allclose(np.hypot(*np.diff(xy, axis=0).T), dist, rtol=1e-6)
    assert abs(xy[:, 0].mean()) < 60 and abs(xy[:, 1].mean()) < 40  # centred near the origin
    np.testing.assert_allclose(proj.to_lonlat(xy), ll, atol=1e-11)
    assert LocalProjection.from_proj(proj.proj) == proj


@pytest.mark.parametrize(("fmt", "reader"), [("kml", read_kml), ("gpx", read_gpx), ("geojson", read_geojson)])
def test_geographic_round_trip(geo_run: Path, fmt: str, reader) -> None:
    out = export_run(geo_run, fmt)
    lonlat = reader(out)
    assert np.all(np.abs(lonlat[:, 0] - LON0) < 0.01) and np.all(np.abs(lonlat[:, 1] - LAT0) < 0.01)
    proj, source = run_projection(geo_run)
    assert proj is not None and source.endswith("field.geojson")
    np.testing.assert_allclose(proj.to_local(lonlat), path_of(geo_run), atol=TOL)


def test_kml_gpx_have_the_start(geo_run: Path) -> None:
    import xml.etree.ElementTree as ET

    proj, _ = run_projection(geo_run)
    start = json.loads((geo_run / "path.geojson").read_text())["features"][1]["geometry"]["coordinates"]
    kml = ET.parse(export_run(geo_run, "kml")).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    pt = kml.find(".//k:Placemark[k:name='start']/k:Point/k:coordinates", ns).text.split(",")
    np.testing.assert_allclose(proj.to_local(np.array([[float(pt[0]), float(pt[1])]]))[0], start, atol=TOL)
    gpx = ET.parse(export_run(geo_run, "gpx")).getroot()
    wpt = gpx.find("{http://www.topografix.com/GPX/1/1}wpt")
    np.testing.assert_allclose(proj.to_local(np.array([[float(wpt.get("lon")), float(wpt.get("lat"))]]))[0],
                               start, atol=TOL)


def test_recorded_crs_wins(plan_run: Path, tmp_path: Path) -> None:
    import shutil

    d = tmp_path / "run"
    shutil.copytree(plan_run, d)
    resolved = yaml.safe_load((d / "mission.resolved.yaml").read_text())
    resolved["area"]["crs"] = LocalProjection(LON0, LAT0).proj
    (d / "mission.resolved.yaml").write_text(yaml.safe_dump(resolved))
    lonlat = read_gpx(export_run(d, "gpx"))
    np.testing.assert_allclose(LocalProjection(LON0, LAT0).to_local(lonlat), path_of(d), atol=TOL)


def test_export_command(plan_run: Path, tmp_path: Path) -> None:
    from covplan.commands.export import command

    out = tmp_path / "route.csv"
    res = CliRunner().invoke(command, [str(plan_run), "--format", "csv", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == str(out) and out.exists()
    res = CliRunner().invoke(command, [str(plan_run), "--format", "shp"])
    assert res.exit_code == 2 and "shp" in res.output
    res = CliRunner().invoke(command, [str(plan_run), "--format", "kml"])
    assert isinstance(res.exception, ExportError)
