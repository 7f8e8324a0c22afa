"""covplan: SLAM-assisted coverage path planning.

Plugins import what they need from here: the hook marker, the interfaces and the value types.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import pluggy

try:
    __version__ = version("covplan-slam")  # the distribution name (import name: covplan)
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

#: decorator marking covplan hook implementations
hookimpl = pluggy.HookimplMarker("covplan")

from covplan.errors import (  # noqa: E402
    CovplanError,
    GeometryError,
    MissionError,
    PlanningError,
    PluginError,
    RobotFault,
)
from covplan.interfaces import (  # noqa: E402
    Controller,
    Decomposer,
    Options,
    PatternPlanner,
    PlanContext,
    Robot,
    Slam,
    Stitcher,
    TransitPlanner,
)
from covplan.types import CellPattern, Health, Odometry, Plan, Pose2D, Scan, Segment, Visit  # noqa: E402


def load_mission(source, registry=None):
    """Load and validate a mission (a YAML path or a dict); see :func:`covplan.mission.load_mission`."""
    from covplan.mission import load_mission as _load

    return _load(source, registry)


def plan(mission, registry=None):
    """The offline plan of a mission (a :class:`Mission`, a path or a dict), with its lifecycle hooks."""
    from covplan.mission import Mission, load_mission
    from covplan.runner import plan_run

    if not isinstance(mission, Mission):
        mission = load_mission(mission, registry)
    return plan_run(mission, registry)


def run(mission, out_dir=None, registry=None, figures: bool = False):
    """Plan a mission, then drive it in closed loop (robot + SLAM + coverage function).

    ``out_dir`` (optional) receives the run outputs; returns the online run's result object with
    ``trajectory``, ``grid`` (the final SLAM map) and ``metrics``.
    """
    import tempfile
    from pathlib import Path

    from covplan.mission import Mission, load_mission
    from covplan.runner import drive_run, plan_run

    if not isinstance(mission, Mission):
        mission = load_mission(mission, registry)
    out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix=f"covplan-{mission.name}-"))
    the_plan = plan_run(mission, registry, out)
    return drive_run(mission, the_plan, out, registry, figures=figures)


__all__ = [
    "CellPattern",
    "Controller",
    "CovplanError",
    "Decomposer",
    "GeometryError",
    "Health",
    "MissionError",
    "Odometry",
    "Options",
    "PatternPlanner",
    "Plan",
    "PlanContext",
    "PlanningError",
    "PluginError",
    "Pose2D",
    "Robot",
    "RobotFault",
    "Scan",
    "Segment",
    "Slam",
    "Stitcher",
    "TransitPlanner",
    "Visit",
    "__version__",
    "hookimpl",
    "load_mission",
    "plan",
    "run",
]
