"""A Rao-Blackwellised particle filter SLAM in the style of GMapping (Grisetti et al. 2007).

Each particle carries a pose, a trajectory (a node in a shared ancestry tree) and an occupancy grid.
Grids are stored as 64 x 64-cell tiles in one pool with reference counts: particles share tiles
after resampling and copy a tile only when they write to it (copy-on-write), so 30-100 particles
at 5 cm fit in memory.

Per processed scan (after ``linearUpdate`` m or ``angularUpdate`` rad of travel):

1. every particle's pose is predicted by the odometry (motion noise ``srr/srt/str/stt``);
2. the matcher's occupancy in a local window of every particle's map is read from the tiles into
   one (P, H, W) byte array and turned into a likelihood field (``cv2.distanceTransformWithLabels``:
   per cell, the mean return of the nearest occupied cell; the return sums are read only at the
   occupied cells);
3. improved proposal: hill-climbing scan matching of each particle against its own map from its
   predicted pose (all particles at once, optionally coarse-to-fine), then ``K`` poses around the
   match are scored by likelihood x motion prior; their Gaussian is sampled and its normaliser
   multiplies the weight;
4. selective resampling when N_eff = 1 / sum(w^2) < ``resampleThreshold`` * N;
5. every particle integrates the scan into its map at its new pose (vectorised ray sampling),
   writing straight into its tiles: a tile it shares is copied first, no dense window is built.

A thick wall mapped from one side only pulls the matcher by its thickness: the near face's
returns fit the mapped far face. ``freeSide`` gives every occupied cell the side its observed-free
cells are on (:func:`free_sides`) and the matcher counts a return only from that side; GMapping's
free-cell test does not see it, the wall's inside being unknown. The proposal's likelihood keeps
every beam.

``wallAlong`` measures an endpoint to the wall through its nearest cell's mean return (across the
cell's free side) rather than to the mean return itself: along a wall the mean returns lie a cell
apart, and far returns, a beam spacing apart, otherwise fix the heading by that quantisation. With
distances that precise the likelihood can be sharp (``ogain`` 1), so the proposal's draws add
little noise to the maps.

Presets: ``accurate`` sets all three with 0.1 m / 0.1 rad updates, for a robot that maps as it
covers (several times slower: every tenth of a metre is matched); the defaults are GMapping's,
the faster choice for a long log or a dense laser (docs/results.md has the figures).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from pydantic import Field, model_validator

from covplan.grid import OccupancyGrid
from covplan.interfaces import Options, Slam
from covplan.types import Odometry, Pose2D, Scan, wrap_angle
from covplan_plugins.slam._fields import (
    NearestPointField,
    free_sides,
    nearest_points,
    nonzero3,
    points_field,
)
from covplan_plugins.slam._mapping import LO_MAX, LO_MIN, ray_samples, scan_beams
from covplan_plugins.slam._scan_match import between_poses, compose_poses, match_scans
from covplan_plugins.slam._tiles import (
    LO,
    MLO,
    N_CHANNELS,
    NHIT,
    SVX,
    SVY,
    SX,
    SY,
    TILE,
    TilePool,
    org_of,
)

ODO_HISTORY = 200  # odometry readings kept to place a late scan at its own time


class ParticleFilterParams(Options):
    """GMapping's option names; defaults are GMapping's where noted."""

    particles: int = Field(30, ge=1, le=1000, description="number of particles (GMapping 30)")
    delta: float = Field(0.05, gt=0, description="map resolution, m (GMapping 0.05)")
    maxUrange: float = Field(20.0, gt=0, description="usable laser range, m (matching and mapping)")
    maxRange: float = Field(80.0, gt=0, description="beams at or beyond this range are no returns, m")
    sigma: float = Field(0.05, gt=0, description="scan-matcher endpoint std, m (GMapping 0.05)")
    coarseSigma: float = Field(0.15, ge=0, description="std of a first, coarse matching stage, m (0 = off)")
    lsigma: float = Field(0.075, gt=0, description="beam likelihood std, m (GMapping 0.075)")
    ogain: float = Field(3.0, gt=0, description="likelihood smoothing gain (GMapping 3)")
    lskip: int = Field(0, ge=0, description="beams skipped between matched beams (GMapping 0)")
    lstep: float = Field(0.05, gt=0, description="initial translational search step, m (GMapping 0.05)")
    astep: float = Field(0.05, gt=0, description="initial angular search step, rad (GMapping 0.05)")
    iterations: int = Field(5, ge=1, description="step refinements of the matcher (GMapping 5)")
    minimumScore: float = Field(0.0, ge=0, description="below this matcher score the odometry is kept")
    srr: float = Field(0.1, ge=0, description="odometry error: translation from translation (GMapping 0.1)")
    srt: float = Field(0.2, ge=0, description="odometry error: translation from rotation (GMapping 0.2)")
    str_: float = Field(0.1, ge=0, alias="str", description="odometry error: rotation from translation (GMapping 0.1)")
    stt: float = Field(0.2, ge=0, description="odometry error: rotation from rotation (GMapping 0.2)")
    linearUpdate: float = Field(1.0, ge=0, description="process a scan after this travel, m (GMapping 1.0)")
    angularUpdate: float = Field(0.5, ge=0, description="process a scan after this rotation, rad (GMapping 0.5)")
    resampleThreshold: float = Field(0.5, gt=0, le=1, description="resample when N_eff < this * N (GMapping 0.5)")
    llsamplerange: float = Field(0.01, ge=0, description="proposal sampling half-range, m (GMapping 0.01)")
    llsamplestep: float = Field(0.01, gt=0, description="proposal sampling step, m (GMapping 0.01)")
    lasamplerange: float = Field(0.005, ge=0, description="proposal sampling half-range, rad (GMapping 0.005)")
    lasamplestep: float = Field(0.005, gt=0, description="proposal sampling step, rad (GMapping 0.005)")
    threads: int = Field(2, ge=1, description="threads for the per-particle distance transforms")
    refineTrajectory: bool = Field(True, description="trajectory(): re-match every scan against the final map")
    occ_logodds: float = Field(0.9, gt=0, description="log-odds added at a return")
    free_logodds: float = Field(-0.4, lt=0, description="log-odds added along a ray (the output map)")
    match_free_logodds: float = Field(
        -0.1, lt=0,
        description="log-odds a ray takes from the matcher's map: weak, so rays grazing a wall do not "
        "erode it (returns >= 10 % of passes keep a cell occupied, GMapping's fullnessThreshold)",
    )
    subcell: bool = Field(True, description="match endpoints to the mean return of the nearest occupied cell")
    sameSide: bool = Field(
        False, description="match an endpoint only to a cell hit from the same side: a thin wall's far face "
        "is not matched to its near face (a wall first seen at a grazing angle has a mean beam direction "
        "along it, so later grazing beams can read as the far side; freeSide avoids that)",
    )
    freeSide: bool = Field(
        False, description="the scan matcher matches an endpoint only to an occupied cell its beam reaches "
        "from the cell's observed-free side (the matcher map's free cells 2 and 3 cells from it along each "
        "axis): a thick wall's far face is not matched to its mapped near face, also at grazing angles (a "
        "cell free on both sides or none matches any beam; overrides sameSide's beam directions); best "
        "with wallAlong, ogain 1 and short update thresholds (the 'accurate' preset)",
    )

    wallAlong: float = Field(
        0.0, ge=0, le=3, description="with freeSide: an endpoint's distance is measured to the wall through "
        "its nearest cell's mean return (across the cell's free side), counting only what lies beyond this "
        "many cells along it, instead of to the mean return itself (0: the point)",
    )

    model_config = {"extra": "forbid", "populate_by_name": True}

    @model_validator(mode="after")
    def _wall_along_needs_sides(self) -> ParticleFilterParams:
        if self.wallAlong > 0 and not (self.freeSide and self.subcell):
            raise ValueError("wallAlong needs freeSide: true and subcell: true (the wall through a cell's "
                             "mean return runs across the cell's free side)")
        return self


class ParticleFilterSlam(Slam):
    """GMapping-style RBPF: improved proposal by scan matching, selective resampling, COW tile maps."""

    name = "particle_filter"
    description = "Rao-Blackwellised particle filter (GMapping-style): scan-matching proposal, selective resampling"
    Params = ParticleFilterParams
    presets = {
        "gmapping": {},
        "accurate": {"linearUpdate": 0.1, "angularUpdate": 0.1, "freeSide": True, "wallAlong": 1.0, "ogain": 1.0},
    }

    def __init__(self, params: ParticleFilterParams | None = None) -> None:
        super().__init__(params)
        self.reset(Pose2D(0.0, 0.0, 0.0), 0)

    # ----- state ------------------------------------------------------------------

    def reset(self, initial_pose: Pose2D, seed: int) -> None:
        super().reset(initial_pose, seed)
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        n = p.particles
        self.rng = np.random.default_rng(seed)
        self.maps = TilePool(n, N_CHANNELS if p.sameSide else SY + 1)
        x0 = initial_pose.as_array()
        self.poses = np.tile(x0, (n, 1))  # current (predicted) pose per particle
        self.last = self.poses.copy()  # pose at the last processed scan
        self.logw = np.zeros(n)
        self.odo = x0.copy()  # integrated raw odometry
        self.odo_last = x0.copy()  # raw odometry at the last processed scan
        self.acc_lin = self.acc_ang = 0.0
        self.first = True
        # ancestry tree: node pose, node parent, node's scan row
        self.node_pose: list[np.ndarray] = []
        self.node_parent: list[np.ndarray] = []
        self.node_row: list[int] = []
        self.node = np.full(n, -1, dtype=np.int64)  # current node of each particle
        self.rows_t: list[float] = []
        self.rows_odo: list[np.ndarray] = []
        self.rows_hits: list[np.ndarray] = []
        self._traj_cache: tuple[tuple[int, int], np.ndarray] | None = None
        self._win_bounds: tuple[int, int, int, int] | None = None  # the last matcher window
        self.n_processed = 0
        self.n_resamples = 0
        self.odo_hist: deque[tuple[float, np.ndarray]] = deque(maxlen=ODO_HISTORY)  # (t, odo) per reading

    def predict(self, odometry: Odometry) -> None:
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        d = odometry.delta.as_array()
        self.odo = compose_poses(self.odo, d)
        n = len(self.poses)
        trans = math.hypot(d[0], d[1])
        rot = abs(d[2])
        noise = self.rng.standard_normal((n, 3)) * motion_std(d, p)
        if self.first:  # no map yet: every particle dead-reckons from the given start pose, so
            noise[:] = 0.0  # the first scan is mapped at one pose (not a random heading per particle)
        self.poses = compose_poses(self.poses, d + noise)
        self.acc_lin += trans
        self.acc_ang += rot
        self.odo_hist.append((float(odometry.t), self.odo.copy()))

    def odometry_at(self, t: float) -> np.ndarray:
        """The integrated raw odometry pose at time ``t``: interpolated between the readings that
        bracket it (clamped to the short history kept)."""
        if not self.odo_hist:
            return self.odo.copy()
        return odometry_in(self.odo_hist, t)

    # ----- measurement ------------------------------------------------------------

    def correct(self, scan: Scan) -> None:
        """Process ``scan`` at its own time: odometry already applied past ``scan.t`` is taken off
        the particles for the update and put back after it (as GMapping looks up the odometry at
        the scan's stamp), so a scan older than the latest reading is not matched at a later pose."""
        newest = self.odo_hist[-1][0] if self.odo_hist else -math.inf
        if scan.t >= newest - 1e-9:
            self._correct(scan)
            return
        now = self.odo.copy()
        then = self.odometry_at(float(scan.t))
        self.poses = compose_poses(self.poses, np.broadcast_to(between_poses(now, then), self.poses.shape))
        self.odo = then
        self._correct(scan)
        self.poses = compose_poses(self.poses, np.broadcast_to(between_poses(then, now), self.poses.shape))
        self.odo = now

    def _correct(self, scan: Scan) -> None:
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        self.rows_t.append(float(scan.t))
        self.rows_odo.append(self.odo.copy())
        row = len(self.rows_t) - 1
        if p.refineTrajectory:
            self.rows_hits.append(self._beams(scan)[0][:: p.lskip + 1].astype(np.float32))
        if not self.first and self.acc_lin < p.linearUpdate and self.acc_ang < p.angularUpdate:
            return
        hits, rays = self._beams(scan)
        if len(hits) < 5:
            return
        if self.first:
            self._update_maps(hits, rays, row)
            self.first = False
        else:
            self._process(hits, rays)
            self._update_maps(hits, rays, row)
        self.acc_lin = self.acc_ang = 0.0
        self.last = self.poses.copy()
        self.odo_last = self.odo.copy()
        self.n_processed += 1

    def _beams(self, scan: Scan) -> tuple[np.ndarray, np.ndarray]:
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        s = Scan(scan.t, scan.angles, scan.ranges, min(scan.max_range, p.maxRange))
        hits, _, rays = scan_beams(s, p.maxUrange)
        return hits, rays

    def _window(self, rays: np.ndarray, margin: float) -> tuple[int, int, int, int]:
        """Global tile range covering every particle's rays (plus the particles' spread and
        ``margin`` m)."""
        return tile_window(self.poses, rays, margin, self.params.delta)  # type: ignore[attr-defined]

    def _process(self, hits: np.ndarray, rays: np.ndarray) -> None:
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        n = len(self.poses)
        tx0, ty0, tx1, ty1 = self._window(rays, 1.0)
        self.maps.ensure(tx0, ty0, tx1, ty1)
        self._win_bounds = (tx0, ty0, tx1, ty1)
        field = self._pool_field(tx0, ty0, tx1, ty1, p.threads)
        pts = hits[:: p.lskip + 1][None]
        valid = np.ones(pts.shape[:2])
        pidx = np.arange(n)
        fidx = pidx
        stages = self._stages()
        x, score = match_scans(field, self.poses, np.broadcast_to(pts, (n, *pts.shape[1:])), np.broadcast_to(valid, (n, pts.shape[1])), fidx, stages)
        matched = score > p.minimumScore

        def lookup(xx: np.ndarray) -> np.ndarray:
            # every beam: a beam the side test refused would cost its particle the largest
            # penalty, and particles would be resampled several times as often
            return field.lookup(xx, np.broadcast_to(pts, (n, *pts.shape[1:])), fidx, sided=False)

        centre = np.where(matched[:, None], x, self.poses)
        u = between_poses(self.odo_last, self.odo)
        guess = compose_poses(self.last, np.broadcast_to(u, self.last.shape))
        self.poses, gain = improved_proposal(lookup, centre, guess, u, p, self.rng)
        self.logw += gain
        self.logw -= self.logw.max()
        self.last_score = score
        self._resample(p, n)

    def _resample(self, p: ParticleFilterParams, n: int) -> None:
        """Selective resampling: systematic, only where the effective sample size is low."""
        w = np.exp(self.logw)
        w /= w.sum()
        neff = 1.0 / float((w**2).sum())
        self.neff = neff
        if neff < p.resampleThreshold * n:
            idx = systematic(w, self.rng)
            self.poses = self.poses[idx]
            self.node = self.node[idx]
            self.maps.resample(idx)
            self.logw = np.zeros(n)
            self.n_resamples += 1

    def _field(self, win: np.ndarray, origin: np.ndarray, threads: int) -> NearestPointField:
        """The matcher's likelihood field of windows ``win`` (P, C, H, W): the nearest cell that is
        occupied in the matcher's log-odds, measured to its mean return (``subcell``) or centre."""
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        if not p.freeSide:
            sums = win[:, NHIT : (SVY if p.sameSide else SY) + 1] if p.subcell else None
            return NearestPointField(nearest_points(win[:, MLO] > 0.0, sums, threads), origin, p.delta,
                                     sided=p.sameSide and p.subcell)
        occ = win[:, MLO] > 0.0
        pi, iy, ix = nonzero3(occ)
        vals = win[:, NHIT : SY + 1].transpose(0, 2, 3, 1)[pi, iy, ix] if p.subcell else None
        sides = free_sides(win[:, MLO] < 0.0, pi, iy, ix)
        return NearestPointField(points_field(occ, pi, iy, ix, vals, threads, sides), origin, p.delta,
                                 along=p.wallAlong or None)

    def _pool_field(self, tx0: int, ty0: int, tx1: int, ty1: int, threads: int) -> NearestPointField:
        """:meth:`_field` of every particle's window of global tiles [tx0, tx1) x [ty0, ty1), read
        from the tiles: the matcher's occupancy as one byte per cell, the return sums only at the
        occupied cells (the same field, without copying every channel of the window)."""
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        occ, *free = self.maps.compare(tx0, ty0, tx1, ty1, MLO, (np.greater, np.less) if p.freeSide else (np.greater,))
        pi, iy, ix = nonzero3(occ)
        sides = free_sides(free[0], pi, iy, ix) if p.freeSide else None
        vals = None
        if p.subcell:
            chans = slice(NHIT, (SVY if p.sameSide and not p.freeSide else SY) + 1)
            vals = self.maps.values(pi, iy + ty0 * TILE, ix + tx0 * TILE, chans)
        near = points_field(occ, pi, iy, ix, vals, threads, sides)
        return NearestPointField(near, org_of(tx0, ty0, p.delta), p.delta,
                                 sided=p.freeSide or (p.sameSide and p.subcell),
                                 along=p.wallAlong or None)

    def _stages(self) -> list[tuple[float, float, float, int]]:
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        stages = [(p.coarseSigma, 2 * p.lstep, 2 * p.astep, 2)] if p.coarseSigma > 0 else []
        return stages + [(p.sigma, p.lstep, p.astep, p.iterations)]

    def _update_maps(self, hits: np.ndarray, rays: np.ndarray, row: int) -> None:
        """Integrate the scan into every particle's map at its pose; extend the trajectories.

        Writes go straight to the particles' tiles (each written tile made private first), not
        through a dense copy of the window."""
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        res = p.delta
        n = len(self.poses)
        tx0, ty0, tx1, ty1 = self._window(rays, 0.3)
        bounds = self._win_bounds
        if bounds is not None and bounds[0] <= tx0 and bounds[1] <= ty0 and bounds[2] >= tx1 and bounds[3] >= ty1:
            tx0, ty0, tx1, ty1 = bounds  # the matcher's window: cells are measured from its corner
        self._win_bounds = None
        self.maps.ensure(tx0, ty0, tx1, ty1)
        write_scan(self.maps, self.poses, hits, ray_samples(rays, res), (tx0, ty0, tx1, ty1), p)
        # trajectory nodes
        self.node_pose.append(self.poses.copy())
        self.node_parent.append(self.node.copy())
        self.node_row.append(row)
        base = (len(self.node_row) - 1) * n
        self.node = base + np.arange(n)

    # ----- outputs ------------------------------------------------------------------

    def best(self) -> int:
        return int(np.argmax(self.logw))

    def _current(self) -> np.ndarray:
        """Best particle's pose now: its pose at the last processed scan composed with the raw
        odometry since (as GMapping's map -> odom correction), so the motion noise the particles
        carry between scans does not jitter the estimate."""
        b = self.best()
        return compose_poses(self.last[b], between_poses(self.odo_last, self.odo))

    @property
    def pose(self) -> Pose2D:
        x = self._current()
        return Pose2D(float(x[0]), float(x[1]), float(x[2]))

    @property
    def covariance(self) -> np.ndarray:
        w = np.exp(self.logw - self.logw.max())
        w /= w.sum()
        mu = (w[:, None] * self.poses).sum(0)
        d = self.poses - mu
        d[:, 2] = wrap_angle(d[:, 2])
        return np.einsum("p,pi,pj->ij", w, d, d)

    def _best_path(self) -> tuple[np.ndarray, np.ndarray]:
        """(scan rows, poses) of the best particle's processed scans, oldest first."""
        n = len(self.poses)
        node = int(self.node[self.best()])
        rows, poses = [], []
        while node >= 0:
            k, i = divmod(node, n)
            rows.append(self.node_row[k])
            poses.append(self.node_pose[k][i])
            node = int(self.node_parent[k][i])
        return np.array(rows[::-1], dtype=int), np.array(poses[::-1]).reshape(-1, 3)

    def trajectory(self) -> np.ndarray:
        """One row per scan: :meth:`interpolated_trajectory`, then (``refineTrajectory``) every
        scan re-matched against the best particle's final map (cached until the next scan)."""
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        key = (len(self.rows_t), self.n_processed)
        if self._traj_cache is not None and self._traj_cache[0] == key:
            return self._traj_cache[1].copy()
        traj = self.interpolated_trajectory()
        if p.refineTrajectory and len(traj) and self.n_processed:
            traj[:, 1:] = self._refine(traj[:, 1:])
        self._traj_cache = (key, traj)
        return traj.copy()

    def _refine(self, poses: np.ndarray, chunk: int = 128) -> np.ndarray:
        p: ParticleFilterParams = self.params  # type: ignore[assignment]
        res = p.delta
        arr, (cx, cy) = self.maps.dense(self.best())
        field = self._field(arr[None], np.array([cx * res, cy * res]), 1)
        return rematch(field, poses, self.rows_hits, p, chunk)

    def interpolated_trajectory(self) -> np.ndarray:
        """One row per scan: the best particle's poses at processed scans; in between, odometry
        from the previous processed pose with the drift to the next one spread linearly."""
        if not self.rows_t:
            return np.zeros((0, 4))
        t = np.array(self.rows_t)
        odo = np.array(self.rows_odo)
        rows, poses = self._best_path()
        out = np.empty((len(t), 3))
        if not len(rows):
            out[:] = compose_poses(self.initial_pose.as_array(), between_poses(odo[0], odo))
            return np.column_stack((t, out))
        return np.column_stack((t, spread_drift(odo, rows, poses, out)))

    def occupancy_grid(self) -> OccupancyGrid:
        res = self.params.delta  # type: ignore[attr-defined]
        arr, (cx, cy) = self.maps.dense(self.best(), slice(LO, LO + 1))
        return OccupancyGrid(arr[0].astype(float), res, (cx * res, cy * res))


# ----- the filter's steps, as functions of their inputs ------------------------------------------


def motion_std(d: np.ndarray, p: ParticleFilterParams) -> np.ndarray:
    """GMapping's sampling model: the std of each component of an odometry step ``d``,
    proportional to the motion in each component."""
    trans = math.hypot(d[0], d[1])
    rot = abs(d[2])
    sx = p.srr * abs(d[0]) + p.str_ * rot + 0.3 * p.srr * abs(d[1])
    sy = p.srr * abs(d[1]) + p.str_ * rot + 0.3 * p.srr * abs(d[0])
    st = p.stt * rot + p.srt * trans
    return np.array([sx, sy, st])


def systematic(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling of normalised weights ``w``: one uniform offset, n evenly spaced picks."""
    n = len(w)
    u = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(np.cumsum(w), u), n - 1)


def odometry_in(hist: deque[tuple[float, np.ndarray]], t: float) -> np.ndarray:
    """The odometry pose at ``t`` from a non-empty history of (t, pose) readings: interpolated
    between the readings that bracket it, clamped to the first and last."""
    ts = np.array([h[0] for h in hist])
    k = int(np.searchsorted(ts, t))
    if k <= 0:
        return hist[0][1].copy()
    if k >= len(ts):
        return hist[-1][1].copy()
    (ta, a), (tb, b) = hist[k - 1], hist[k]
    f = (t - ta) / (tb - ta) if tb > ta else 1.0
    rel = between_poses(a, b)
    return compose_poses(a, rel * f)


def tile_window(poses: np.ndarray, rays: np.ndarray, margin: float, res: float) -> tuple[int, int, int, int]:
    """Global tile range [tx0, tx1) x [ty0, ty1) covering every particle's rays: the first
    particle's, padded by the particles' spread (in position, and in heading times the longest
    ray) and ``margin`` m."""
    ends = rays[:, :2] * rays[:, 2:3]
    c, s = math.cos(poses[0, 2]), math.sin(poses[0, 2])
    wx = poses[0, 0] + c * ends[:, 0] - s * ends[:, 1]
    wy = poses[0, 1] + s * ends[:, 0] + c * ends[:, 1]
    spread = np.abs(poses[:, :2] - poses[0, :2]).max(axis=0)
    arm = float(np.hypot(ends[:, 0], ends[:, 1]).max())
    ang = float(np.abs(wrap_angle(poses[:, 2] - poses[0, 2])).max())
    pad = spread + margin + arm * ang
    lo = np.array([min(wx.min(), poses[0, 0]), min(wy.min(), poses[0, 1])]) - pad
    hi = np.array([max(wx.max(), poses[0, 0]), max(wy.max(), poses[0, 1])]) + pad
    tlo = np.floor(lo / (res * TILE)).astype(int)
    thi = np.floor(hi / (res * TILE)).astype(int) + 1
    return int(tlo[0]), int(tlo[1]), int(thi[0]), int(thi[1])


def improved_proposal(lookup, centre: np.ndarray, guess: np.ndarray, u: np.ndarray, p: ParticleFilterParams,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """GMapping's improved proposal: per particle, a Gaussian fitted to K poses around its match
    ``centre`` weighted by the scan's likelihood (``lookup``: beam distances to the map) times the
    motion prior around the odometry ``guess`` (step ``u`` since the last processed scan). Returns
    the poses drawn from it and each particle's log-weight gain (the log of its normaliser)."""
    n = len(centre)
    gx = np.arange(-p.llsamplerange, p.llsamplerange + 1e-12, p.llsamplestep)
    ga = np.arange(-p.lasamplerange, p.lasamplerange + 1e-12, p.lasamplestep)
    off = np.stack(np.meshgrid(gx, gx, ga, indexing="ij"), -1).reshape(-1, 3)
    samples = centre[:, None, :] + off[None]
    d = np.minimum(lookup(samples), 3 * p.lsigma)
    loglik = -(d**2).sum(-1) / (2 * p.lsigma**2) / p.ogain
    trans, rot = math.hypot(u[0], u[1]), abs(u[2])
    sxy = max(p.srr * trans + p.str_ * rot, 0.02)
    sth = max(p.stt * rot + p.srt * trans, 0.02)
    e = samples - guess[:, None, :]
    e[..., 2] = wrap_angle(e[..., 2])
    logprior = -0.5 * ((e[..., 0] ** 2 + e[..., 1] ** 2) / sxy**2 + e[..., 2] ** 2 / sth**2)
    lt = loglik + logprior
    m = lt.max(axis=1, keepdims=True)
    tau = np.exp(lt - m)
    eta = tau.sum(axis=1)
    wts = tau / eta[:, None]
    mu = (wts[..., None] * samples).sum(1)
    dev = samples - mu[:, None, :]
    cov = np.einsum("pk,pki,pkj->pij", wts, dev, dev) + np.diag(
        [(0.25 * p.llsamplestep) ** 2] * 2 + [(0.25 * p.lasamplestep) ** 2]
    )
    chol = np.linalg.cholesky(cov)
    draw = mu + np.einsum("pij,pj->pi", chol, rng.standard_normal((n, 3)))
    draw[:, 2] = wrap_angle(draw[:, 2])
    return draw, m[:, 0] + np.log(eta)


class _WindowCells:
    """Cells of a window of global tiles [tx0, tx1) x [ty0, ty1) for robot-frame points at every
    particle's pose: the window tile (flat over particles) and the cell within it."""

    def __init__(self, poses: np.ndarray, bounds: tuple[int, int, int, int], res: float) -> None:
        tx0, ty0, tx1, ty1 = bounds
        self.poses, self.res = poses, res
        self.org = org_of(tx0, ty0, res)
        self.hh, self.ww = (ty1 - ty0) * TILE, (tx1 - tx0) * TILE
        self.nty, self.ntx = self.hh // TILE, self.ww // TILE
        self.shift = TILE.bit_length() - 1  # TILE is a power of two: cell // TILE, cell % TILE as bit ops
        self.row0 = (np.arange(len(poses)) * self.nty)[:, None]
        self.c, self.s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]

    def axis(self, base: np.ndarray, a: np.ndarray, u: np.ndarray, b: np.ndarray, v: np.ndarray, o: float,
             size: int) -> tuple[np.ndarray, np.ndarray]:
        """(P, k) window cell index along one axis, ``floor((base + a u - b v - o) / res)``
        clipped to [0, size), and that coordinate in cell units (in place, one buffer)."""
        f = a * u
        f += base
        f -= b * v
        f -= o
        f /= self.res
        # truncation is floor for f >= 0, and a negative f clips to 0 either way; int32 halves
        # the memory the index arithmetic streams through (windows are far below 2^31 cells)
        i = f.astype(np.int32)
        np.clip(i, 0, size - 1, out=i)
        return i, f

    def cells(self, local: np.ndarray, frac: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Window tile (P*nty*ntx flat) and cell within it (TILE*TILE flat) of robot-frame points
        ``local`` at every particle's pose; with ``frac``, the x, y within the cell (cell units)."""
        c, s, shift, poses = self.c, self.s, self.shift, self.poses
        ix, fx = self.axis(poses[:, 0, None], c, local[:, 0], s, local[:, 1], self.org[0], self.ww)
        iy, fy = self.axis(poses[:, 1, None], s, local[:, 0], -c, local[:, 1], self.org[1], self.hh)
        key = ((self.row0 + (iy >> shift)) * self.ntx + (ix >> shift)).reshape(-1)
        inner = (((iy & (TILE - 1)) << shift) | (ix & (TILE - 1))).reshape(-1)
        if not frac:
            return key, inner, None, None
        fx -= ix
        fy -= iy
        return key, inner, np.clip(fx, 0.0, 1.0, out=fx).reshape(-1), np.clip(fy, 0.0, 1.0, out=fy).reshape(-1)


def write_scan(maps: TilePool, poses: np.ndarray, hits: np.ndarray, free: np.ndarray,
               bounds: tuple[int, int, int, int], p: ParticleFilterParams) -> None:
    """Integrate a scan (returns ``hits``, free-space samples ``free``, robot frame) into every
    particle's map at its pose, inside the window ``bounds`` (already allocated). Writes go straight
    to the particles' tiles (each written tile made private first), not through a dense copy."""
    tx0, ty0, tx1, ty1 = bounds
    n = len(poses)
    win = _WindowCells(poses, bounds, p.delta)
    fkey, finner, _, _ = win.cells(free, False)
    okey, oinner, ox, oy = win.cells(hits, True)
    # the tiles written (free and return cells), made private to their particle
    touched = np.zeros(n * win.nty * win.ntx, dtype=bool)
    touched[fkey] = True
    touched[okey] = True
    tp, tty, ttx = np.unravel_index(np.flatnonzero(touched), (n, win.nty, win.ntx))
    maps.own(tp, tty + (ty0 - maps.ty0), ttx + (tx0 - maps.tx0))
    pool = maps.pool
    wslot = maps._sub(tx0, ty0, tx1, ty1).reshape(-1) * (pool.shape[1] * TILE * TILE)
    fi, oi = wslot[fkey] + finner, wslot[okey] + oinner  # flat pool index of channel 0
    flat = pool.reshape(-1)
    plane = TILE * TILE
    for ch, miss in ((LO, p.free_logodds), (MLO, p.match_free_logodds)):
        f, o = fi + ch * plane, oi + ch * plane
        before = flat[o]
        flat[f] = np.clip(flat[f] + miss, LO_MIN, LO_MAX)  # duplicates count once
        flat[o] = np.clip(before + p.occ_logodds, LO_MIN, LO_MAX)  # a return beats a miss
    np.add.at(flat, oi + NHIT * plane, 1.0)
    np.add.at(flat, oi + SX * plane, ox)
    np.add.at(flat, oi + SY * plane, oy)
    if p.sameSide:
        ang = np.arctan2(hits[:, 1], hits[:, 0])[None, :] + poses[:, 2:3]  # world beam directions
        np.add.at(flat, oi + SVX * plane, np.cos(ang).reshape(-1))
        np.add.at(flat, oi + SVY * plane, np.sin(ang).reshape(-1))


def rematch(field: NearestPointField, poses: np.ndarray, rows_hits: list[np.ndarray], p: ParticleFilterParams,
            chunk: int = 128) -> np.ndarray:
    """Every scan's returns (``rows_hits``) re-matched against one map's ``field`` from ``poses``,
    ``chunk`` scans at a time; a pose whose match scores too low is kept."""
    m = max((len(h) for h in rows_hits), default=0)
    out = poses.copy()
    stages = [(p.sigma, p.lstep, p.astep, p.iterations)]
    for a in range(0, len(poses), chunk):
        hs = rows_hits[a : a + chunk]
        k = len(hs)
        pts = np.zeros((k, m, 2))
        valid = np.zeros((k, m))
        for i, h in enumerate(hs):  # per scan, not per beam
            pts[i, : len(h)] = h
            valid[i, : len(h)] = 1.0
        x, score = match_scans(field, poses[a : a + k], pts, valid, np.zeros(k, dtype=np.int64), stages)
        ok = score > np.maximum(p.minimumScore, 0.2 * valid.sum(1))
        out[a : a + k][ok] = x[ok]
    return out


def spread_drift(odo: np.ndarray, rows: np.ndarray, poses: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Poses at every scan (``out``, filled) from the raw odometry ``odo`` per scan and the filter's
    ``poses`` at the processed scans ``rows``: odometry from the previous processed pose, with the
    drift to the next one spread linearly; before the first, dead reckoning backwards from it."""
    k = np.arange(len(odo))
    seg = np.clip(np.searchsorted(rows, k, side="right") - 1, 0, len(rows) - 1)
    a = rows[seg]
    pa = poses[seg]
    rel = between_poses(odo[a], odo)
    est = compose_poses(pa, rel)
    has_next = seg + 1 < len(rows)
    nb = np.minimum(seg + 1, len(rows) - 1)
    b = rows[nb]
    pred_b = compose_poses(pa, between_poses(odo[a], odo[b]))
    corr = between_poses(pred_b, poses[nb])  # drift over the segment, in pred_b's frame
    frac = np.where(has_next & (b > a), (k - a) / np.maximum(b - a, 1), 0.0)
    frac = np.clip(frac, 0.0, 1.0)
    # apply a fraction of the correction as a world-frame offset at the end point
    c, s = np.cos(pred_b[:, 2]), np.sin(pred_b[:, 2])
    dxw = c * corr[:, 0] - s * corr[:, 1]
    dyw = s * corr[:, 0] + c * corr[:, 1]
    out[:, 0] = est[:, 0] + frac * dxw
    out[:, 1] = est[:, 1] + frac * dyw
    out[:, 2] = wrap_angle(est[:, 2] + frac * corr[:, 2])
    return out
