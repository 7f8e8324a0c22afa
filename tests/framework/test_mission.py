"""Mission files: the example is accepted, and every error class names file, line and field."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from covplan.errors import MissionError
from covplan.mission import load_mission

REPO = Path(__file__).resolve().parents[2]

ISSUE_EXAMPLE = """\
name: demo-room
seed: 7
area:
  polygon: [[0, 0], [12, 0], [12, 8], [6, 8], [6, 5], [0, 5]]   # outer boundary, metres
  holes: [[[2, 1], [3, 1], [3, 2], [2, 2]]]                     # optional obstacles
start: [0, 0]
robot:
  plugin: simulated
  coverage_width: 0.5        # swath width in metres; sweep spacing defaults to it
decomposition: {plugin: msa_ear_clip}
stitching: {plugin: modified_tsp}
transit: {plugin: ompl}
slam: {plugin: particle_filter}
"""


# the issue's example selects the ompl transit: without that extra the mission is refused
needs_ompl = pytest.mark.skipif(importlib.util.find_spec("ompl") is None,
                                reason="needs the 'ompl' extra: pip install 'covplan-slam[ompl]'")


def write(tmp_path: Path, text: str, name: str = "m.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@needs_ompl
def test_issue_example_is_accepted(tmp_path, registry):
    m = load_mission(write(tmp_path, ISSUE_EXAMPLE), registry)
    assert m.name == "demo-room" and m.seed == 7
    assert m.robot.coverage_width == 0.5 and m.robot.spacing == 0.5
    assert m.stage("transit").plugin == "ompl"
    assert m.area.holes == [[(2, 1), (3, 1), (3, 2), (2, 2)]]


def _error(tmp_path, registry, text: str) -> MissionError:
    path = write(tmp_path, text)
    with pytest.raises(MissionError) as info:
        load_mission(path, registry)
    err = info.value
    assert err.file == str(path)
    return err


def test_misspelled_key_names_line_field_and_suggestion(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("  coverage_width: 0.5", "  coverage_widht: 0.5"))
    assert err.line == 9 and err.field == "robot.coverage_widht"
    assert "unknown key" in err.message and "did you mean 'coverage_width'" in err.message


def test_misspelled_top_level_key_suggests(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("seed: 7", "sead: 7"))
    assert err.line == 2 and "did you mean 'seed'" in err.message


def test_missing_key(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("name: demo-room\n", ""))
    assert err.field == "name" and "missing" in err.message


def test_wrong_type_names_the_line(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("coverage_width: 0.5", "coverage_width: wide"))
    assert err.line == 9 and err.field == "robot.coverage_width"


def test_wrong_vertex_type_points_into_the_polygon(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("[12, 8], [6, 8]", "[12, x], [6, 8]"))
    assert err.line == 4 and err.field.startswith("area.polygon[2]")


def test_unknown_plugin_lists_installed(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("{plugin: modified_tsp}", "{plugin: modifed_tsp}"))
    assert err.line == 11 and err.field == "stitching.plugin"
    assert "modified_tsp" in err.message and "installed" in err.message


@needs_ompl
def test_unknown_plugin_option_names_plugin_and_option(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("{plugin: ompl}", "{plugin: ompl, bogus_option: 3}"))
    assert err.line == 12 and err.field == "transit.bogus_option"
    assert "'ompl'" in err.message and "bogus_option" in err.message


def test_invalid_plugin_option_value(tmp_path, registry):
    err = _error(tmp_path, registry, ISSUE_EXAMPLE.replace("{plugin: msa_ear_clip}", "{plugin: bcd, angle_deg: [1]}"))
    assert err.field.startswith("decomposition.angle_deg") and err.line == 10


def test_not_yaml(tmp_path, registry):
    err = _error(tmp_path, registry, "name: x\narea: {polygon: [[0, 0]\n")
    assert err.line is not None and "YAML" in err.message


def test_unreadable_file(tmp_path, registry):
    with pytest.raises(MissionError) as info:
        load_mission(tmp_path / "absent.yaml", registry)
    assert "cannot read" in info.value.message


def test_area_file_missing_is_reported_at_its_line(tmp_path, registry):
    from covplan.planner import prepare

    text = ISSUE_EXAMPLE.replace(
        "  polygon: [[0, 0], [12, 0], [12, 8], [6, 8], [6, 5], [0, 5]]   # outer boundary, metres\n"
        "  holes: [[[2, 1], [3, 1], [3, 2], [2, 2]]]                     # optional obstacles\n",
        "  file: rooms/absent.geojson\n",
    )
    m = load_mission(write(tmp_path, text), registry)
    with pytest.raises(MissionError) as info:
        prepare(m)
    assert info.value.line == 4 and info.value.field == "area.file" and "cannot read" in info.value.message


def test_malformed_polygon_names_the_edges(tmp_path, registry):
    from covplan.planner import prepare

    bowtie = ISSUE_EXAMPLE.replace("[[0, 0], [12, 0], [12, 8], [6, 8], [6, 5], [0, 5]]", "[[0, 0], [12, 8], [12, 0], [0, 8]]")
    bowtie = bowtie.replace("  holes: [[[2, 1], [3, 1], [3, 2], [2, 2]]]                     # optional obstacles\n", "")
    m = load_mission(write(tmp_path, bowtie), registry)
    with pytest.raises(MissionError) as info:
        prepare(m)
    err = info.value
    assert err.line == 4 and err.field == "area.polygon"
    assert "Self-intersection" in err.message and "edge 0-1" in err.message and "edge 2-3" in err.message


def test_geojson_area_relative_to_mission(tmp_path, registry):
    from covplan.planner import prepare

    (tmp_path / "rooms").mkdir()
    (tmp_path / "rooms" / "lab.geojson").write_text(json.dumps({
        "type": "FeatureCollection",
        "features": [{"type": "Feature", "properties": {"id": "lab"},
                      "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 3], [0, 3], [0, 0]]]}}],
    }))
    text = "name: lab\narea: {file: rooms/lab.geojson, feature: lab}\nrobot: {coverage_width: 0.5}\n"
    m = load_mission(write(tmp_path, text), registry)
    assert prepare(m).polygon.area == pytest.approx(12.0)


def test_wkt_area(tmp_path, registry):
    from covplan.planner import prepare

    (tmp_path / "a.wkt").write_text("POLYGON ((0 0, 5 0, 5 5, 0 5, 0 0), (1 1, 1 2, 2 2, 2 1, 1 1))")
    m = load_mission(write(tmp_path, "name: w\narea: {file: a.wkt}\n"), registry)
    poly = prepare(m).polygon
    assert poly.area == pytest.approx(24.0) and len(poly.interiors) == 1
    assert poly.exterior.is_ccw and not poly.interiors[0].is_ccw


def test_cli_validate_broken_mission_exits_2_with_line(tmp_path):
    path = write(tmp_path, ISSUE_EXAMPLE.replace("coverage_width: 0.5", "coverage_width: -1"))
    proc = subprocess.run([sys.executable, "-m", "covplan.cli", "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert f"{path}:9" in proc.stderr and "robot.coverage_width" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_every_mission_in_the_repo_is_valid(registry):
    missions = [p for p in sorted((REPO / "missions").rglob("*.yaml")) if _is_mission(p)]
    assert missions, "no missions found"
    for p in missions:
        load_mission(p, registry)


def _is_mission(p: Path) -> bool:
    import yaml

    data = yaml.safe_load(p.read_text())
    return isinstance(data, dict) and "area" in data and "name" in data


def test_schema_is_json_schema():
    from covplan.mission import mission_schema

    s = mission_schema()
    assert s["type"] == "object" and "area" in s["properties"] and "name" in s["required"]


def test_parse_assignments_reads_yaml_scalars_and_names_a_bad_item():
    from covplan.yamlfile import parse_assignments

    assert parse_assignments(["particles=50", "sameSide=true", "name=a:b", "empty="]) == {
        "particles": 50, "sameSide": True, "name": "a:b", "empty": ""}
    with pytest.raises(ValueError, match="'particles50'"):
        parse_assignments(["particles50"])
