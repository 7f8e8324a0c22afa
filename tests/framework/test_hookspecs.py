"""The hook specifications are the public API: documented, and each one exercised."""

from __future__ import annotations

import inspect

import pytest

from covplan import hookimpl, hookspecs

SPECS = [f for name, f in inspect.getmembers(hookspecs, inspect.isfunction) if name.startswith("covplan_")]


@pytest.mark.parametrize("spec", SPECS, ids=lambda f: f.__name__)
def test_hookspec_is_documented(spec):
    doc = inspect.getdoc(spec) or ""
    assert doc.splitlines()[0], f"{spec.__name__} has no summary line"
    for param in inspect.signature(spec).parameters:
        assert f":param {param}:" in doc, f"{spec.__name__} does not document :param {param}:"


def test_every_hookspec_has_a_test():
    import pathlib

    here = pathlib.Path(__file__).read_text()
    for spec in SPECS:
        assert f"def test_hook_{spec.__name__}" in here, f"no test_hook_{spec.__name__}"


class _Recorder:
    def __init__(self):
        self.calls: list[str] = []

    @hookimpl
    def covplan_before_mission_run(self, mission, out_dir):
        self.calls.append(f"before:{mission.name}:{out_dir.name}")

    @hookimpl
    def covplan_after_plan_built(self, mission, plan):
        self.calls.append(f"after:{len(plan.decomposition) - len(plan.unswept)}")
        plan.metrics["recorder_seen"] = 1.0

    @hookimpl
    def covplan_on_mission_error(self, mission, error):
        self.calls.append(f"error:{type(error).__name__}")


@pytest.fixture
def recorder():
    from covplan.plugins import default_plugin_manager

    pm = default_plugin_manager()
    rec = _Recorder()
    pm.register(rec, name="test-recorder")
    yield rec
    pm.unregister(name="test-recorder")


MISSION = {
    "name": "hooks",
    "area": {"polygon": [[0, 0], [4, 0], [4, 2], [0, 2]]},
    "robot": {"coverage_width": 0.5},
    "decomposition": "whole",
    "stitching": "in_order",
    "transit": "straight",
}


def test_hook_covplan_register(registry):
    assert "boustrophedon" in registry.names("pattern")


def test_hook_covplan_add_commands():
    from click.testing import CliRunner

    from covplan.cli import cli
    from covplan.plugins import default_plugin_manager

    default_plugin_manager().hook.covplan_add_commands(cli=cli)
    result = CliRunner().invoke(cli, ["--help"])
    assert result.exit_code == 0 and "plan" in result.output


def test_hook_covplan_before_mission_run(recorder, tmp_path):
    from covplan.cli import _plan_and_write
    from covplan.mission import load_mission

    _plan_and_write(load_mission(MISSION), tmp_path / "out", figures=False)
    assert recorder.calls[0] == "before:hooks:out"


def test_hook_covplan_after_plan_built(recorder, tmp_path):
    import json

    from covplan.cli import _plan_and_write
    from covplan.mission import load_mission

    _plan_and_write(load_mission(MISSION), tmp_path / "out", figures=False)
    assert "after:1" in recorder.calls
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["recorder_seen"] == 1.0


def test_hook_covplan_on_mission_error(recorder, tmp_path):
    from covplan.cli import _plan_and_write
    from covplan.errors import MissionError
    from covplan.mission import load_mission

    bad = dict(MISSION, area={"polygon": [[0, 0], [4, 0], [4, 2], [0, 2]], "holes": [[[5, 5], [6, 5], [6, 6]]]})
    with pytest.raises(MissionError, match="hole 0 is outside the boundary"):
        _plan_and_write(load_mission(bad), tmp_path / "out", figures=False)
    assert recorder.calls[-1] == "error:MissionError"
