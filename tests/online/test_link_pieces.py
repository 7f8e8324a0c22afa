"""Online links keep the clearance within the piece of the free space the robot is in, even
where that space falls apart elsewhere (a door narrower than the robot and its margin)."""

from __future__ import annotations

import numpy as np
from shapely.geometry import LineString, box

from covplan.mission import load_mission
from covplan.online.route import transit_link
from covplan.plugins import build_registry, get_plugin_manager


def test_a_link_in_one_room_keeps_the_clearance_where_another_door_is_too_narrow():
    room = box(0, 0, 6, 4).difference(box(2.5, 1.0, 3.5, 3.0))  # a pillar between a and b
    annex = box(6, 1.8, 6.3, 2.1).union(box(6.3, 0, 9, 4))  # through a 0.3 m door: the space splits
    free = room.union(annex)
    mission = load_mission({"name": "link", "area": {"polygon": list(box(0, 0, 9, 4).exterior.coords)[:-1]},
                            "robot": {"plugin": "simulated", "coverage_width": 0.5}})
    registry = build_registry(get_plugin_manager())
    a, b = np.array([1.0, 2.0]), np.array([5.0, 2.0])
    path = transit_link(mission, registry, a, b, free, safety_margin=0.1, least_margin=0.05)
    assert path is not None
    line = LineString(path)
    assert free.covers(line)
    # round the pillar with the robot's radius and margin, not grazing it
    assert line.distance(box(2.5, 1.0, 3.5, 3.0)) >= mission.robot.radius + 0.05 - 1e-6
