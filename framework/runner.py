"""The mission runner: plans and drives a mission, the one place its lifecycle hooks fire.

The CLI, ``covplan.plan``, ``covplan.run`` and every ablation run go through it alike.

:func:`plan_run` plans a mission (and writes its outputs when given a directory);
:func:`drive_run` then drives the plan in closed loop. Both fire ``covplan_before_mission_run``
(once per mission, from whichever starts it), ``covplan_after_plan_built`` and, when anything
fails, ``covplan_on_mission_error`` before the error propagates.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pluggy

from covplan.mission import Mission
from covplan.registry import Registry
from covplan.types import Plan


def hooks_of(registry: Registry | None) -> pluggy.HookRelay:
    """The hooks of the plugin manager ``registry`` was built from (the default one otherwise)."""
    pm = getattr(registry, "plugin_manager", None) if registry is not None else None
    if pm is None:
        from covplan.plugins import default_plugin_manager

        pm = default_plugin_manager()
    return pm.hook


def plan_run(mission: Mission, registry: Registry | None = None, out_dir: Path | None = None, *,
             figures: bool = False) -> Plan:
    """Plan ``mission`` with its lifecycle hooks; write the plan outputs (and figures) into
    ``out_dir`` when one is given."""
    from covplan import __version__
    from covplan.planner import plan_mission

    hook = hooks_of(registry)
    hook.covplan_before_mission_run(mission=mission, out_dir=out_dir)
    try:
        plan = plan_mission(mission, registry)
        hook.covplan_after_plan_built(mission=mission, plan=plan)
        if out_dir is not None:
            from covplan.outputs import write_plan_outputs

            write_plan_outputs(out_dir, plan, mission.resolved(__version__))
            if figures:
                from covplan.figures import write_plan_figures

                write_plan_figures(out_dir, plan, mission.name)
    except BaseException as exc:
        hook.covplan_on_mission_error(mission=mission, error=exc)
        raise
    return plan


def drive_run(mission: Mission, plan: Plan, out_dir: Path | None, registry: Registry | None = None, *,
              figures: bool = False, on_start: Callable[[Any], None] | None = None) -> Any:
    """Drive ``plan`` in closed loop (a :class:`covplan.online.CoverageLoop`); ``on_start`` gets
    the loop before it runs (to attach a progress display or a stop signal). A failure fires
    ``covplan_on_mission_error`` before it propagates."""
    from covplan.online import CoverageLoop

    try:
        loop = CoverageLoop(mission, plan, out_dir, figures=figures, registry=registry)
        if on_start is not None:
            on_start(loop)
        return loop.run()
    except BaseException as exc:
        hooks_of(registry).covplan_on_mission_error(mission=mission, error=exc)
        raise
