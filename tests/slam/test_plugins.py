"""The SLAM plugins on a short seeded simulated run: each beats dead reckoning by a stated margin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from covplan.grid import OCCUPIED, OccupancyGrid
from covplan.types import Odometry, Pose2D, Scan
from covplan_plugins.slam._tiles import TILE, TilePool
from covplan_plugins.slam.ekf import EkfParams, EkfSlam, extract_corners
from covplan_plugins.slam.odometry import OdometrySlam
from covplan_plugins.slam.particle_filter import ParticleFilterParams, ParticleFilterSlam

from ._sim import ate_rmse, run, simulate

START = np.array([2.0, 2.0, 0.0])


@pytest.fixture(scope="module")
def sim360():
    return simulate(seed=0)


@pytest.fixture(scope="module")
def sim180():
    return simulate(seed=1, n_beams=181, fov=math.pi)


@pytest.fixture(scope="module")
def odo_ate(sim360):
    odos, scans, truth = sim360
    return ate_rmse(run(OdometrySlam(), odos, scans, START), truth)


def test_registered(registry) -> None:
    assert {"odometry", "particle_filter", "ekf"} <= set(registry.names("slam"))
    assert registry.get("slam", "particle_filter").cls.Params().particles == 30


def test_odometry_drifts_in_the_simulation(sim360, odo_ate) -> None:
    odos, scans, truth = sim360
    assert len(scans) > 500
    assert odo_ate > 1.0  # the simulated odometry is biased: dead reckoning is metres off by the end


@pytest.fixture(scope="module")
def pf_run(sim360):
    odos, scans, truth = sim360
    slam = ParticleFilterSlam(ParticleFilterParams(particles=8, linearUpdate=0.5, angularUpdate=0.25))
    traj = run(slam, odos, scans, START, seed=4)
    return slam, traj


def test_particle_filter_beats_odometry(sim360, odo_ate, pf_run) -> None:
    """Margin: ATE RMSE under 0.08 m and under 5 % of dead reckoning's."""
    _, _, truth = sim360
    slam, traj = pf_run
    assert traj.shape == (len(truth), 4)
    assert np.allclose(traj[:, 0], truth[:, 0])
    ate = ate_rmse(traj, truth)
    assert ate < 0.08
    assert ate < 0.05 * odo_ate
    assert slam.n_processed > 50
    final = truth[-1, 1:]
    assert math.hypot(slam.pose.x - final[0], slam.pose.y - final[1]) < 0.15
    assert slam.covariance.shape == (3, 3)


def test_particle_filter_map_round_trips_through_load_ros(tmp_path, pf_run) -> None:
    slam, _ = pf_run
    grid = slam.occupancy_grid()
    assert isinstance(grid, OccupancyGrid) and grid.resolution == 0.05
    back = OccupancyGrid.load_ros(grid.save_ros(tmp_path / "pf_map.yaml"))
    assert back.shape == grid.shape and back.resolution == grid.resolution
    assert np.allclose(back.origin, grid.origin)
    assert np.array_equal(back.states(), grid.states())
    # the south wall (y = 0) and the box at (3..4.5, 3..4) are in the map, the room centre is free
    st = grid.states()
    cells = grid.world_to_cell(np.array([[x, 0.0] for x in np.arange(1.0, 19.0, 0.5)]))
    near = [st[max(iy - 2, 0) : iy + 3, ix].max() == OCCUPIED for ix, iy in cells]
    assert np.mean(near) > 0.8
    ix, iy = grid.world_to_cell(np.array([[5.5, 5.0]]))[0]
    assert st[iy, ix] != OCCUPIED and grid.log_odds[iy, ix] < 0


def test_particle_filter_180_degree_scans(sim180) -> None:
    """A SICK-like 180-degree, 181-beam scanner on the first half of the run."""
    odos, scans, truth = sim180
    n = len(scans) // 2
    odo = ate_rmse(run(OdometrySlam(), odos[:n], scans[:n], START), truth[:n])
    slam = ParticleFilterSlam(ParticleFilterParams(particles=6, linearUpdate=0.5, angularUpdate=0.25))
    ate = ate_rmse(run(slam, odos[:n], scans[:n], START, seed=2), truth[:n])
    assert ate < 0.1 and ate < 0.2 * odo


def test_particle_filter_is_deterministic(sim360) -> None:
    odos, scans, _ = sim360
    p = ParticleFilterParams(particles=4, linearUpdate=0.5, angularUpdate=0.25)
    a = run(ParticleFilterSlam(p), odos[:80], scans[:80], START, seed=7)
    b = run(ParticleFilterSlam(p), odos[:80], scans[:80], START, seed=7)
    assert np.array_equal(a, b)


def test_ekf_beats_odometry(sim360, odo_ate) -> None:
    """Landmark-only EKF (no scan matching). Margin: ATE RMSE under 0.3 m and under 15 % of dead
    reckoning's."""
    odos, scans, truth = sim360
    slam = EkfSlam(EkfParams(linearUpdate=0.5, angularUpdate=0.5, scan_match=False))
    ate = ate_rmse(run(slam, odos, scans, START), truth)
    assert ate < 0.3 and ate < 0.15 * odo_ate
    assert slam.n_lm >= 8  # the world has 16 box corners plus the room's
    assert slam.covariance.shape == (3, 3) and np.all(np.linalg.eigvalsh(slam.covariance) > -1e-12)
    grid = slam.occupancy_grid()
    assert (grid.states() == OCCUPIED).sum() > 100


def test_ekf_with_scan_matching_beats_odometry(sim180) -> None:
    """The default EKF (landmarks + scan-matched pose observations), 180-degree scans, first half.
    Margin: ATE RMSE under 0.15 m and under 20 % of dead reckoning's."""
    odos, scans, truth = sim180
    n = len(scans) // 2
    odo = ate_rmse(run(OdometrySlam(), odos[:n], scans[:n], START), truth[:n])
    ate = ate_rmse(run(EkfSlam(EkfParams(linearUpdate=0.3, angularUpdate=0.3)), odos[:n], scans[:n], START), truth[:n])
    assert ate < 0.15 and ate < 0.2 * odo


def test_ekf_corner_extraction() -> None:
    """An L-shaped wall seen from inside gives its corner."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, 361)
    from ._sim import ray_cast

    segs = np.array([[3.0, -3.0, 3.0, 2.0], [3.0, 2.0, -3.0, 2.0]])
    r = ray_cast(np.array([0.0, 0.0, 0.0]), angles, segs, 20.0)
    c = extract_corners(Scan(0.0, angles, r, 20.0), EkfParams())
    assert len(c) >= 1
    assert np.min(np.hypot(c[:, 0] - 3.0, c[:, 1] - 2.0)) < 0.05


def test_tile_pool_copy_on_write() -> None:
    pool = TilePool(3, channels=2)
    pool.ensure(0, 0, 2, 2)
    win = pool.gather(0, 0, 2, 2)
    assert win.shape == (3, 2, 2 * TILE, 2 * TILE)
    win[0, :, 5, 5] = (1.0, 7.0)
    touched = np.zeros((3, 2, 2), dtype=bool)
    touched[0, 0, 0] = True
    pool.scatter(win, touched, 0, 0)
    pool.resample(np.array([0, 0, 0]))  # all three share particle 0's tile
    assert pool.tiles_in_use == 1
    win = pool.gather(0, 0, 2, 2)
    assert (win[:, 0, 5, 5] == 1.0).all() and (win[:, 1, 5, 5] == 7.0).all()
    win[1, 0, 5, 5] = -2.0
    touched[:] = False
    touched[1, 0, 0] = True
    pool.scatter(win, touched, 0, 0)
    again = pool.gather(0, 0, 2, 2)
    assert again[0, 0, 5, 5] == 1.0 and again[2, 0, 5, 5] == 1.0 and again[1, 0, 5, 5] == -2.0
    assert pool.tiles_in_use == 2
    arr, (cx, cy) = pool.dense(1)
    assert arr.shape == (2, TILE, TILE) and (cx, cy) == (0, 0) and arr[0, 5, 5] == -2.0 and arr[1, 5, 5] == 7.0


def test_interface_contract() -> None:
    for cls in (OdometrySlam, ParticleFilterSlam, EkfSlam):
        slam = cls()
        slam.reset(Pose2D(1.0, 2.0, 0.5), 0)
        slam.predict(Odometry(0.1, Pose2D(0.1, 0.0, 0.0)))
        assert slam.pose.x == pytest.approx(1.0 + 0.1 * math.cos(0.5), abs=0.05)
        angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
        slam.correct(Scan(0.1, angles, np.full(360, np.nan), 12.0))  # no returns at all
        assert slam.trajectory().shape == (1, 4)
        assert isinstance(slam.occupancy_grid(), OccupancyGrid)
