"""A simulated differential-drive robot with a 2D LiDAR (defaults: iRobot Create 2 + RPLiDAR A2).

* Kinematics: exact unicycle integration of the commanded (v, omega) at a fixed internal step
  (``step``, default 5 ms), wheel speeds clamped to the Create 2's +-0.5 m/s (curvature kept).
* Odometry: the probabilistic odometry motion model of Thrun, Burgard & Fox (Probabilistic
  Robotics, table 5.6, ``sample_motion_model_odometry``) applied to the true motion of every
  odometry period (``odom_period``, default 0.05 s, independent of how often
  :meth:`read_odometry` is called, so the noise does not depend on the caller's loop rate).
  Each period's true motion is decomposed into (rot1, trans, rot2); the noisy increment uses
  variances ``alpha1 rot1^2 + alpha2 trans^2`` (rotations) and ``alpha3 trans^2 + alpha4
  (rot1^2 + rot2^2)`` (translation). The noisy increments are chained into an odometry pose;
  :meth:`read_odometry` returns the increment of that pose since the previous call.
  Defaults (a Create 2 on carpet): about 2 % distance and 2 deg heading drift (1 sigma) per metre
  driven at 0.3 m/s, about 4 deg per full in-place turn.
* LiDAR: vectorised ray casting of every beam against every edge of the true world (outer ring
  and holes) at the scan rate, Gaussian range noise, random dropouts (NaN), returns beyond
  ``max_range`` or under ``min_range`` are NaN. The scan is taken at one instant (no motion
  skew); beams are in the robot frame, CCW from the heading. Defaults model an RPLiDAR A2 at
  10 Hz: 360 deg, 400 beams (its 4 kHz sample rate / 10 Hz), 0.15-6 m (6 m as in the paper),
  1 cm range noise, 1 % dropouts.
* Collisions: the footprint is a disc of radius ``radius``; a step that would bring the disc's
  centre closer than ``radius`` to a world edge (and closer than it already is) is refused: the
  robot stops like a bumped Create 2 (wheel speeds zeroed until the next :meth:`drive`), the
  bumper on the contact side reads pressed and ``collisions`` counts the contact. The edges near
  the robot come from a bucket index (:class:`EdgeIndex`), so a world of tens of thousands of
  edges (an occupancy grid's exact cell edges) costs no more per step than a box.
* World: the polygon the loop gives (``configure``), less the ``obstacles`` option's polygons:
  things in the world the mission's map does not know (furniture moved). ``world`` is the
  result, for the caller's ground-truth metrics.

The footprint radius is the mission's core ``robot.radius``: the online loop passes it as
``configure(..., radius=...)`` (a plugin option of the same name would shadow a core key).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field
from shapely.geometry import Polygon

from covplan.geometry import point_segment_distance, project_onto_segments
from covplan.interfaces import Options, Robot
from covplan.types import Health, Odometry, Pose2D, Scan, wrap_angle

CREATE2_RADIUS = 0.17


class SimulatedParams(Options):
    step: float = Field(0.005, gt=0, le=0.1, description="internal integration step, seconds")
    wheel_base: float = Field(0.235, gt=0, description="distance between the wheels, metres")
    max_wheel_speed: float = Field(0.5, gt=0, description="wheel speed limit, m/s (Create 2: 0.5)")
    odom_period: float = Field(0.05, gt=0, description="period of the odometry noise model, seconds")
    alpha1: float = Field(0.005, ge=0, description="rotation noise from rotation (rad^2/rad^2)")
    alpha2: float = Field(0.02, ge=0, description="rotation noise from translation (rad^2/m^2)")
    alpha3: float = Field(0.03, ge=0, description="translation noise from translation (m^2/m^2)")
    alpha4: float = Field(0.0001, ge=0, description="translation noise from rotation (m^2/rad^2)")
    beams: int = Field(400, ge=1, description="LiDAR beams per scan")
    fov_deg: float = Field(360.0, gt=0, le=360.0, description="LiDAR field of view, degrees")
    min_range: float = Field(0.15, ge=0, description="LiDAR minimum range, metres")
    max_range: float = Field(6.0, gt=0, description="LiDAR maximum range, metres")
    range_sigma: float = Field(0.01, ge=0, description="Gaussian range noise, metres")
    dropout: float = Field(0.01, ge=0, le=1, description="probability that a beam returns nothing")
    scan_rate: float = Field(10.0, gt=0, description="scans per second")
    lidar: bool = Field(True, description="simulate the LiDAR at all")
    battery_life: float = Field(7200.0, gt=0, description="seconds from full to empty")
    obstacles: list[list[tuple[float, float]]] = Field(
        default_factory=list,
        description="extra obstacles in the true world (polygon rings, metres) that the map does not show",
    )


def with_obstacles(world: Polygon | None, obstacles: list[list[tuple[float, float]]]) -> Polygon | None:
    """``world`` less the ``obstacles`` rings; an obstacle that cuts the world in two leaves a
    MultiPolygon (every piece is kept: the robot is in one of them)."""
    if world is None or not obstacles:
        return world
    from shapely.geometry import Polygon as _P

    cut = world
    for ring in obstacles:
        ob = _P(ring)
        if not ob.is_valid or ob.area <= 0:
            raise ValueError(f"obstacle {ring[:3]}...: not a valid polygon ring")
        cut = cut.difference(ob)
    return cut


def world_edges(world) -> np.ndarray:
    """Every edge of the (multi)polygon's rings as an (E, 4) array (ax, ay, bx, by)."""
    if world is None or world.is_empty:
        return np.zeros((0, 4))
    polys = getattr(world, "geoms", [world])
    rings = [r for g in polys for r in (g.exterior, *g.interiors)]
    parts = []
    for ring in rings:
        c = np.asarray(ring.coords, dtype=float)[:, :2]
        parts.append(np.column_stack((c[:-1], c[1:])))
    edges = np.vstack(parts)
    keep = np.hypot(edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1]) > 0
    return edges[keep]


def ray_cast_dense(
    edges: np.ndarray, x: float, y: float, angles: np.ndarray, max_range: float
) -> np.ndarray:
    """Exact ranges from (x, y) along world-frame ``angles`` to the nearest edge (inf when none
    is within ``max_range``): every beam against every edge. The reference for :func:`ray_cast`."""
    if len(edges) == 0:
        return np.full(len(angles), np.inf)
    dx = np.cos(angles)[:, None]
    dy = np.sin(angles)[:, None]
    ax = edges[:, 0] - x
    ay = edges[:, 1] - y
    ex = edges[:, 2] - edges[:, 0]
    ey = edges[:, 3] - edges[:, 1]
    # p + t d = a + u e  =>  t = (a x e) / (d x e),  u = (a x d) / (d x e)
    denom = dx * ey - dy * ex
    num_t = ax * ey - ay * ex  # (E,)
    num_u = ax * dy - ay * dx  # (B, E)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / denom
        t = num_t * inv
        u = num_u * inv
    valid = (u >= -1e-12) & (u <= 1.0 + 1e-12) & (t > 0.0)
    t = np.where(valid, t, np.inf)
    r = t.min(axis=1)
    r[r > max_range] = np.inf
    return r


_TWO_PI = 2.0 * math.pi


def ray_cast(
    edges: np.ndarray, x: float, y: float, angles: np.ndarray, max_range: float
) -> np.ndarray:
    """Like :func:`ray_cast_dense` but each edge is tested only against the beams inside the
    angular interval it subtends from (x, y), so the work grows with beams x depth complexity
    instead of beams x edges. ``angles`` must increase and span less than one turn."""
    n = len(angles)
    out = np.full(n, np.inf)
    if len(edges) == 0 or n == 0:
        return out
    a0 = float(angles[0])
    rel = angles - a0  # increasing, in [0, 2 pi)
    rel2 = np.concatenate((rel, rel + _TWO_PI))
    ax = edges[:, 0] - x
    ay = edges[:, 1] - y
    bx = edges[:, 2] - x
    by = edges[:, 3] - y
    # cull edges whose nearest point is beyond max_range
    ex, ey = bx - ax, by - ay
    tt = np.clip(-(ax * ex + ay * ey) / (ex * ex + ey * ey), 0.0, 1.0)
    near = (ax + tt * ex) ** 2 + (ay + tt * ey) ** 2 <= max_range * max_range
    if not near.any():
        return out
    ax, ay, bx, by, ex, ey = ax[near], ay[near], bx[near], by[near], ex[near], ey[near]
    pa = np.arctan2(ay, ax)
    span = (np.arctan2(by, bx) - pa + math.pi) % _TWO_PI - math.pi
    start = np.where(span >= 0, pa, pa + span)
    s = (start - a0) % _TWO_PI
    eps = 1e-12
    lo = np.searchsorted(rel2, s - eps, side="left")
    hi = np.searchsorted(rel2, s + np.abs(span) + eps, side="right")
    counts = np.minimum(hi - lo, n)
    total = int(counts.sum())
    if total == 0:
        return out
    edge_of = np.repeat(np.arange(len(counts)), counts)
    first = np.cumsum(counts) - counts
    beam = (lo[edge_of] + np.arange(total) - first[edge_of]) % n
    th = angles[beam]
    dx, dy = np.cos(th), np.sin(th)
    exs, eys, axs, ays = ex[edge_of], ey[edge_of], ax[edge_of], ay[edge_of]
    denom = dx * eys - dy * exs
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (axs * eys - ays * exs) / denom
        u = (axs * dy - ays * dx) / denom
    ok = (u >= -1e-9) & (u <= 1.0 + 1e-9) & (t > 0.0) & (t <= max_range)
    np.minimum.at(out, beam[ok], t[ok])
    return out


class EdgeIndex:
    """Edges bucketed on a square grid of ``cell`` metres: each edge is listed in every bucket
    its bounding box grown by ``reach`` touches, so the edges within ``reach`` of a point are all
    in the point's own bucket. :meth:`distance` is exact up to ``reach`` and says ``reach``
    beyond it (enough for a clearance check that only needs to know "farther than this")."""

    def __init__(self, edges: np.ndarray, reach: float = 1.0, cell: float = 1.0) -> None:
        self.edges, self.reach, self.cell = edges, float(reach), float(cell)
        self._buckets: dict[tuple[int, int], np.ndarray] = {}
        if not len(edges):
            return
        lo = np.floor((np.minimum(edges[:, :2], edges[:, 2:]) - reach) / cell).astype(int)
        hi = np.floor((np.maximum(edges[:, :2], edges[:, 2:]) + reach) / cell).astype(int)
        lists: dict[tuple[int, int], list[int]] = {}
        for k in range(len(edges)):
            for i in range(lo[k, 0], hi[k, 0] + 1):
                for j in range(lo[k, 1], hi[k, 1] + 1):
                    lists.setdefault((i, j), []).append(k)
        self._buckets = {key: np.asarray(v) for key, v in lists.items()}

    def near(self, x: float, y: float) -> np.ndarray:
        """The edges (rows of ``edges``) that may lie within ``reach`` of (x, y)."""
        idx = self._buckets.get((math.floor(x / self.cell), math.floor(y / self.cell)))
        return self.edges[idx] if idx is not None else self.edges[:0]

    def distance(self, x: float, y: float) -> float:
        """min(distance to the nearest edge, ``reach``)."""
        e = self.near(x, y)
        return min(distance_to_edges(e, x, y), self.reach) if len(e) else self.reach


def distance_to_edges(edges: np.ndarray, x: float, y: float) -> float:
    """The distance from (x, y) to the nearest edge (inf without edges)."""
    if len(edges) == 0:
        return math.inf
    return float(point_segment_distance(np.array([x, y]), edges[:, :2], edges[:, 2:]).min())


def nearest_edge_point(edges: np.ndarray, x: float, y: float) -> np.ndarray:
    """The point of the nearest edge nearest to (x, y)."""
    p = np.array([x, y])
    q = project_onto_segments(p, edges[:, :2], edges[:, 2:])[1]
    return q[int(np.argmin(((p - q) ** 2).sum(axis=1)))]


def sample_odometry_motion(
    rng: np.random.Generator, delta: Pose2D, alphas: tuple[float, float, float, float]
) -> Pose2D:
    """A noisy version of the relative motion ``delta`` (Thrun et al., table 5.6)."""
    a1, a2, a3, a4 = alphas
    trans = math.hypot(delta.x, delta.y)
    if trans < 1e-9:
        rot1, rot2, sign = 0.0, delta.theta, 1.0
    else:
        rot1 = math.atan2(delta.y, delta.x)
        sign = 1.0
        if abs(rot1) > math.pi / 2:  # driving backwards: decompose as a reversed translation
            rot1 = float(wrap_angle(rot1 + math.pi))
            sign = -1.0
        rot2 = float(wrap_angle(delta.theta - rot1))
    n = rng.standard_normal(3)
    r1 = rot1 - n[0] * math.sqrt(a1 * rot1 * rot1 + a2 * trans * trans)
    tr = trans - n[1] * math.sqrt(a3 * trans * trans + a4 * (rot1 * rot1 + rot2 * rot2))
    r2 = rot2 - n[2] * math.sqrt(a1 * rot2 * rot2 + a2 * trans * trans)
    tr *= sign
    return Pose2D(tr * math.cos(r1), tr * math.sin(r1), float(wrap_angle(r1 + r2)))


class SimulatedRobot(Robot):
    """A differential-drive robot with a 2D LiDAR, simulated against a true world polygon."""

    name = "simulated"
    description = "simulated differential-drive robot + 2D LiDAR (Create 2 + RPLiDAR A2 defaults)"
    Params = SimulatedParams

    def __init__(self, params: SimulatedParams | None = None) -> None:
        super().__init__(params)
        self.world: Polygon | None = None
        self.start_pose = Pose2D(0.0, 0.0, 0.0)
        self.seed = 0
        self.radius = CREATE2_RADIUS
        self._configured = False

    # ----- lifecycle ---------------------------------------------------------------------

    def configure(
        self, world: Polygon | None, start: Pose2D, seed: int, *, radius: float | None = None
    ) -> None:
        """Set the true world, the start pose, the seed and (optionally) the footprint radius."""
        super().configure(world, start, seed)
        p = self.params
        self.radius = radius if radius is not None else CREATE2_RADIUS
        self.world = with_obstacles(world, p.obstacles)
        self._edges = world_edges(self.world)
        self._index = EdgeIndex(self._edges, reach=max(1.0, 2 * self.radius + 0.2))
        ss = np.random.SeedSequence(int(seed))
        odo_ss, lidar_ss = ss.spawn(2)
        self._odo_rng = np.random.default_rng(odo_ss)
        self._lidar_rng = np.random.default_rng(lidar_ss)
        half = math.radians(p.fov_deg) / 2.0
        if p.fov_deg >= 360.0:
            self.beam_angles = -math.pi + np.arange(p.beams) * (2 * math.pi / p.beams)
        else:
            self.beam_angles = np.linspace(-half, half, p.beams)
        self._pose = np.array([start.x, start.y, start.theta], dtype=float)
        self._t = 0.0
        self._steps = 0
        self._vl = self._vr = 0.0
        self.collisions = 0
        self._in_contact = False
        self._bump_side = (False, False)
        self._free = 0.0  # distance the centre may move before the next clearance check
        # odometry model state
        self._odo_steps = max(1, round(p.odom_period / p.step))
        self._odo_ref_true = Pose2D(start.x, start.y, start.theta)
        self._odo_pose = Pose2D(start.x, start.y, start.theta)
        self._odo_read = self._odo_pose
        # lidar state
        self._scan_steps = max(1, round(1.0 / (p.scan_rate * p.step)))
        self._scan_pose: tuple[float, np.ndarray] | None = None
        self._configured = True

    def connect(self) -> None:
        if not self._configured:
            self.configure(None, Pose2D(0.0, 0.0, 0.0), 0)

    # ----- commands ----------------------------------------------------------------------

    def drive(self, v: float, omega: float) -> None:
        half = self.params.wheel_base / 2.0
        vl, vr = v - omega * half, v + omega * half
        m = max(abs(vl), abs(vr))
        lim = self.params.max_wheel_speed
        if m > lim:
            vl, vr = vl * lim / m, vr * lim / m
        self._vl, self._vr = float(vl), float(vr)

    def stop(self) -> None:
        self._vl = self._vr = 0.0

    def wait(self, dt: float) -> None:
        n = max(0, round(dt / self.params.step))
        for _ in range(n):
            self._step()

    def now(self) -> float:
        return self._t

    # ----- simulation --------------------------------------------------------------------

    def _step(self) -> None:
        p = self.params
        h = p.step
        v = (self._vl + self._vr) / 2.0
        w = (self._vr - self._vl) / p.wheel_base
        x, y, th = self._pose
        if v != 0.0 or w != 0.0:
            if abs(w) < 1e-9:
                nx, ny = x + v * h * math.cos(th), y + v * h * math.sin(th)
            else:
                nx = x + v / w * (math.sin(th + w * h) - math.sin(th))
                ny = y - v / w * (math.cos(th + w * h) - math.cos(th))
            nth = float(wrap_angle(th + w * h))
            moved = math.hypot(nx - x, ny - y)
            if moved > 0.0 and len(self._edges):
                self._free -= moved
                if self._free <= 0.0:  # possibly near a wall: measure (else nothing can be hit)
                    d_new = self._index.distance(nx, ny)
                    if d_new < self.radius and d_new < self._index.distance(x, y):
                        self._collide(x, y, th)
                        nx, ny, nth = x, y, th  # blocked: stays put, wheels stopped
                        d_new = self._index.distance(x, y)
                    elif d_new > self.radius + 1e-3:
                        self._in_contact = False
                        self._bump_side = (False, False)
                    # the centre can move this far before the disc could touch an edge
                    self._free = d_new - self.radius - 1e-3
            self._pose[:] = (nx, ny, nth)
        self._t = (self._steps + 1) * h
        self._steps += 1
        if self._steps % self._odo_steps == 0:
            self._odometry_tick()
        if p.lidar and self._steps % self._scan_steps == 0:
            self._scan_pose = (self._t, self._pose.copy())

    def _collide(self, x: float, y: float, th: float) -> None:
        self._vl = self._vr = 0.0
        if not self._in_contact:
            self.collisions += 1
        self._in_contact = True
        near = self._index.near(x, y)
        q = nearest_edge_point(near if len(near) else self._edges, x, y)
        rel = float(wrap_angle(math.atan2(q[1] - y, q[0] - x) - th))
        self._bump_side = (rel >= -0.2, rel <= 0.2)  # (left, right); both near the front

    def _odometry_tick(self) -> None:
        true_now = Pose2D(*self._pose.tolist())
        delta = self._odo_ref_true.between(true_now)
        p = self.params
        noisy = sample_odometry_motion(self._odo_rng, delta, (p.alpha1, p.alpha2, p.alpha3, p.alpha4))
        self._odo_pose = self._odo_pose.compose(noisy)
        self._odo_ref_true = true_now

    # ----- sensors -----------------------------------------------------------------------

    def read_odometry(self) -> Odometry:
        delta = self._odo_read.between(self._odo_pose)
        self._odo_read = self._odo_pose
        return Odometry(self._t, delta)

    def read_scan(self) -> Scan | None:
        if self._scan_pose is None:
            return None
        t, pose = self._scan_pose
        self._scan_pose = None
        return self.scan_at(pose, t)

    def scan_at(self, pose: np.ndarray, t: float = 0.0) -> Scan:
        """The (noisy) scan seen from ``pose`` = (x, y, theta) in the world."""
        p = self.params
        r = ray_cast(self._edges, float(pose[0]), float(pose[1]), self.beam_angles + pose[2], p.max_range)
        rng = self._lidar_rng
        if p.range_sigma > 0:
            r = r + rng.normal(0.0, p.range_sigma, r.shape)
        if p.dropout > 0:
            r[rng.random(r.shape) < p.dropout] = np.inf
        r[(r > p.max_range) | (r < p.min_range)] = np.nan
        return Scan(t, self.beam_angles.copy(), r, p.max_range)

    def health(self) -> Health:
        left, right = self._bump_side if self._in_contact else (False, False)
        ratio = max(0.0, 1.0 - self._t / self.params.battery_life)
        return Health(battery_ratio=ratio, voltage_v=12.8 + 3.0 * ratio, current_a=-0.6,
                      bumper_left=left, bumper_right=right)

    def true_pose(self) -> Pose2D:
        return Pose2D(*self._pose.tolist())
