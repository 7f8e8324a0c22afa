"""A re-plan covers what is left even where no cell of the reachable space has a fair share of it
left (a piece in a corner of one big room): it plans over that piece, grown by half a swath."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from covplan.metrics import swath
from covplan.mission import load_mission
from covplan.online.replanner import Replanner, nearest_piece
from covplan.online.settings import RouteSettings
from covplan.planner import plan_mission
from covplan.plugins import build_registry, get_plugin_manager

ROOM = box(0.0, 0.0, 9.0, 7.0)


@pytest.fixture(scope="module")
def replanner() -> Replanner:
    mission = load_mission({"name": "left", "seed": 0, "area": {"polygon": list(ROOM.exterior.coords)[:-1]},
                            "robot": {"plugin": "simulated", "coverage_width": 0.5}})
    plan = plan_mission(mission)
    registry = build_registry(get_plugin_manager())
    rp = Replanner.__new__(Replanner)  # only what _plan_left reads
    rp.mission, rp.plan, rp.settings = mission, plan, RouteSettings()
    rp.registry = lambda: registry
    rp.link = lambda a, b, free: np.array([a, b])
    rp.last_outcome = ""
    return rp


@settings(max_examples=6, deadline=None, derandomize=True)
@given(x=st.floats(0.3, 7.5), y=st.floats(0.3, 5.5), w=st.floats(0.6, 1.2), h=st.floats(0.6, 1.2))
def test_a_small_piece_left_in_a_big_room_is_planned_and_swept(replanner, x, y, w, h):
    left = box(x, y, min(x + w, 8.7), min(y + h, 6.7))
    here = np.array([4.5, 3.5])
    segments, planned, failed = replanner._plan_left(here, ROOM, left)
    assert not failed and planned >= 1 and replanner.last_outcome != "nothing left"
    route = np.vstack([sg.points for sg in segments])
    assert ROOM.buffer(1e-6).covers(LineString(route))
    swept = swath(route, 0.5).intersection(left).area
    assert swept >= 0.97 * left.area


def test_nearest_piece_ignores_pieces_under_a_swath_square():
    left = box(0, 0, 0.4, 0.4).union(box(5, 5, 6, 6))
    assert nearest_piece(left, np.array([0.0, 0.0]), 0.5).equals(box(5, 5, 6, 6))
    assert nearest_piece(box(0, 0, 0.4, 0.4), np.array([0.0, 0.0]), 0.5) is None
