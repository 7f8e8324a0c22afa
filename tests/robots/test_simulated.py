"""The simulated robot: determinism, odometry noise model, ray casting, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from covplan.types import Pose2D
from covplan_plugins.robots.simulated import (
    SimulatedParams,
    SimulatedRobot,
    ray_cast,
    ray_cast_dense,
    sample_odometry_motion,
    world_edges,
)

DEMO = Polygon([(0, 0), (12, 0), (12, 8), (6, 8), (6, 5), (0, 5)], [[(2, 1), (3, 1), (3, 2), (2, 2)]])


def _robot(world=None, start: Pose2D | None = None, seed=0, **kw) -> SimulatedRobot:
    r = SimulatedRobot(SimulatedParams(**kw))
    r.configure(world, start or Pose2D(1.0, 1.0, 0.0), seed, radius=0.17)
    return r


def _drive(robot: SimulatedRobot, steps: int = 60):
    odo, scans = [], []
    with robot:
        for k in range(steps):
            robot.drive(0.3, 0.4 * math.sin(0.1 * k))
            robot.wait(0.05)
            o = robot.read_odometry()
            odo.append((o.t, o.delta.x, o.delta.y, o.delta.theta))
            s = robot.read_scan()
            if s is not None:
                scans.append(s.ranges.copy())
    return np.array(odo), scans


def test_same_seed_same_run_other_seed_differs():
    a_odo, a_scans = _drive(_robot(DEMO, Pose2D(4.0, 3.0, 0.0), seed=3))
    b_odo, b_scans = _drive(_robot(DEMO, Pose2D(4.0, 3.0, 0.0), seed=3))
    c_odo, _ = _drive(_robot(DEMO, Pose2D(4.0, 3.0, 0.0), seed=4))
    assert np.array_equal(a_odo, b_odo)
    assert len(a_scans) == len(b_scans) == 30  # 3 s at 10 Hz
    for x, y in zip(a_scans, b_scans, strict=True):
        assert np.array_equal(np.nan_to_num(x, nan=-1), np.nan_to_num(y, nan=-1))
    assert not np.array_equal(a_odo, c_odo)


def test_noise_free_odometry_matches_ground_truth():
    r = _robot(None, Pose2D(0.5, -0.2, 0.3), alpha1=0, alpha2=0, alpha3=0, alpha4=0, lidar=False)
    pose = Pose2D(0.5, -0.2, 0.3)
    with r:
        for k in range(100):
            r.drive(0.25, 0.8 if k < 50 else -0.5)
            r.wait(0.05)
            pose = pose.compose(r.read_odometry().delta)
        tp = r.true_pose()
    assert abs(pose.x - tp.x) < 1e-9 and abs(pose.y - tp.y) < 1e-9 and abs(pose.theta - tp.theta) < 1e-9
    assert math.hypot(tp.x - 0.5, tp.y + 0.2) > 0.5  # it did move


def test_odometry_motion_model_statistics():
    """Sample variances of (rot1, trans, rot2) match Thrun et al. table 5.6."""
    a = (0.05, 0.02, 0.03, 0.01)
    delta = Pose2D(0.3 * math.cos(0.2), 0.3 * math.sin(0.2), 0.5)  # rot1 = 0.2, trans 0.3, rot2 0.3
    rng = np.random.default_rng(11)
    n = 20000
    s = np.array([sample_odometry_motion(rng, delta, a).as_array() for _ in range(n)])
    trans = np.hypot(s[:, 0], s[:, 1])
    rot1 = np.arctan2(s[:, 1], s[:, 0])
    rot2 = s[:, 2] - rot1
    r1, t, r2 = 0.2, 0.3, 0.3
    var_r1 = a[0] * r1**2 + a[1] * t**2
    var_t = a[2] * t**2 + a[3] * (r1**2 + r2**2)
    var_r2 = a[0] * r2**2 + a[1] * t**2
    assert abs(trans.mean() - t) < 4 * math.sqrt(var_t / n)
    assert abs(rot1.mean() - r1) < 4 * math.sqrt(var_r1 / n)
    for got, want in ((rot1.var(), var_r1), (trans.var(), var_t), (rot2.var(), var_r2)):
        assert got == pytest.approx(want, rel=0.05)


def test_backward_motion_is_not_turned_around():
    rng = np.random.default_rng(0)
    d = sample_odometry_motion(rng, Pose2D(-0.1, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    assert d.x == pytest.approx(-0.1) and abs(d.theta) < 1e-12


def test_default_drift_is_create2_like():
    """Defaults: 1 m straight gives centimetre-level, not decimetre-level, dead-reckoning error."""
    errs = []
    for seed in range(40):
        r = _robot(None, Pose2D(0, 0, 0), seed=seed, lidar=False)
        pose = Pose2D(0, 0, 0)
        with r:
            r.drive(0.3, 0.0)
            for _ in range(67):
                r.wait(0.05)
                pose = pose.compose(r.read_odometry().delta)
            tp = r.true_pose()
        errs.append(math.hypot(pose.x - tp.x, pose.y - tp.y))
    rms = math.sqrt(np.mean(np.square(errs)))
    assert 0.005 < rms < 0.06


def test_ray_cast_box_exact_ranges():
    r = _robot(box(0, 0, 4, 2), Pose2D(1.0, 0.5, 0.0), beams=4, range_sigma=0, dropout=0, min_range=0)
    with r:
        scan = r.scan_at(np.array([1.0, 0.5, 0.0]))
        # beams at -pi, -pi/2, 0, pi/2 in the robot frame
        assert np.allclose(scan.angles, [-math.pi, -math.pi / 2, 0.0, math.pi / 2])
        assert np.allclose(scan.ranges, [1.0, 0.5, 3.0, 1.5], atol=1e-12)
        turned = r.scan_at(np.array([1.0, 0.5, math.pi / 2]))  # heading +y: front sees the top wall
        assert np.allclose(turned.ranges, [0.5, 3.0, 1.5, 1.0], atol=1e-12)
        diag = ray_cast(world_edges(box(0, 0, 4, 2)), 1.0, 0.5, np.array([math.atan2(1.5, 3.0)]), 6.0)
        assert diag[0] == pytest.approx(math.hypot(3.0, 1.5), abs=1e-12)  # the corner (4, 2)


def test_ray_cast_max_range_noise_and_dropouts():
    world = box(0, 0, 10, 2)
    r = _robot(world, Pose2D(1.0, 1.0, 0.0), beams=4, max_range=6.0, range_sigma=0, dropout=0, min_range=0)
    with r:
        s = r.scan_at(np.array([1.0, 1.0, 0.0]))
    assert np.isnan(s.ranges[2])  # 9 m ahead: beyond max range
    assert np.allclose(s.ranges[[0, 1, 3]], [1.0, 1.0, 1.0])
    noisy = _robot(world, Pose2D(5.0, 1.0, 0.0), beams=400, range_sigma=0.01, dropout=0.1, seed=2)
    with noisy:
        s = noisy.scan_at(np.array([5.0, 1.0, 0.0]))
    exact = ray_cast(world_edges(world), 5.0, 1.0, s.angles, 6.0)
    dropped = np.isnan(s.ranges) & np.isfinite(exact)
    assert 0.05 < dropped.mean() < 0.16
    ok = np.isfinite(s.ranges)
    assert np.std(s.ranges[ok] - exact[ok]) == pytest.approx(0.01, rel=0.2)


def test_culled_ray_cast_equals_dense_reference():
    rng = np.random.default_rng(5)
    edges = world_edges(DEMO)
    angles = -math.pi + np.arange(360) * (2 * math.pi / 360)
    for _ in range(100):
        x, y = rng.uniform(0.2, 11.8), rng.uniform(0.2, 4.8)
        th = rng.uniform(-math.pi, math.pi)
        a = ray_cast(edges, x, y, angles + th, 6.0)
        b = ray_cast_dense(edges, x, y, angles + th, 6.0)
        assert np.allclose(np.nan_to_num(a, posinf=-1), np.nan_to_num(b, posinf=-1), atol=1e-9)


def test_collision_stops_like_a_bump_and_is_counted():
    world = box(0, 0, 2, 2)
    r = _robot(world, Pose2D(1.0, 1.0, 0.0), lidar=False, alpha1=0, alpha2=0, alpha3=0, alpha4=0)
    with r:
        r.drive(0.3, 0.0)
        r.wait(5.0)
        tp = r.true_pose()
        assert tp.x == pytest.approx(2.0 - 0.17, abs=0.003)  # stopped at the wall, not through it
        assert r.collisions == 1
        h = r.health()
        assert h.bumper_left and h.bumper_right and not h.ok
        r.wait(1.0)
        assert r.true_pose().x == tp.x  # wheels were stopped by the bump
        r.drive(0.3, 0.0)  # pushing again: still blocked, same contact
        r.wait(1.0)
        assert r.collisions == 1 and r.true_pose().x == pytest.approx(tp.x)
        r.drive(-0.2, 0.0)  # backing off works
        r.wait(1.0)
        assert r.true_pose().x < tp.x - 0.15
        assert r.health().ok
        r.drive(0.3, 0.0)
        r.wait(3.0)
        assert r.collisions == 2


def test_unmapped_obstacle_in_world_blocks():
    world = Polygon([(0, 0), (6, 0), (6, 2), (0, 2)], [[(3, 0.5), (3.5, 0.5), (3.5, 1.5), (3, 1.5)]])
    r = _robot(world, Pose2D(1.0, 1.0, 0.0), lidar=False)
    with r:
        r.drive(0.3, 0.0)
        r.wait(10.0)
        assert r.true_pose().x == pytest.approx(3.0 - 0.17, abs=0.01)
        assert r.collisions == 1


def test_read_scan_gives_newest_once():
    r = _robot(box(0, 0, 4, 4), Pose2D(2, 2, 0), scan_rate=10.0)
    with r:
        assert r.read_scan() is None
        r.wait(0.35)
        s = r.read_scan()
        assert s is not None and s.t == pytest.approx(0.3)
        assert r.read_scan() is None
        assert len(s.ranges) == 400 and s.max_range == 6.0


# ----- real floors as worlds: exact cell edges, extra obstacles, the edge index ---------------


@pytest.mark.parametrize("seed", range(12))
def test_cell_runs_polygon_is_exactly_the_cells(seed):
    """Random masks (specks, diagonal pinches, one-cell holes): the polygon's area is the cells'
    and every cell centre is inside it exactly when its cell is True."""
    from covplan.area_update import cell_runs_polygon

    rng = np.random.default_rng(seed)
    mask = rng.random((17, 23)) < rng.uniform(0.3, 0.9)
    res, origin = 0.05, (-1.3, 2.1)
    poly = cell_runs_polygon(mask, origin, res)
    assert poly.area == pytest.approx(mask.sum() * res * res, rel=1e-9)
    iy, ix = np.mgrid[0:mask.shape[0], 0:mask.shape[1]]
    import shapely

    inside = shapely.contains_xy(poly, origin[0] + (ix + 0.5) * res, origin[1] + (iy + 0.5) * res)
    assert np.array_equal(inside, mask)


def test_exact_free_space_keeps_a_one_cell_obstacle(tmp_path):
    """A map_server map with one occupied cell in a free room: the world has it as a hole (the
    planner's polygon drops it as a speck), and the LiDAR sees it."""
    from covplan.area_update import exact_free_space
    from covplan.grid import OccupancyGrid

    lo = np.full((40, 60), -5.0)  # free
    lo[[0, -1], :] = lo[:, [0, -1]] = 5.0  # walls
    lo[20, 30] = 5.0  # the speck
    grid = OccupancyGrid(lo, 0.05, (0.0, 0.0))
    world = exact_free_space(grid, near=np.array([0.5, 0.5]))
    assert len(world.interiors) == 1 and world.area == pytest.approx((38 * 58 - 1) * 0.0025)
    r = _robot(world, Pose2D(0.8, 1.025, 0.0), range_sigma=0.0, dropout=0.0)
    scan = r.scan_at(np.array([0.8, 1.025, 0.0]))
    ahead = scan.ranges[np.argmin(np.abs(scan.angles))]
    assert ahead == pytest.approx(1.5 - 0.8, abs=1e-6)  # the speck's near face, x = 1.5


def test_the_world_is_the_piece_the_route_runs_in_not_a_hairline_at_the_start():
    """A default start on a wall vertex can lie in free cells that touch the room at a corner
    only (a 4-connected piece of their own): the world is the piece holding the route."""
    from covplan.area_update import exact_free_space
    from covplan.grid import OccupancyGrid

    lo = np.full((40, 60), 5.0)  # occupied
    lo[5:35, 5:55] = -5.0  # the room
    for k in range(3):  # a diagonal hairline off its corner
        lo[4 - k, 4 - k] = -5.0
    grid = OccupancyGrid(lo, 0.05, (0.0, 0.0))
    hairline = np.array([0.225, 0.225])  # cell (4, 4)
    route = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 1.5]])
    assert exact_free_space(grid, near=hairline).area == pytest.approx(0.0025)
    world = exact_free_space(grid, near=hairline, route=route)
    assert world.area == pytest.approx(30 * 50 * 0.0025)


def test_extra_obstacles_are_in_the_world_and_stop_the_robot():
    room = box(0, 0, 6, 4)
    r = _robot(room, Pose2D(1.0, 2.0, 0.0), obstacles=[[(2.0, 1.5), (2.5, 1.5), (2.5, 2.5), (2.0, 2.5)]],
               lidar=False)
    assert r.world.area == pytest.approx(24 - 0.5)
    with r:
        for _ in range(100):  # 5 s at 0.3 m/s would pass x = 2
            r.drive(0.3, 0.0)
            r.wait(0.05)
    assert r.collisions == 1
    assert r.true_pose().x == pytest.approx(2.0 - 0.17, abs=0.01)
    assert r.health().bumper_left and r.health().bumper_right


@pytest.mark.parametrize("seed", range(6))
def test_edge_index_distance_is_exact_within_its_reach(seed):
    from covplan_plugins.robots.simulated import EdgeIndex, distance_to_edges

    rng = np.random.default_rng(seed)
    a = rng.uniform(-5, 5, (300, 2))
    edges = np.column_stack([a, a + rng.normal(0, 0.4, (300, 2))])
    index = EdgeIndex(edges, reach=0.8, cell=rng.uniform(0.3, 1.5))
    for x, y in rng.uniform(-6, 6, (200, 2)):
        exact = distance_to_edges(edges, x, y)
        assert index.distance(x, y) == pytest.approx(min(exact, 0.8), abs=1e-12)
