"""A hook plugin that appends every lifecycle call to the file named by COVPLAN_TEST_HOOK_LOG
(a file, so that ablation workers in other processes record too)."""

from __future__ import annotations

import os

from covplan import hookimpl
from covplan.errors import PlanningError
from covplan.interfaces import Decomposer
from covplan.plugins import build_registry, get_plugin_manager


class AlwaysFails(Decomposer):
    name = "always_fails"
    description = "a decomposition that raises, to show the error hook"

    def decompose(self, area, context):
        raise PlanningError("this decomposition always fails")


def _log(event: str, mission) -> None:
    with open(os.environ["COVPLAN_TEST_HOOK_LOG"], "a", encoding="utf-8") as f:
        f.write(f"{event} {mission.name}\n")


class Recorder:
    @hookimpl
    def covplan_before_mission_run(self, mission, out_dir):
        _log("before", mission)

    @hookimpl
    def covplan_after_plan_built(self, mission, plan):
        _log("after", mission)
        plan.metrics["recorded_by_hook"] = 1.0

    @hookimpl
    def covplan_on_mission_error(self, mission, error):
        _log("error", mission)

    @hookimpl
    def covplan_register(self, registry):
        registry.add("decomposition", AlwaysFails)


def recording_registry():
    """The installed plugins plus the recorder (module level: ablation workers call it)."""
    pm = get_plugin_manager()
    pm.register(Recorder(), name="lifecycle-recorder")
    return build_registry(pm)
