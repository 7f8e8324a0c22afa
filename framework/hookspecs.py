"""Hook specifications: covplan's public plugin API.

Plugins implement these with ``@covplan.hookimpl`` and are found through the ``covplan`` entry-point
group (the built-in plugins too). Hooks are called with keyword arguments only; an implementation
may accept fewer arguments than its specification.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pluggy

if TYPE_CHECKING:
    import click

    from covplan.mission import Mission
    from covplan.registry import Registry
    from covplan.types import Plan

hookspec = pluggy.HookspecMarker("covplan")


# ----- Registration hooks -----------------------------------------------------------------


@hookspec
def covplan_register(registry: Registry) -> None:
    """Contribute plugin classes: decomposers, sweep patterns, stitchers, transit planners, robots,
    SLAM back-ends and path followers.

    Called once per plugin manager, after every plugin is loaded and before any mission is read.

    :param registry: call ``registry.add(kind, cls)`` with ``kind`` one of ``decomposition``,
        ``pattern``, ``stitching``, ``transit``, ``robot``, ``slam``, ``controller`` and ``cls`` a
        subclass of the matching class in :mod:`covplan.interfaces`. Names are unique per kind.
    """


@hookspec
def covplan_add_commands(cli: click.Group) -> None:
    """Add sub-commands to the ``covplan`` command line.

    Called once when the CLI starts.

    :param cli: the root ``click.Group``; call ``cli.add_command(cmd)``.
    """


# ----- Mission lifecycle hooks --------------------------------------------------------------
# Fired by covplan.runner, the one runner behind `covplan plan/run`, covplan.plan(), covplan.run()
# and every ablation run; the plugin manager is the one the run's registry was built from.


@hookspec
def covplan_before_mission_run(mission: Mission, out_dir: Any) -> None:
    """Called before a mission's pipeline starts, after validation.

    :param mission: the validated mission.
    :param out_dir: the run directory (``pathlib.Path``) or None when nothing is written.
    """


@hookspec
def covplan_after_plan_built(mission: Mission, plan: Plan) -> None:
    """Called when the offline plan is complete, before anything is written or driven.

    :param mission: the validated mission.
    :param plan: the plan; implementations may read it and add entries to ``plan.metrics``.
    """


@hookspec
def covplan_on_mission_error(mission: Mission, error: BaseException) -> None:
    """Called when a mission's pipeline fails, before the error propagates.

    :param mission: the validated mission.
    :param error: the exception.
    """
