"""Grid expansion: every axis combination x area x seed is one full mission."""

from __future__ import annotations

from pathlib import Path

from covplan.ablate import expand_grid, load_study, validate_grid


def test_grid_expands_axes_areas_and_seeds(write_study, study_dir: Path, stub_factory):
    path = write_study({
        "name": "grid",
        "base": "missions/base.yaml",
        "areas": ["areas/*.geojson"],
        "seeds": [1, 2],
        "axes": {"stitching.plugin": ["in_order", "in_order2"], "robot.coverage_width": [0.5, 1.0]},
        "metrics": ["path_length_m"],
    })
    loaded = load_study(path)
    points = expand_grid(loaded)
    # 2 x 2 combinations x 3 areas (one.geojson: 1 feature, two.geojson: 2) x 2 seeds
    assert len(points) == 24
    assert [a.id for a in loaded.areas] == ["r3", "r1", "r2"]
    assert len({p.config_hash for p in points}) == 24
    combos = {(p.axes["stitching.plugin"], p.axes["robot.coverage_width"], p.area, p.seed) for p in points}
    assert len(combos) == 24
    for p in points:
        m = p.mission
        assert m["seed"] == p.seed
        assert m["stitching"] == {"plugin": p.axes["stitching.plugin"]}
        assert m["robot"] == {"coverage_width": p.axes["robot.coverage_width"]}
        # the base polygon is replaced by the area file + feature index
        assert "polygon" not in m["area"]
        assert Path(m["area"]["file"]).is_absolute()
        expected = {"r3": ("one.geojson", 0), "r1": ("two.geojson", 0), "r2": ("two.geojson", 1)}[p.area]
        assert (Path(m["area"]["file"]).name, m["area"]["feature"]) == expected
        # shorthand stages of the base are kept as they were
        assert m["decomposition"] == "whole"


def test_grid_without_areas_uses_base_area_and_seed(write_study):
    path = write_study({"name": "g", "base": "missions/base.yaml", "axes": {"robot.coverage_width": [0.5, 1.0, 2.0]}})
    loaded = load_study(path)
    points = expand_grid(loaded)
    assert len(points) == 3
    assert {p.seed for p in points} == {3}  # the base mission's seed
    assert {p.area for p in points} == {"tiny"}
    assert all(p.mission["area"]["polygon"] == [[0, 0], [4, 0], [4, 3], [0, 3]] for p in points)
    assert [p.mission["robot"]["coverage_width"] for p in points] == [0.5, 1.0, 2.0]


def test_config_hash_is_stable_and_depends_on_the_mission(write_study, study_dir: Path):
    study = {"name": "g", "base": "missions/base.yaml", "seeds": [1], "axes": {"robot.coverage_width": [0.5, 1.0]}}
    a = [p.config_hash for p in expand_grid(load_study(write_study(study)))]
    b = [p.config_hash for p in expand_grid(load_study(write_study(study, "copy.yaml")))]
    assert a == b
    study["mode"] = "run"
    c = [p.config_hash for p in expand_grid(load_study(write_study(study)))]
    assert set(a).isdisjoint(c)


def test_stage_shorthand_becomes_a_mapping_and_grid_validates(write_study, stub_factory):
    path = write_study({
        "name": "g", "base": "missions/base.yaml", "areas": "areas/one.geojson", "seeds": [1, 2],
        "axes": {"decomposition.plugin": ["sleepy"], "decomposition.sleep_s": [0.0, 0.01]},
    })
    loaded = load_study(path)
    points = expand_grid(loaded)
    assert len(points) == 4
    # `decomposition: whole` (shorthand in the base) became a mapping with the plugin and its option
    assert points[0].mission["decomposition"] == {"plugin": "sleepy", "sleep_s": 0.0}
    validate_grid(loaded, points, stub_factory())


def test_overrides_are_set_on_every_point(write_study):
    path = write_study({
        "name": "g", "base": "missions/base.yaml", "seeds": [1],
        "overrides": {"transit": "visibility", "robot.radius": 0.2},
        "axes": {"robot.coverage_width": [0.5, 1.0]},
    })
    points = expand_grid(load_study(path))
    assert [p.mission["robot"] for p in points] == [
        {"coverage_width": 0.5, "radius": 0.2}, {"coverage_width": 1.0, "radius": 0.2}]
    assert all(p.mission["transit"] == "visibility" for p in points)
