"""Study validation: every error names the file, the YAML line and the field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from covplan.ablate import expand_grid, load_study, validate_grid
from covplan.errors import MissionError

GOOD = """\
name: v
base: missions/base.yaml
areas: [areas/*.geojson]
seeds: [1, 2]
axes:
  decomposition.plugin: [whole, sleepy]
  robot.coverage_width: [0.5, 1.0]
metrics: [path_length_m]
"""


def _error(path: Path) -> MissionError:
    with pytest.raises(MissionError) as info:
        load_study(path)
    return info.value


def test_unknown_study_key_names_line_field_and_suggestion(write_study):
    path = write_study(GOOD.replace("seeds: [1, 2]", "seed: [1, 2]"))
    err = _error(path)
    assert (err.file, err.line, err.field) == (str(path), 4, "seed")
    assert "unknown key 'seed'" in err.message and "did you mean 'seeds'" in err.message


def test_wrong_type_and_missing_key(write_study):
    err = _error(write_study(GOOD.replace("seeds: [1, 2]", "seeds: [1, two]")))
    assert (err.line, err.field) == (4, "seeds[1]")
    err = _error(write_study(GOOD.replace("base: missions/base.yaml\n", "")))
    assert err.field == "base" and "missing" in err.message
    err = _error(write_study(GOOD.replace("mode", "x").replace("metrics: [path_length_m]", "mode: fast")))
    assert (err.line, err.field) == (8, "mode")


def test_invalid_yaml_names_the_line(write_study):
    err = _error(write_study(GOOD.replace("seeds: [1, 2]", "seeds: [1, 2")))
    assert err.file.endswith("study.yaml") and err.line is not None and "not valid YAML" in err.message


@pytest.mark.parametrize(
    ("old", "new", "line", "field", "words"),
    [
        ("  robot.coverage_width: [0.5, 1.0]", "  robt.coverage_width: [0.5, 1.0]", 7,
         "axes.robt.coverage_width", "did you mean 'robot'"),
        ("  robot.coverage_width: [0.5, 1.0]", "  robot.coverage_width: []", 7,
         "axes.robot.coverage_width", "at least one value"),
        ("  robot.coverage_width: [0.5, 1.0]", "  robot.coverage_width: [0.5, 0.5]", 7,
         "axes.robot.coverage_width[1]", "listed twice"),
        ("  robot.coverage_width: [0.5, 1.0]", "  seed: [1, 2]", 7, "axes.seed", "seeds"),
        ("  robot.coverage_width: [0.5, 1.0]", "  area.file: [a.geojson]", 7, "axes.area.file", "conflicts"),
        ("seeds: [1, 2]", "seeds: [1, 1]", 4, "seeds[1]", "listed twice"),
        ("areas: [areas/*.geojson]", "areas: [areas/*.geojson, nowhere/*.wkt]", 3, "areas[1]", "matches no file"),
        ("base: missions/base.yaml", "base: missions/absent.yaml", 2, "base", "does not exist"),
        ("seeds: [1, 2]", "seeds: [1, 2]\noverrides: {robot.coverage_width: 2.0}", 8,
         "axes.robot.coverage_width", "both an axis and an override"),
        ("seeds: [1, 2]", "seeds: [1, 2]\noverrides: {robot: {}, robot.radius: 0.1}", 5,
         "overrides.robot", "overlap"),
    ],
)
def test_study_errors(write_study, old, new, line, field, words):
    assert old in GOOD
    err = _error(write_study(GOOD.replace(old, new)))
    assert err.file.endswith("study.yaml")
    assert (err.line, err.field) == (line, field)
    assert words in err.message


def _grid_error(path: Path, registry) -> MissionError:
    loaded = load_study(path)
    with pytest.raises(MissionError) as info:
        validate_grid(loaded, expand_grid(loaded), registry)
    return info.value


def test_grid_point_error_points_at_the_axis(write_study, stub_factory):
    path = write_study(GOOD.replace("[0.5, 1.0]", "[0.5, -1.0]"))
    err = _grid_error(path, stub_factory())
    assert (err.file, err.line, err.field) == (str(path), 7, "axes.robot.coverage_width")
    # the first failing point: whole, -1.0, the first area, seed 1 (point 7 of 24: 3 areas x 2 seeds per combination)
    assert "grid point 7/24 (decomposition.plugin=whole, robot.coverage_width=-1.0, area=r3, seed=1)" in err.message
    assert "greater than 0" in err.message


def test_grid_point_with_unknown_plugin(write_study, stub_factory):
    path = write_study(GOOD.replace("[whole, sleepy]", "[whole, nonesuch]"))
    err = _grid_error(path, stub_factory())
    assert (err.line, err.field) == (6, "axes.decomposition.plugin")
    assert "decomposition.plugin=nonesuch" in err.message and "no decomposition plugin named 'nonesuch'" in err.message


def test_grid_point_with_plugin_option_of_another_plugin(write_study, stub_factory):
    # sleep_s is an option of `sleepy` only: the `whole` points are invalid
    path = write_study(GOOD.replace("  robot.coverage_width: [0.5, 1.0]", "  decomposition.sleep_s: [0.0]"))
    err = _grid_error(path, stub_factory())
    assert err.field in ("axes.decomposition.plugin", "axes.decomposition.sleep_s")
    assert err.line in (6, 7)
    assert "has no option 'sleep_s'" in err.message


def test_base_mission_error_points_at_the_base_file(write_study, study_dir: Path, stub_factory):
    base = study_dir / "missions" / "base.yaml"
    data = yaml.safe_load(base.read_text())
    data["transit"] = {"plugin": "straight", "bogus": 1}
    base.write_text(yaml.safe_dump(data, sort_keys=False))
    err = _grid_error(write_study(GOOD), stub_factory())
    assert err.file == str(base.resolve())
    assert err.field == "transit.bogus"
    lines = base.read_text().splitlines()
    assert "bogus" in lines[err.line - 1]
    assert "grid point 1/24" in err.message
