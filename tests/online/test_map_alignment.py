"""The map alignment: the SLAM map's rigid offset from the mission map, taken out of the pose
the follower steers by."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from covplan.area_update import area_error, map_edges
from covplan.grid import OccupancyGrid
from covplan.online.context import Poses
from covplan.online.settings import AlignmentSettings, WallSettings
from covplan.online.wall_reference import MapAlignment, WallReference
from covplan.types import Pose2D

#: an L-shaped floor, 30 m long: a small rotation about the origin moves its far end a lot
FLOOR = Polygon([(0, 0), (30, 0), (30, 6), (12, 6), (12, 14), (0, 14)])


class _Slam:
    def __init__(self, pose: Pose2D) -> None:
        self.pose = pose


def _rotate(xy: np.ndarray, th: float, t=(0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    return np.asarray(xy, float) @ np.array([[c, s], [-s, c]]) + np.asarray(t, float)


def _grid(world: Polygon, res: float = 0.05, pad: float = 0.5) -> OccupancyGrid:
    """A fully observed grid of ``world``: free inside, occupied on a band at its walls."""
    minx, miny, maxx, maxy = world.bounds
    origin = (minx - pad, miny - pad)
    w, h = int((maxx - minx + 2 * pad) / res), int((maxy - miny + 2 * pad) / res)
    gx, gy = np.meshgrid(origin[0] + (np.arange(w) + 0.5) * res, origin[1] + (np.arange(h) + 0.5) * res)
    inside = shapely.contains_xy(world, gx, gy)
    near = shapely.contains_xy(world.boundary.buffer(2 * res), gx, gy)
    lo = np.zeros((h, w))
    lo[inside], lo[near & ~inside] = -5, 5
    return OccupancyGrid(lo, res, origin)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(th=st.floats(-0.03, 0.03), tx=st.floats(-0.3, 0.3), ty=st.floats(-0.3, 0.3),
       x=st.floats(-20, 20), y=st.floats(-20, 20), shift=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)))
def test_an_accepted_registration_moves_every_point_by_its_transform(th, tx, ty, x, y, shift):
    """The ICP ran on the SLAM map read shifted by ``applied``: the alignment is the raw map's
    transform, the ICP's after the shift."""
    a = MapAlignment(AlignmentSettings())
    applied = np.array(shift)
    assert a.observe((tx, ty, th), n_inliers=50, rms=0.03, spread=40.0, applied=applied)
    moved = np.array([x, y]) + a.displacement(x, y)
    expect = _rotate(np.array([[x, y]]) + applied, th, (tx, ty))[0]
    assert moved == pytest.approx(expect, abs=1e-9)


@pytest.mark.parametrize("why, kwargs", [
    ("few inliers", dict(n_inliers=5, rms=0.03, spread=40.0)),
    ("a large residual", dict(n_inliers=50, rms=0.3, spread=40.0)),
    ("a rotation the inliers do not pin down", dict(n_inliers=50, rms=0.05, spread=2.0)),
])
def test_a_weak_registration_is_rejected(why, kwargs):
    a = MapAlignment(AlignmentSettings())
    assert not a.observe((0.1, 0.0, 0.01), applied=np.zeros(2), **kwargs), why
    assert a.rejected == 1 and not a.displacement(10.0, 5.0).any()


def test_a_rotated_slam_map_is_registered_and_the_far_end_followed_where_it_is():
    """A SLAM map grown 0.8 deg rotated about the start: the far end of the floor is 0.4 m off.
    One dynamic area update's registration brings the follower's pose there back within 5 cm,
    and the pose the follower steers by does not jump when it is taken."""
    th = math.radians(0.8)
    slam_world = Polygon(_rotate(np.asarray(FLOOR.exterior.coords), th))  # what the SLAM map shows
    true = np.array([29.0, 3.0])
    slam_xy = _rotate(true[None], th)[0]  # where the SLAM puts the robot (in its map)
    assert np.hypot(*(slam_xy - true)) > 0.35
    upd = area_error(_grid(slam_world), FLOOR, slam_xy)
    assert upd.n_inliers >= 6 and math.degrees(upd.transform[2]) == pytest.approx(-0.8, abs=0.1)
    slam = _Slam(Pose2D(float(slam_xy[0]), float(slam_xy[1]), th))
    wall = WallReference(map_edges(FLOOR, 0.6), WallSettings())
    poses = Poses(slam, wall)
    before = poses.follow()
    assert wall.align(upd.transform, n_inliers=upd.n_inliers, rms=upd.rms, spread=upd.spread,
                      applied=np.zeros(2), at=slam.pose)
    held = poses.follow()
    assert (held.x, held.y) == pytest.approx((before.x, before.y), abs=1e-9)  # no jump
    slam.pose = Pose2D(slam.pose.x, slam.pose.y, slam.pose.theta)
    poses.sensed()
    wall.local[:] = 0.0  # as once the local shift has faded (no wall seen)
    f = poses.follow()
    assert np.hypot(f.x - true[0], f.y - true[1]) < 0.05
    assert f.theta == pytest.approx(0.0, abs=math.radians(0.1))  # the heading turned back too


def test_without_the_wall_reference_nothing_is_aligned():
    wall = WallReference(map_edges(FLOOR, 0.6), WallSettings(), enabled=False)
    assert not wall.align((0.1, 0.1, 0.01), n_inliers=50, rms=0.03, spread=40.0, applied=np.zeros(2),
                          at=Pose2D(10.0, 0.0, 0.0))
    assert not wall.fix.any() and wall.alignment.accepted == 0
