"""The online loop's walls are the area as the user gave it: Douglas-Peucker's chords across a
dent add area to the plan's outline that the walls do not have, and a route cut to the outline's
footprint space would then run into them."""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from covplan.mission import load_mission
from covplan.online.world import KnownMap, mission_map, mission_world
from covplan.planner import plan_mission
from covplan.types import Pose2D


@settings(max_examples=8, deadline=None, derandomize=True, database=None)
@given(width=st.floats(0.3, 0.6), depth=st.floats(0.02, 0.09), angle=st.floats(0.0, 90.0))
def test_the_known_map_and_the_world_are_the_area_as_given(registry, width, depth, angle):
    # a 4 x 3 m room with a shallow neck into a pocket: within the 0.1 m tolerance, Douglas-Peucker
    # cuts the neck's corners by chords outside the room
    room = shapely.union_all([box(0, 0, 4, 3), box(2 - width / 2, 3.0 - 1e-9, 2 + width / 2, 3.0 + depth),
                              box(1.5, 3.0 + depth, 2.5, 3.8)])
    room = shapely.affinity.rotate(room, angle, origin=(0, 0))
    start = shapely.affinity.rotate(shapely.Point(0.5, 0.5), angle, origin=(0, 0))
    mission = load_mission({"name": "as-given", "seed": 1, "start": [start.x, start.y],
                            "area": {"polygon": np.asarray(room.exterior.coords[:-1]).tolist()},
                            "decomposition": "msa_ear_clip", "transit": "visibility"}, registry)
    plan = plan_mission(mission, registry)
    assert plan.area.difference(room).area > 1e-4  # the outline adds area the room has not
    for free in (mission_map(mission, plan), mission_world(mission, plan), KnownMap(mission, plan, Pose2D(start.x, start.y, 0.0)).free):
        assert free.symmetric_difference(room).area < 1e-9
