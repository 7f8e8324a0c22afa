"""The particle filter's fast paths compute what the plain ones do: maps written straight into the
copy-on-write tiles, the matcher's field read from the tiles, packed field lookups, matching that
scores only the poses still refining."""

from __future__ import annotations

import math

import numpy as np
import pytest

from covplan.types import Odometry, Pose2D, Scan
from covplan_plugins.slam._fields import FAR_POINT, SIDE_REACH, NearestPointField, free_sides
from covplan_plugins.slam._scan_match import match_scans
from covplan_plugins.slam._tiles import TILE, TilePool, org_of
from covplan_plugins.slam.particle_filter import ParticleFilterParams, ParticleFilterSlam

from ._sim import ray_cast

ROOM = np.array([[0, 0, 8, 0], [8, 0, 8, 6], [8, 6, 0, 6], [0, 6, 0, 0], [3, 2, 4, 2], [4, 2, 4, 3]], dtype=float)
ANGLES = -math.pi + np.arange(360) * (2 * math.pi / 360)


def scan_at(x: np.ndarray, t: float, rng: np.random.Generator) -> Scan:
    return Scan(t, ANGLES, ray_cast(x, ANGLES, ROOM, 6.0) + rng.normal(0.0, 0.01, len(ANGLES)), 6.0)


def map_at(slam: ParticleFilterSlam, poses: np.ndarray, scan: Scan) -> None:
    """Integrate ``scan`` into every particle's map at ``poses`` (P, 3), without matching."""
    slam.poses = poses.copy()
    slam.first = True
    slam.correct(scan)


def test_own_copies_a_shared_tile_and_allocates_an_unknown_one() -> None:
    pool = TilePool(3, channels=2)
    pool.ensure(0, 0, 2, 2)
    win = pool.gather(0, 0, 2, 2)
    win[0, :, 5, 5] = (1.0, 7.0)
    touched = np.zeros((3, 2, 2), dtype=bool)
    touched[0, 0, 0] = True
    pool.scatter(win, touched, 0, 0)
    pool.resample(np.array([0, 0, 0]))
    shared = int(pool.table[0, -pool.ty0, -pool.tx0])
    # particle 1 takes its own copy of the shared tile, particle 2 a fresh unknown one
    pool.own(np.array([1, 2]), np.array([-pool.ty0, 1 - pool.ty0]), np.array([-pool.tx0, 1 - pool.tx0]))
    mine = int(pool.table[1, -pool.ty0, -pool.tx0])
    fresh = int(pool.table[2, 1 - pool.ty0, 1 - pool.tx0])
    assert len({shared, mine, fresh, 0}) == 4
    assert pool.ref[shared] == 2 and pool.ref[mine] == 1 and pool.ref[fresh] == 1
    assert (pool.pool[mine] == pool.pool[shared]).all() and not pool.pool[fresh].any()
    pool.pool[mine, 0, 5, 5] = -3.0  # particle 1 writes to its copy only
    after = pool.gather(0, 0, 2, 2)
    assert after[0, 0, 5, 5] == 1.0 and after[2, 0, 5, 5] == 1.0 and after[1, 0, 5, 5] == -3.0
    # a private tile is written in place; a tile nobody keeps any more is freed
    pool.own(np.array([1]), np.array([-pool.ty0]), np.array([-pool.tx0]))
    assert int(pool.table[1, -pool.ty0, -pool.tx0]) == mine
    pool.own(np.array([0, 2]), np.array([-pool.ty0, -pool.ty0]), np.array([-pool.tx0, -pool.tx0]))
    assert pool.ref[shared] == 0 and shared in pool.free_slots
    assert pool.tiles_in_use == 4


def test_tile_writes_match_single_particle_maps_across_a_resample() -> None:
    """Each particle's map is what a one-particle filter builds from the same scans at that
    particle's poses, also after a resample made particles share (then copy) tiles."""
    rng = np.random.default_rng(4)
    base = np.array([2.0, 1.0, 0.3])
    offsets = np.array([[0.0, 0.0, 0.0], [0.04, -0.03, 0.02], [-0.05, 0.02, -0.03], [0.02, 0.05, 0.01]])
    scans = [scan_at(base + [0.1 * k, 0.05 * k, 0.0], 0.1 * k, rng) for k in range(8)]
    multi = ParticleFilterSlam(ParticleFilterParams(particles=4))
    multi.reset(Pose2D(*base), 0)
    idx = np.array([2, 2, 0, 3])
    for k, scan in enumerate(scans):
        if k == 4:
            multi.maps.resample(idx)
        map_at(multi, base + [0.1 * k, 0.05 * k, 0.0] + offsets, scan)
    for j in range(4):
        single = ParticleFilterSlam(ParticleFilterParams(particles=1))
        single.reset(Pose2D(*base), 0)
        for k, scan in enumerate(scans):
            src = idx[j] if k < 4 else j
            map_at(single, (base + [0.1 * k, 0.05 * k, 0.0] + offsets[src])[None], scan)
        got, corner = multi.maps.dense(j)
        want, want_corner = single.maps.dense(0)
        assert corner == want_corner and got.shape == want.shape
        # log-odds and return counts exactly; the mean-return sums to float32 rounding (the cells
        # are measured from each filter's own window corner)
        assert np.array_equal(got[:3], want[:3])
        np.testing.assert_allclose(got[3:], want[3:], atol=1e-5)


@pytest.mark.parametrize("opts", [{}, {"sameSide": True}, {"subcell": False}, {"freeSide": True},
                                  {"freeSide": True, "subcell": False}])
def test_field_from_the_tiles_equals_the_field_of_the_dense_window(opts: dict) -> None:
    rng = np.random.default_rng(1)
    slam = ParticleFilterSlam(ParticleFilterParams(particles=5, linearUpdate=0.5, **opts))
    x = np.array([2.0, 1.0, 0.0])
    slam.reset(Pose2D(*x), 3)
    for k in range(1, 13):
        d = Pose2D(0.25, 0.0, 0.05)
        slam.predict(Odometry(0.1 * k, d))
        x = Pose2D(*x).compose(d).as_array()
        slam.correct(scan_at(x, 0.1 * k, rng))
    assert slam.n_processed > 3 and np.ptp(slam.poses[:, 0]) > 0  # the particles' maps differ
    lo = np.floor(slam.poses[0, :2] / (slam.params.delta * TILE)).astype(int) - 2
    bounds = (int(lo[0]), int(lo[1]), int(lo[0]) + 5, int(lo[1]) + 4)
    slam.maps.ensure(*bounds)
    fast = slam._pool_field(*bounds, threads=2)
    dense = slam._field(slam.maps.gather(*bounds), org_of(bounds[0], bounds[1], slam.params.delta), 1)
    assert fast.sided == dense.sided == bool(opts.get("freeSide") or opts.get("sameSide", False) and opts.get("subcell", True))
    assert fast.packed.tobytes() == dense.packed.tobytes()


def test_packed_lookup_equals_a_plain_nearest_point_lookup() -> None:
    """The packed field measures from the endpoint to its cell's nearest point, ``far`` outside the
    window, where a map has no occupied cell and (sided) behind the surface."""
    rng = np.random.default_rng(2)
    n, h, w, res = 3, 40, 50, 0.05
    near = np.empty((n, h, w, 4), dtype=np.float32)
    near[..., 0] = rng.uniform(0, w, (n, h, w))
    near[..., 1] = rng.uniform(0, h, (n, h, w))
    near[..., 2:] = rng.normal(size=(n, h, w, 2))
    near[2, ..., :2] = FAR_POINT
    origin = np.array([-1.0, 0.5])
    x = np.column_stack((rng.uniform(-1.2, 1.8, (n, 7)), rng.uniform(0.3, 2.7, (n, 7)),
                         rng.uniform(-3, 3, (n, 7)))).reshape(n, 3, 7).transpose(0, 2, 1)
    pts = rng.uniform(-0.5, 0.5, (n, 11, 2))
    fidx = np.array([1, 0, 2])
    for sided in (False, True):
        field = NearestPointField(near, origin, res, sided=sided)
        got = field.lookup(x, pts, fidx)
        c, s = np.cos(x[..., 2])[..., None], np.sin(x[..., 2])[..., None]
        gx = x[..., 0, None] + c * pts[:, None, :, 0] - s * pts[:, None, :, 1]
        gy = x[..., 1, None] + s * pts[:, None, :, 0] + c * pts[:, None, :, 1]
        fx, fy = (gx - origin[0]) / res, (gy - origin[1]) / res
        inside = (fx >= 0) & (fx < w) & (fy >= 0) & (fy < h)
        q = near[fidx[:, None, None], np.clip(fy, 0, h - 1).astype(int), np.clip(fx, 0, w - 1).astype(int)]
        want = np.minimum(np.hypot(fx - q[..., 0], fy - q[..., 1]) * res, field.far)
        any_side = np.where(inside, want, field.far)
        if sided:
            inside &= (gx - x[..., 0, None]) * q[..., 2] + (gy - x[..., 1, None]) * q[..., 3] >= 0
        want = np.where(inside, want, field.far)
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(field.lookup(x, pts, fidx, sided=False), any_side, rtol=1e-4, atol=1e-4)
        assert (got[2] == field.far).all()  # no occupied cell in map 2


def test_free_sides_count_the_free_cells_of_each_half_square() -> None:
    """A cell's side is (free cells of the west half of the 7 x 7 square around it minus the east
    half, south half minus north half): per cell against a plain count, beyond the window not
    free; a wall cell with free cells only to its west reads east (the way a beam from its free
    side goes), free all round reads zero (it matches any beam)."""
    rng = np.random.default_rng(3)
    free = rng.random((2, 12, 13)) < 0.5
    pi, iy, ix = np.nonzero(np.ones_like(free))
    got = free_sides(free, pi, iy, ix)
    r = SIDE_REACH
    fp = np.pad(free, ((0, 0), (r, r), (r, r)))
    for k in range(len(pi)):
        p, y, x = pi[k], iy[k] + r, ix[k] + r
        west, east = fp[p, y - r : y + r + 1, x - r : x].sum(), fp[p, y - r : y + r + 1, x + 1 : x + r + 1].sum()
        south, north = fp[p, y - r : y, x - r : x + r + 1].sum(), fp[p, y + 1 : y + r + 1, x - r : x + r + 1].sum()
        assert got[k].tolist() == [west - east, south - north]
    wall = np.zeros((1, 9, 9), dtype=bool)
    wall[0, :, :4] = True  # free west of x = 4
    one = free_sides(wall, np.array([0]), np.array([4]), np.array([4]))[0]
    assert one[0] > 0 and one[1] == 0
    assert free_sides(np.ones((1, 9, 9), dtype=bool), np.array([0]), np.array([4]), np.array([4])).tolist() == [[0, 0]]


def test_matching_a_batch_equals_matching_each_pose_alone() -> None:
    """Poses climb independently: scoring only the ones still refining does not couple them."""
    rng = np.random.default_rng(5)
    slam = ParticleFilterSlam(ParticleFilterParams(particles=1))
    truth = np.array([3.0, 3.0, 0.2])
    slam.reset(Pose2D(*truth), 0)
    map_at(slam, truth[None], scan_at(truth, 0.0, rng))
    bounds = (-1, -1, 3, 3)
    slam.maps.ensure(*bounds)
    field = slam._pool_field(*bounds, threads=1)
    hits = slam._beams(scan_at(truth, 0.1, rng))[0]
    starts = truth + rng.normal(0.0, [0.08, 0.08, 0.05], (6, 3))
    stages = slam._stages()
    k = len(starts)
    pts = np.broadcast_to(hits[None], (k, *hits.shape))
    valid = np.ones((k, len(hits)))
    x, score = match_scans(field, starts, pts, valid, np.zeros(k, dtype=np.int64), stages)
    for i in range(k):
        xi, si = match_scans(field, starts[i : i + 1], pts[:1], valid[:1], np.zeros(1, dtype=np.int64), stages)
        assert np.array_equal(xi[0], x[i]) and si[0] == score[i]
    assert np.abs(x[:, :2] - truth[:2]).max() < 0.03  # and they do climb to the truth
