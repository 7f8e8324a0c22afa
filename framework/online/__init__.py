"""The online drive loop (``covplan run``): robot + SLAM + path follower in closed loop.

:mod:`covplan.online.loop` holds :class:`CoverageLoop`; the names other code imports are
re-exported here.
"""

from covplan.online.loop import (
    TRAJECTORY_COLUMNS,
    TRAJECTORY_HEADER,
    CoverageLoop,
    RunResult,
    TrajectoryWriter,
    coverable_area,
    footprint_contacts,
    map_intrusions,
    map_specks,
    mission_map,
    mission_world,
    run_online,
    start_pose,
)

__all__ = [
    "TRAJECTORY_COLUMNS",
    "TRAJECTORY_HEADER",
    "CoverageLoop",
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
