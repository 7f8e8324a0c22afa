"""The lifecycle hooks fire from every entry point: the CLI, covplan.plan, covplan.run, ablate."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

import covplan

sys.path.insert(0, str(Path(__file__).parent))
from lifecycle_recorder import Recorder, recording_registry  # noqa: E402

ROOM = {
    "area": {"polygon": [[0, 0], [3, 0], [3, 2], [0, 2]]},
    "start": [0.3, 0.3],
    "robot": {"plugin": "simulated", "coverage_width": 0.5},
    "decomposition": "whole",
    "stitching": "in_order",
    "transit": "straight",
    "slam": "odometry",
    "online": {"max_duration": 30.0},
}


@pytest.fixture
def hook_log(tmp_path, monkeypatch) -> Path:
    log = tmp_path / "hooks.log"
    log.write_text("")
    monkeypatch.setenv("COVPLAN_TEST_HOOK_LOG", str(log))
    return log


def _events(log: Path) -> list[str]:
    return log.read_text().split("\n")[:-1]


def test_covplan_plan_fires_the_hooks(hook_log):
    plan = covplan.plan({"name": "api-plan", **ROOM}, registry=recording_registry())
    assert _events(hook_log) == ["before api-plan", "after api-plan"]
    assert plan.metrics["recorded_by_hook"] == 1.0


def test_covplan_run_fires_the_hooks(hook_log, tmp_path):
    covplan.run({"name": "api-run", **ROOM}, out_dir=tmp_path / "run", registry=recording_registry())
    assert _events(hook_log) == ["before api-run", "after api-run"]


def test_a_failing_plan_fires_the_error_hook(hook_log):
    registry = recording_registry()
    with pytest.raises(covplan.CovplanError, match="always fails"):
        covplan.plan({**ROOM, "name": "api-bad", "decomposition": "always_fails"}, registry=registry)
    assert _events(hook_log)[0] == "before api-bad" and _events(hook_log)[-1] == "error api-bad"


def test_the_cli_fires_the_hooks(hook_log, tmp_path):
    from covplan.cli import cli
    from covplan.plugins import default_plugin_manager

    mission = tmp_path / "m.yaml"
    mission.write_text(yaml.safe_dump({"name": "cli-plan", **ROOM}))
    pm = default_plugin_manager()
    recorder = pm.register(Recorder(), name="lifecycle-recorder-cli")
    try:
        result = CliRunner().invoke(cli, ["plan", str(mission), "--out", str(tmp_path / "out"),
                                          "--no-figures", "--no-report"])
    finally:
        pm.unregister(name=recorder)
    assert result.exit_code == 0, result.output
    assert _events(hook_log) == ["before cli-plan", "after cli-plan"]


def test_ablate_fires_the_hooks_in_its_workers(hook_log, tmp_path):
    from covplan.ablate import run_study

    (tmp_path / "base.yaml").write_text(yaml.safe_dump({"name": "abl", **ROOM}))
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"name": "hooks", "base": "base.yaml", "seeds": [1],
                                     "axes": {"robot.coverage_width": [0.5, 1.0]}, "mode": "plan"}))
    run_study(study, out_dir=tmp_path / "study-out", workers=1, registry_factory=recording_registry,
              progress="none", figures=False)
    events = sorted(_events(hook_log))
    assert len(events) == 4 and events.count("after abl") == 2 and events.count("before abl") == 2
