"""A robot wedged where no link starts backs out along the way it came: the trail of the
follower's positions, the way back along it to where a link starts, and the escape re-plan that
failed without it ("the re-planned route cannot be reached from the current pose")."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from covplan.online.settings import GuardSettings
from covplan.online.trail import Trail, way_back
from covplan.types import Pose2D

from ._loops import begun_loop


def test_the_trail_keeps_one_point_a_step_and_the_last_length_of_them():
    trail = Trail(step=0.1, length=2.0)
    for x in np.arange(0.0, 10.0, 0.01):
        trail.add(np.array([x, 0.0]))
    back = trail.back_from(np.array([10.0, 0.0]))
    gaps = np.linalg.norm(np.diff(back[1:], axis=0), axis=1)
    assert np.all(gaps >= 0.1 - 1e-9) and np.all(gaps < 0.12)
    assert back[1, 0] > back[-1, 0]  # newest first
    assert 1.9 <= back[1, 0] - back[-1, 0] <= 2.2  # about ``length`` of it kept
    trail.clear()
    assert len(trail.back_from(np.array([1.0, 1.0]))) == 1


def test_a_trail_refuses_a_step_longer_than_itself():
    with pytest.raises(ValueError, match="step"):
        Trail(step=1.0, length=0.5)


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(turns=st.lists(st.floats(-2.5, 2.5), min_size=2, max_size=12),
       legs=st.lists(st.floats(0.05, 1.5), min_size=12, max_size=12),
       need=st.floats(0.0, 6.0))
def test_the_way_back_follows_the_trail_to_the_nearest_point_a_link_starts_from(turns, legs, need):
    # a random driven polyline; a link starts only ``need`` m or more back along it
    heading, pts = 0.0, [np.zeros(2)]
    for turn, leg in zip(turns, legs[: len(turns)], strict=True):
        heading += turn
        pts.append(pts[-1] + leg * np.array([np.cos(heading), np.sin(heading)]))
    back = np.array(pts[::-1])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(back, axis=0), axis=1))])
    line = LineString(back)
    goal = np.array([50.0, 50.0])
    tried: list[np.ndarray] = []

    def link_from(p: np.ndarray) -> np.ndarray | None:
        tried.append(p)
        return np.array([p, goal]) if line.project(Point(p)) >= need - 1e-9 else None

    out = way_back(back, link_from, every=0.5, attempts=8)
    assert len(tried) <= 8
    if need > min(8 * 0.5, s[-1]) + 1e-9:
        assert out is None
        return
    assert out is not None
    np.testing.assert_allclose(out[0], back[0])
    np.testing.assert_allclose(out[-1], goal)
    start = tried[-1]  # where the link starts: the first point tried that gave one
    # the way to it runs along the trail, and it is the nearest tried point past ``need``
    on_trail = out[: int(np.flatnonzero(np.all(np.isclose(out, start), axis=1))[0]) + 1]
    assert all(line.distance(Point(p)) < 1e-6 for p in on_trail)
    assert need - 1e-9 <= line.project(Point(start)) < need + 0.5 + 1e-6 or line.project(Point(start)) >= s[-1] - 1e-6


def test_no_way_back_without_a_trail():
    assert way_back(np.zeros((1, 2)), lambda p: np.array([p, p + 1])) is None


def _loop(registry):
    room = [[0, 0], [4, 0], [4, 1.35], [5.2, 1.35], [5.2, 1.65], [4, 1.65], [4, 3], [0, 3]]  # a slot on the right
    return begun_loop(registry, "way-back", {"polygon": room}, [0.5, 0.5])


@pytest.mark.parametrize("with_trail", [True, False])
def test_a_robot_wedged_in_a_slot_backs_out_the_way_it_came(registry, with_trail):
    # the robot drove into the slot and is wedged against its end: the escape keeps a disc round
    # the wedge point out of the free space, and the robot's centre lies in it
    loop = _loop(registry)
    p = loop.parts
    p.trail.clear()
    for x in np.arange(3.0, 4.8, 0.05):
        p.trail.add(np.array([x, 1.5]))
    p.poses.follow = lambda: Pose2D(4.8, 1.5, 0.0)
    if not with_trail:
        p.replanner.trail = None
    escaped = p.replanner.escape(np.array([4.95, 1.5]), GuardSettings())
    if not with_trail:  # the failure this fixes
        assert not escaped
        assert "cannot be reached from the current pose" in p.replanner.replans[-1]["failures"][0]
        return
    assert escaped and p.replanner.last_outcome == "planned"
    first = p.route.segments[0]
    assert first.kind == "transit"
    np.testing.assert_allclose(first.points[0], [4.8, 1.5])
    # it leaves by the slot's axis (the way it came), not through the slot's walls
    slot_exit = first.points[1]
    assert slot_exit[0] < 4.0 + 1e-6 and abs(slot_exit[1] - 1.5) < 0.05
    assert any("backs out along the way it came" in n for n in p.replanner.notes)
