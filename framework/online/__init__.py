"""The online planner (``covplan run``): robot + SLAM + path follower in closed loop, one part per module.

:class:`CoverageLoop` (:mod:`covplan.online.loop`) runs the control periods and owns the parts,
one module each: :mod:`~covplan.online.wall_reference`, :mod:`~covplan.online.guard` (the motion
guard and the bump recovery), :mod:`~covplan.online.route`, :mod:`~covplan.online.replanner`
(re-plans, the area update, the sweep corrections), :mod:`~covplan.online.ending` (when and how a
run ends), :mod:`~covplan.online.recorder` and :mod:`~covplan.online.figures` (what a run leaves
behind), :mod:`~covplan.online.world` (the true world and the mission map) and
:mod:`~covplan.online.settings` (the parts' tuning). The names other code imports are re-exported
here.
"""

from covplan.online.loop import CoverageLoop, run_online
from covplan.online.recorder import (
    TRAJECTORY_COLUMNS,
    TRAJECTORY_HEADER,
    RunResult,
    TrajectoryWriter,
)
from covplan.online.settings import LoopSettings
from covplan.online.world import (
    coverable_area,
    footprint_contacts,
    map_intrusions,
    map_specks,
    mission_map,
    mission_world,
    start_pose,
)

__all__ = [
    "TRAJECTORY_COLUMNS",
    "TRAJECTORY_HEADER",
    "CoverageLoop",
    "LoopSettings",
    "RunResult",
    "TrajectoryWriter",
    "coverable_area",
    "footprint_contacts",
    "map_intrusions",
    "map_specks",
    "mission_map",
    "mission_world",
    "run_online",
    "start_pose",
]
