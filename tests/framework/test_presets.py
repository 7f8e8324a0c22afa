"""Named option presets: selected in a mission, overridden by explicit options, validated."""

from __future__ import annotations

from pathlib import Path

import pytest

import covplan
from covplan import testing
from covplan.errors import MissionError

REPO = Path(__file__).resolve().parents[2]
AREA = {"polygon": [[0, 0], [4, 0], [4, 3], [0, 3]]}
ACCURATE = {"linearUpdate": 0.1, "angularUpdate": 0.1, "freeSide": True, "wallAlong": 1.0, "ogain": 1.0}


def _mission(slam: dict) -> covplan.Mission:
    return covplan.load_mission({"name": "p", "area": AREA, "slam": slam})


def test_a_preset_sets_its_options():
    params = _mission({"plugin": "particle_filter", "preset": "accurate"}).params("slam")
    assert {k: getattr(params, k) for k in ACCURATE} == ACCURATE


def test_explicit_options_override_the_preset():
    params = _mission({"plugin": "particle_filter", "preset": "accurate", "ogain": 2.0}).params("slam")
    assert params.ogain == 2.0 and params.linearUpdate == 0.1


def test_an_unknown_preset_names_the_known_ones(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("name: p\narea: {polygon: [[0, 0], [4, 0], [4, 3]]}\nslam:\n  plugin: particle_filter\n"
                 "  preset: fastest\n")
    with pytest.raises(MissionError) as err:
        covplan.load_mission(f)
    assert err.value.line == 5 and err.value.field == "slam.preset"
    assert "accurate" in str(err.value) and "fastest" in str(err.value)


def test_the_resolved_mission_records_the_preset_and_every_option():
    resolved = _mission({"plugin": "particle_filter", "preset": "accurate"}).resolved("0")
    assert resolved["slam"]["preset"] == "accurate"
    assert {k: resolved["slam"][k] for k in ACCURATE} == ACCURATE
    resolved.pop("covplan_version")
    again = covplan.load_mission({**resolved, "name": "again"}).params("slam")
    assert again.model_dump() == _mission({"plugin": "particle_filter", "preset": "accurate"}).params("slam").model_dump()


@pytest.mark.parametrize("name", ["s1_match", "s2_unmapped_box", "s3_closed_door", "s4_corridor_rooms",
                                  "s5_two_rooms"])
def test_the_sim_missions_keep_the_options_they_copied_before(name):
    params = covplan.load_mission(REPO / "missions" / "sim" / f"{name}.yaml").params("slam")
    assert {k: getattr(params, k) for k in ACCURATE} == ACCURATE


def test_a_preset_that_does_not_validate_fails_the_class_contract():
    from covplan.plugins import default_registry

    cls = default_registry().get("slam", "particle_filter").cls
    broken = type("Broken", (cls,), {"name": "broken", "presets": {"bad": {"ogain": -1}}})
    with pytest.raises(AssertionError, match="preset 'bad'"):
        testing.check_plugin_class(broken)


def test_the_schema_knows_each_plugins_presets():
    jsonschema = pytest.importorskip("jsonschema", reason="needs jsonschema (in the 'test' extra)")
    from covplan.mission import mission_schema

    validator = jsonschema.Draft202012Validator(mission_schema())
    base = {"name": "p", "area": AREA}
    assert validator.is_valid({**base, "slam": {"plugin": "particle_filter", "preset": "accurate"}})
    assert not validator.is_valid({**base, "slam": {"plugin": "particle_filter", "preset": "fastest"}})
    assert not validator.is_valid({**base, "slam": {"plugin": "odometry", "preset": "accurate"}})


def test_a_robot_option_named_like_a_core_robot_key_is_refused():
    from pydantic import Field

    from covplan.interfaces import Options
    from covplan.plugins import build_registry, get_plugin_manager

    base = build_registry(get_plugin_manager()).get("robot", "simulated").cls

    class ShadowParams(Options):
        radius: float = Field(0.2, description="a footprint radius of its own")

    shadowing = type("Shadowing", (base,), {"name": "shadowing", "Params": ShadowParams})
    registry = build_registry(get_plugin_manager())
    registry.add("robot", shadowing)
    with pytest.raises(MissionError) as err:
        covplan.load_mission({"name": "p", "area": AREA, "robot": {"plugin": "shadowing"}}, registry)
    assert err.value.field == "robot.plugin" and "radius" in str(err.value) and "core robot key" in str(err.value)
    # the built-in robots keep their options apart from the core keys
    assert covplan.load_mission({"name": "p", "area": AREA, "robot": {"plugin": "simulated", "radius": 0.2}})
