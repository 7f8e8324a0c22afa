"""The mission JSON Schema is generated from the registry and agrees with the loader."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from covplan.errors import MissionError
from covplan.mission import STAGE_KINDS, load_mission, mission_schema

jsonschema = pytest.importorskip("jsonschema", reason="needs jsonschema (in the 'test' extra)")

REPO = Path(__file__).resolve().parents[2]
BASE = {"name": "s", "area": {"polygon": [[0, 0], [4, 0], [4, 3], [0, 3]]}}


@pytest.fixture(scope="module")
def validator(registry):
    schema = mission_schema(registry)
    jsonschema.Draft202012Validator.check_schema(schema)
    json.dumps(schema, allow_nan=False)  # plain JSON: no Infinity/NaN defaults
    return jsonschema.Draft202012Validator(schema)


def _mission_files() -> list[Path]:
    """Every mission under missions/ (study files, with `axes`/`base`, and map YAMLs excluded)."""
    out = []
    for p in sorted((REPO / "missions").rglob("*.yaml")):
        data = yaml.safe_load(p.read_text())
        if isinstance(data, dict) and "area" in data and "axes" not in data and "base" not in data:
            out.append(p)
    return out


def test_missions_are_found():
    names = {p.name for p in _mission_files()}
    assert {"demo.yaml", "s1_match.yaml", "area1.yaml"} <= names


@pytest.mark.parametrize("path", _mission_files(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_mission_validates_against_the_schema(validator, path):
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
              for e in validator.iter_errors(yaml.safe_load(path.read_text()))]
    assert not errors, errors


def _agree(validator, registry, data) -> bool:
    """The schema's and the loader's verdicts on ``data``; asserts they are the same."""
    schema_ok = validator.is_valid(data)
    try:
        load_mission(data, registry)
        loader_ok = True
    except MissionError:
        loader_ok = False
    assert schema_ok == loader_ok, (data, schema_ok, loader_ok)
    return schema_ok


def _stage_cases(registry):
    for e in registry.entries():
        if e.available:  # a plugin without its extra is refused by the loader, on purpose
            yield e


def test_each_plugin_with_its_default_options_is_accepted_by_both(validator, registry):
    n = 0
    for e in _stage_cases(registry):
        stage = next(s for s, k in STAGE_KINDS.items() if k == e.kind)
        opts = e.cls.Params().model_dump(mode="json")
        if stage == "robot":
            opts = {k: v for k, v in opts.items() if k not in ("coverage_width", "sweep_spacing", "radius", "world")}
        assert _agree(validator, registry, {**BASE, stage: {"plugin": e.name, **opts}}), e.name
        assert _agree(validator, registry, {**BASE, stage: {"plugin": e.name}}), e.name
        if stage != "robot":
            assert _agree(validator, registry, {**BASE, stage: e.name}), e.name  # the shorthand
        # an option another plugin has is still refused for this one
        assert not _agree(validator, registry, {**BASE, stage: {"plugin": e.name, "no_such_option": 1}})
        n += 1
    assert n >= 15


def test_wrong_names_and_types_are_refused_by_both(validator, registry):
    bad = [
        {**BASE, "decomposition": "bcdx"},
        {**BASE, "decomposition": {"plugin": "bcd", "angle_deg": "steep"}},
        {**BASE, "transit": {"plugin": "visibility", "planner": "rrtconnect"}},  # an ompl option
        {**BASE, "robot": {"coverage_width": -1}},
        {**BASE, "robot": {"plugin": "simulated", "port": "/dev/ttyUSB0"}},  # a create2 option
        {**BASE, "online": {"dtt": 0.1}},
        {**BASE, "bogus": 1},
    ]
    for data in bad:
        assert not _agree(validator, registry, data), data
    good = [
        {**BASE, "decomposition": "bcd", "stitching": "optimal"},
        {**BASE, "robot": {"coverage_width": 0.4, "radius": 0.2}},  # the default robot, no `plugin`
        {**BASE, "robot": {"plugin": "simulated", "coverage_width": 0.4}},
        {**BASE, "start": [0.5, 0.5], "online": {"dt": 0.1}},
    ]
    for data in good:
        assert _agree(validator, registry, data), data


def test_one_branch_per_plugin_with_its_options(registry):
    schema = mission_schema(registry)
    transit = schema["properties"]["transit"]["anyOf"]
    consts = {b["properties"]["plugin"]["const"]: b for b in transit if b.get("type") == "object"}
    assert set(consts) == set(registry.names("transit"))
    assert "planner" in consts["ompl"]["properties"] and "'ompl' extra" in consts["ompl"]["description"]
    robots = {b["properties"]["plugin"]["const"]: b for b in schema["properties"]["robot"]["anyOf"]}
    assert "plugin" not in robots["simulated"]["required"] and "plugin" in robots["create2"]["required"]
    assert {"port", "coverage_width"} <= set(robots["create2"]["properties"])


def test_schema_command_prints_it():
    from covplan.cli import cli

    res = CliRunner().invoke(cli, ["schema"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert doc["$schema"].endswith("2020-12/schema") and "decomposition" in doc["properties"]
