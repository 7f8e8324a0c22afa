"""The particle filter's map stays where the walls are: the failure modes behind the s5 drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from covplan.types import Odometry, Pose2D, Scan
from covplan_plugins.slam._tiles import LO, MLO, org_of
from covplan_plugins.slam.particle_filter import ParticleFilterParams, ParticleFilterSlam

from ._sim import ray_cast

# an 8 x 6 m room; the robot drives 0.5 m from its south wall (the north wall near the 6 m range)
ROOM = np.array([[0, 0, 8, 0], [8, 0, 8, 6], [8, 6, 0, 6], [0, 6, 0, 0]], dtype=float)
ANGLES = -math.pi + np.arange(400) * (2 * math.pi / 400)
NO_NOISE = {"srr": 0.0, "srt": 0.0, "str": 0.0, "stt": 0.0}


def drive_along_wall(params: ParticleFilterParams, seed: int = 0) -> ParticleFilterSlam:
    """Perfect odometry along y = 0.5 from x = 1 to 7 in 0.05 m steps, a scan (1 cm range noise)
    after each."""
    rng = np.random.default_rng(seed)
    slam = ParticleFilterSlam(params)
    start = np.array([1.0, 0.5, 0.0])
    slam.reset(Pose2D(*start), seed)
    for k in range(1, 121):
        x = start + [0.05 * k, 0.0, 0.0]
        slam.predict(Odometry(0.1 * k, Pose2D(0.05, 0.0, 0.0)))
        r = ray_cast(x, ANGLES, ROOM, 6.0) + rng.normal(0.0, 0.01, len(ANGLES))
        slam.correct(Scan(0.1 * k, ANGLES, r, 6.0))
    return slam


def map_along_wall(params: ParticleFilterParams, seed: int = 0) -> ParticleFilterSlam:
    """Map only (no matching): scans with 1 cm range noise integrated at the true poses along
    y = 0.5 from x = 1 to 7, every 0.1 m; the south wall is grazed by most of the rays."""
    rng = np.random.default_rng(seed)
    slam = ParticleFilterSlam(params)
    slam.reset(Pose2D(1.0, 0.5, 0.0), seed)
    for k in range(61):
        x = np.array([1.0 + 0.1 * k, 0.5, 0.0])
        r = ray_cast(x, ANGLES, ROOM, 6.0) + rng.normal(0.0, 0.01, len(ANGLES))
        slam.poses[:] = x
        slam.first = True  # map at the given pose
        slam.correct(Scan(0.1 * k, ANGLES, r, 6.0))
    return slam


def wall_offsets(slam: ParticleFilterSlam, pts: np.ndarray) -> np.ndarray:
    """Distance from points ``pts`` (k, 2) to the matcher's nearest mapped return."""
    res = slam.params.delta
    arr, (cx, cy) = slam.maps.dense(slam.best())
    field = slam._field(arr[None], org_of(0, 0, res) + [cx * res, cy * res], 1)
    return field.lookup(np.zeros((1, 1, 3)), pts[None], np.zeros(1, dtype=np.int64))[0, 0]


def south_wall_row(slam: ParticleFilterSlam, channel: int) -> np.ndarray:
    """``channel`` of the cells the south wall's surface lies in (0 <= y < 0.05), x in [2, 7)."""
    arr, (cx, cy) = slam.maps.dense(slam.best())
    return arr[channel, -cy, 2 * 20 - cx : 7 * 20 - cx]


# points on the walls at cell centres along them (the distance to a mean return is then across)
SOUTH = np.column_stack((np.arange(1.5, 7.0, 0.25) + 0.025, np.zeros(22)))
WEST = np.column_stack((np.zeros(17), np.arange(1.0, 5.1, 0.25) + 0.025))


def test_grazing_rays_do_not_erode_the_matchers_wall() -> None:
    """Rays grazing the near wall cleared the cells it lies in (misses as strong as the output
    map's); the matcher followed the cells that survived and the estimate crept toward the wall
    (0.24 m ATE on s5). The matcher's map keeps them: weak misses."""
    slam = map_along_wall(ParticleFilterParams(particles=1))
    assert (south_wall_row(slam, MLO) > 0).mean() > 0.95
    eroded = (south_wall_row(slam, LO) > 0).mean()  # the output map, strong misses
    assert eroded < 0.8
    strong = map_along_wall(ParticleFilterParams(particles=1, match_free_logodds=-0.4))
    assert (south_wall_row(strong, MLO) > 0).mean() == pytest.approx(eroded)


def test_the_matcher_sees_the_wall_where_it_is() -> None:
    """Endpoints are measured to the mean return of the nearest occupied cell: the wall on a cell
    boundary reads at y = 0, not half a cell (2.5 cm) off as cell centres put it."""
    sub = wall_offsets(map_along_wall(ParticleFilterParams(particles=1)), SOUTH)
    centres = wall_offsets(map_along_wall(ParticleFilterParams(particles=1, subcell=False)), SOUTH)
    assert np.median(sub) < 0.01
    assert np.median(centres) > 0.02


def test_no_motion_noise_before_the_first_scan() -> None:
    """Until a map exists every particle dead-reckons from the given start, so the first scan is
    mapped at one pose instead of a random heading per particle."""
    slam = ParticleFilterSlam(ParticleFilterParams(particles=10))
    slam.reset(Pose2D(1.0, 0.5, 0.0), 3)
    for k in range(5):
        slam.predict(Odometry(0.1 * k, Pose2D(0.05, 0.0, 0.02)))
    assert np.ptp(slam.poses, axis=0).max() == 0.0
    r = ray_cast(slam.poses[0], ANGLES, ROOM, 6.0)
    slam.correct(Scan(0.5, ANGLES, r, 6.0))
    assert slam.n_processed == 1
    slam.predict(Odometry(0.6, Pose2D(0.05, 0.0, 0.02)))
    assert np.ptp(slam.poses, axis=0).max() > 0.0


def test_pose_is_the_last_scan_pose_plus_raw_odometry() -> None:
    """Between processed scans the estimate is the best particle's pose at its last scan composed
    with the raw odometry since (GMapping's map -> odom), not that particle's noisy prediction."""
    slam = drive_along_wall(ParticleFilterParams(particles=6, linearUpdate=1.0), seed=1)
    base = slam.last[slam.best()]
    expect = Pose2D(*slam.pose.as_array())
    for k in range(4):
        d = Pose2D(0.05, 0.0, 0.01)
        slam.predict(Odometry(30.0 + k, d))
        expect = expect.compose(d)
    assert np.allclose(slam.last[slam.best()], base)
    assert slam.pose.as_array() == pytest.approx(expect.as_array(), abs=1e-9)
    assert np.abs(slam.poses[slam.best()] - expect.as_array()).max() > 1e-6  # the particle itself is noisy


def drive_with_late_scans(stamp_late: bool) -> ParticleFilterSlam:
    """As :func:`drive_along_wall` (at 0.5 m/s), but each scan reaches the filter after two more
    odometry readings (0.1 m later). With ``stamp_late`` the scan carries its true (older) stamp;
    without, the stamp of the newest reading (a loop that does not say when it was taken)."""
    rng = np.random.default_rng(2)
    slam = ParticleFilterSlam(ParticleFilterParams(particles=1, linearUpdate=0.2, **NO_NOISE))
    start = np.array([1.0, 0.5, 0.0])
    slam.reset(Pose2D(*start), 0)
    pending: list[Scan] = []
    for k in range(1, 41):
        t = 0.1 * k
        x = start + [0.05 * k, 0.0, 0.0]
        slam.predict(Odometry(t, Pose2D(0.05, 0.0, 0.0)))
        r = ray_cast(x, ANGLES, ROOM, 6.0) + rng.normal(0.0, 0.01, len(ANGLES))
        pending.append(Scan(t, ANGLES, r, 6.0))
        if len(pending) > 2:
            s = pending.pop(0)
            slam.correct(s if stamp_late else Scan(t, s.angles, s.ranges, s.max_range))
    return slam


def test_a_late_scan_is_corrected_at_its_own_time() -> None:
    """The odometry applied after a scan was taken is taken off for its update and put back: the
    map gets the west wall (x = 0) where it is; matched at the newest pose it lands 0.1 m east."""
    own = wall_offsets(drive_with_late_scans(stamp_late=True), WEST)
    relabelled = wall_offsets(drive_with_late_scans(stamp_late=False), WEST)
    assert np.median(own) < 0.04
    assert np.median(relabelled) > 0.06


def test_odometry_at_interpolates_the_readings() -> None:
    slam = ParticleFilterSlam(ParticleFilterParams(particles=2))
    slam.reset(Pose2D(0.0, 0.0, 0.0), 0)
    slam.predict(Odometry(1.0, Pose2D(1.0, 0.0, 0.0)))
    slam.predict(Odometry(2.0, Pose2D(1.0, 0.0, 0.0)))
    assert slam.odometry_at(1.5) == pytest.approx([1.5, 0.0, 0.0])
    assert slam.odometry_at(0.0) == pytest.approx([1.0, 0.0, 0.0])  # clamped to the history
    assert slam.odometry_at(9.0) == pytest.approx([2.0, 0.0, 0.0])


def test_a_wall_seen_from_one_side_does_not_match_beams_from_the_other() -> None:
    """s5's 0.2 m wall between the rooms: leaving the door, returns from its room-2 face were
    pulled onto its mapped room-1 face (0.2 m x error for the rest of the run). A cell only matches
    beams from the side it was hit from."""
    slam = map_along_wall(ParticleFilterParams(particles=1, sameSide=True))
    res = slam.params.delta
    arr, (cx, cy) = slam.maps.dense(0)
    field = slam._field(arr[None], np.array([cx * res, cy * res]), 1)
    from_north = np.array([[[3.025, 0.5, -math.pi / 2]]])  # the mapped side, looking south
    from_south = np.array([[[3.025, -0.5, math.pi / 2]]])  # the other side, looking north
    d_n = field.lookup(from_north, np.array([[[0.52, 0.0]]]), np.zeros(1, dtype=np.int64))[0, 0, 0]
    d_s = field.lookup(from_south, np.array([[[0.48, 0.0]]]), np.zeros(1, dtype=np.int64))[0, 0, 0]
    assert d_n < 0.03  # (3.025, -0.02): 2 cm behind the mapped surface
    assert d_s == field.far
    either = ParticleFilterSlam(ParticleFilterParams(particles=1, sameSide=False))
    either.maps = slam.maps
    f2 = either._field(arr[None], np.array([cx * res, cy * res]), 1)
    assert f2.lookup(from_south, np.array([[[0.48, 0.0]]]), np.zeros(1, dtype=np.int64))[0, 0, 0] < 0.02
