"""A back-off (after a bump, or when the guard finds the robot wedged) reverses blind on the
bumpers: the guard checks the way behind with the LiDAR's scan and the mapped walls, and a
back-off into something behind ends at once, the turn away following. The real office run of
session 14's baseline reversed into a door frame so (its one collision)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from covplan.online.guard import scan_blocks
from covplan.types import Pose2D

from ._loops import begun_loop

RADIUS = 0.17


@settings(max_examples=80, deadline=None, derandomize=True, database=None)
@given(gap=st.floats(0.001, 0.04), side=st.floats(-0.1, 0.1), step=st.floats(0.03, 0.1))
def test_the_scan_blocks_a_reverse_into_a_point_behind_and_not_a_drive_away(gap, side, step):
    # a point behind the robot, ``gap`` beyond the distance a reverse of ``step`` would close
    d = math.sqrt(max(RADIUS ** 2 - side ** 2, 0.0)) + step - gap
    behind = np.array([[-d, side]])
    since = Pose2D(0.0, 0.0, 0.0)
    assert scan_blocks(behind, since, step, RADIUS, 0.002, backward=True)
    assert not scan_blocks(behind, since, step, RADIUS, 0.002)
    ahead = -behind
    assert scan_blocks(ahead, since, step, RADIUS, 0.002)
    assert not scan_blocks(ahead, since, step, RADIUS, 0.002, backward=True)


def _loop(registry):
    return begun_loop(registry, "back-off", {"polygon": [[0, 0], [4, 0], [4, 3], [0, 3]]}, [1.5, 1.5])


def test_a_back_off_into_what_is_behind_ends_and_the_turn_follows(registry):
    loop = _loop(registry)
    p = loop.parts
    p.guard._since_scan = Pose2D(0.0, 0.0, 0.0)
    p.guard._scan = np.array([[2.0, 0.0], [0.0, 1.5]])  # nothing near: the back-off reverses
    p.recovery.back_off(1.0)
    v, w = loop.command()
    assert v < 0 and w == 0.0 and p.recovery.rear_stops == 0
    p.guard._scan = np.array([[-RADIUS - 0.01, 0.0], [2.0, 0.0]])  # a post right behind the robot
    assert loop.command() == (0.0, 0.0)
    assert p.recovery.rear_stops == 1
    v, w = loop.command()  # the turn away (left) follows at once, in place
    assert v == 0.0 and w > 0
    # the turn lasts as long as it would have after a full back-off
    s = p.recovery.settings
    assert math.isclose(p.recovery._turn_until - p.recovery._back_until, s.turn / s.omega)
