"""The online drive loop (``covplan run``): robot + SLAM + path follower in closed loop.

Every control period (``online.dt``): the controller turns the SLAM pose into (v, omega), the
robot drives for ``dt``, its odometry goes to ``slam.predict`` and, at most every
``online.scan_period``, its newest scan to ``slam.correct``. The loop stops when the controller
has finished the path, on the time or distance budget, or on a robot fault (the robot is stopped,
everything recorded so far is kept, then the fault is re-raised).

Outputs in the run directory: ``trajectory.csv`` (appended and flushed row by row, so a crash
keeps what was driven), the online metrics merged into ``metrics.json`` and the figure
``figures/driven.png``. Plugins are found through the registry only; the core never imports
``covplan_plugins``.

The paper's online blocks (Sec. V, Fig. 1) run inside the loop:

* the *area coverage function*: a :class:`covplan.coverage.CoverageGrid` accumulates the swath at
  the estimated poses (``A_cov(t)`` in ``coverage.csv``); before each sweep it tries lateral
  offsets of the sweep and takes the one with the largest delta-A that stays in the free space
  (``corrections`` in ``events.json``);
* the *dynamic area update*: every ``area_update_interval`` the SLAM grid's boundary is registered
  to the mission map by ICP (:func:`covplan.area_update.area_error`); ``E_area > epsilon_th``
  triggers a re-plan over what is left, from the current pose;
* obstacles the map does not know: the next ``block_check_distance`` of the path is checked
  against the SLAM map's occupied cells (inflated by the robot radius); a blocked path re-plans.

Re-plans are logged with their cause and figures in ``replans.json``.

:class:`CoverageLoop` keeps each concern in a small method so that the coverage function and
dynamic re-planning (issue 7) can be added by overriding or extending them.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from shapely.geometry import Polygon

from covplan.errors import CovplanError, NothingToCover, RobotFault
from covplan.frames import IDENTITY, PlanningFrame
from covplan.geometry import nearest_inside
from covplan.interfaces import Controller, Robot, Slam
from covplan.mission import Mission
from covplan.outputs import write_metrics
from covplan.registry import Registry
from covplan.types import Plan, Pose2D, Segment

TRAJECTORY_HEADER = "t,x_true,y_true,theta_true,x_est,y_est,theta_est,v_cmd,omega_cmd"
TRAJECTORY_COLUMNS = TRAJECTORY_HEADER.split(",")


@dataclass
class RunResult:
    """What an online run produced."""

    metrics: dict[str, Any]
    out_dir: Path | None
    trajectory: np.ndarray  # rows of TRAJECTORY_COLUMNS, NaN where unknown
    grid: Any = None  # the final SLAM map (OccupancyGrid) if the back-end gave one
    stop_reason: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def completed(self) -> bool:
        return self.stop_reason == "finished"

    @property
    def target_met(self) -> bool:
        """The run reached its target: the coverage target, or nothing reachable left worth a
        sweep. False for a run that ended short, on a fault or interrupted."""
        return bool(self.metrics.get("target_met", False))

    def summary(self) -> str:
        m = self.metrics
        parts = [
            f"drove {m.get('driven_length_m', 0.0):.1f} m in {m.get('duration_s', 0.0):.1f} s "
            f"(wall {m.get('wall_time_s', 0.0):.1f} s)",
            f"cross-track RMS {m.get('cross_track_rms_m', float('nan')):.3f} m",
            f"{int(m.get('collisions', 0))} collisions",
        ]
        if m.get("ate_rmse_m") is not None:
            parts.append(f"ATE {m['ate_rmse_m']:.3f} m")
        cov = [f"coverage estimated {m.get('coverage_ratio_estimated', float('nan')):.3f}"]
        if m.get("coverage_ratio_actual") is not None:
            cov.append(f"true {m['coverage_ratio_actual']:.3f}")
        if m.get("coverage_ratio_reachable") is not None:
            cov.append(f"true of the reachable {m['coverage_ratio_reachable']:.3f}")
        parts.append(", ".join(cov))
        parts.append(f"stop: {self.stop_reason}")
        return "ran " + ", ".join(parts)


class TrajectoryWriter:
    """``trajectory.csv``, one row per control period, flushed as it is written."""

    def __init__(self, path: Path | None, frame: PlanningFrame = IDENTITY) -> None:
        self.path = path
        self.frame = frame  # rows are planning-frame poses; the file is in the caller's frame
        self._f: IO[str] | None = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(path, "w", encoding="utf-8", newline="")  # noqa: SIM115 - kept open
            self._f.write(TRAJECTORY_HEADER + "\n")
            self._f.flush()

    @staticmethod
    def _fmt(x: float, digits: int) -> str:
        return "" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"

    def write(self, row: tuple[float, ...]) -> None:
        if self._f is None:
            return
        if not self.frame.is_identity:
            xy, th = self.frame.poses_to_output(np.array([row[1:3], row[4:6]]), np.array([row[3], row[6]]))
            row = (row[0], *xy[0], th[0], *xy[1], th[1], *row[7:])
        digits = (3, 4, 4, 5, 4, 4, 5, 4, 4)
        self._f.write(",".join(self._fmt(v, d) for v, d in zip(row, digits, strict=True)) + "\n")
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def start_pose(plan: Plan, clearance: float = 0.0) -> Pose2D:
    """The plan's start point, heading toward the first path point that differs from it. With
    ``clearance``, a start nearer than that to the area's walls (a default start is a boundary
    vertex) is moved to the nearest point that far inside: a robot is not put down touching a wall."""
    path = plan.path
    p0 = np.asarray(plan.start, dtype=float)
    if clearance > 0:
        from shapely.geometry import Point

        if plan.area.exterior.distance(Point(p0)) < clearance or any(
                h.distance(Point(p0)) < clearance for h in plan.area.interiors):
            inner = plan.area.buffer(-clearance)
            if not inner.is_empty:
                p0 = nearest_inside(inner, p0, inset=1e-3)
    for q in path[1:]:
        d = q - p0
        if math.hypot(d[0], d[1]) > 1e-6:
            return Pose2D(float(p0[0]), float(p0[1]), math.atan2(d[1], d[0]))
    return Pose2D(float(p0[0]), float(p0[1]), 0.0)


def mission_map(mission: Mission, plan: Plan):
    """The free space of the mission's map as the robot would know it: a map_server area's free
    cells exactly (see :func:`mission_world`), else the plan's area."""
    spec = mission.area
    if spec.file is not None and Path(spec.file).suffix.lower() in (".yaml", ".yml"):
        from covplan.area_update import exact_free_space
        from covplan.grid import OccupancyGrid

        free = exact_free_space(OccupancyGrid.load_ros(mission.resolve_path(spec.file)),
                                near=np.asarray(plan.start, dtype=float))
        if isinstance(free, Polygon) and not free.is_empty:
            return free
    return plan.area


def map_specks(area: Polygon, free) -> Polygon:
    """The obstacles of the exact map that the plan's area leaves out and that stand free inside
    it (noise cells, a table leg): islands of ``area`` less ``free`` that touch no wall of the
    area. Re-plans keep clear of them; the slivers where the simplified outline and the cells
    differ along the walls are not among them."""
    from shapely.geometry import MultiPolygon

    if free is area or free.equals(area):
        return Polygon()
    diff = area.difference(free)
    parts = [g for g in getattr(diff, "geoms", [diff]) if isinstance(g, Polygon) and g.area > 0]
    walls = area.boundary
    islands = [g for g in parts if not g.buffer(1e-6).intersects(walls)]
    return MultiPolygon(islands) if islands else Polygon()


def reachable_component_of(geom, xy: np.ndarray):
    """The polygon of ``geom`` holding ``xy`` (or the nearest), None for an empty one."""
    from covplan.area_update import reachable_component

    return reachable_component(geom, xy)


def map_intrusions(area: Polygon, free, min_depth: float = 0.03):
    """Where the exact map's walls stand inside the plan's (simplified) area by more than
    ``min_depth``: the parts of ``area`` less ``free`` that survive an opening by half that.
    Re-plans and detours keep their clearance from these too, as the guard does."""
    if free is area or free.equals(area):
        return Polygon()
    diff = area.difference(free)
    return diff.buffer(-min_depth / 2, join_style="mitre").buffer(min_depth / 2, join_style="mitre")


def mission_world(mission: Mission, plan: Plan):
    """The true world for simulators: ``robot.world``, else the mission's area.

    A map_server map (either of them a ``.yaml`` file) gives its free cells exactly
    (:func:`covplan.area_update.exact_free_space`: occupied and unknown cells solid, every speck
    kept, the piece holding the start), not the simplified polygon the planner extracts from it,
    which drops small obstacles a real robot would hit. Other specs are prepared like an area.
    """
    spec = mission.robot.world if mission.robot.world is not None else mission.area
    if spec.file is not None and Path(spec.file).suffix.lower() in (".yaml", ".yml"):
        import shapely

        from covplan.area_update import exact_free_space
        from covplan.grid import load_map, read_map_yaml

        meta = read_map_yaml(mission.resolve_path(spec.file))
        pivot = np.asarray(meta.origin, dtype=float)
        c, s = math.cos(meta.yaw), math.sin(meta.yaw)

        def to_plan(xy: np.ndarray) -> np.ndarray:  # the map's own axes -> planning metres
            world = (xy - pivot) @ np.array([[c, s], [-s, c]]) + pivot
            return plan.frame.from_output(world)

        def from_plan(xy: np.ndarray) -> np.ndarray:
            return (plan.frame.to_output(xy) - pivot) @ np.array([[c, -s], [s, c]]) + pivot

        near = from_plan(np.asarray(plan.start, dtype=float).reshape(1, 2))[0]
        return shapely.transform(exact_free_space(load_map(meta), near=near), to_plan)
    if mission.robot.world is None:
        return plan.area
    from covplan.area import prepare_area

    return prepare_area(mission.robot.world, mission.base_dir, frame=plan.frame).polygon


class CoverageLoop:
    """One online run. ``run()`` = build, begin, ``step()`` until a stop reason, finish."""

    #: after a bump: back off this fast (m/s) for this long (s), then turn away from the bumped
    #: side by ``recovery_turn`` rad before the controller takes over again
    recovery_speed = 0.1
    recovery_time = 0.6
    recovery_turn = 0.35
    recovery_omega = 1.0
    #: after this many bumps without progress, skip the current leg of the path if the
    #: controller can (``skip_leg()``); give up ("stuck") after ``max_bumps_without_progress``
    skip_after_bumps = 3
    max_bumps_without_progress = 8
    #: metres kept beyond the footprint radius around obstacles when re-planning
    safety_margin = 0.1
    #: wall reference (``online.wall_reference``): each scan measures the robot's distance to the
    #: mapped walls within ``wall_reach`` m; the pose the follower steers by (and the coverage grid
    #: sweeps with) is the SLAM pose shifted by the filtered difference (``wall_gain`` per scan).
    #: Where no wall is seen the last shift fades with the distance from where a wall was last
    #: seen (1/e per ``wall_fade_distance`` m): a SLAM map's error changes with the place, not time
    wall_gain = 0.5
    wall_reach = 2.0
    wall_fade_distance = 3.0
    #: guard (``online.guard``): no forward motion that brings the centre within ``robot.radius``
    #: of an occupied cell of the SLAM map (walls included) ``guard_lookahead`` m ahead; held
    #: ``guard_patience`` s without progress, a transit is re-linked around the obstacle, a sweep
    #: leg is skipped
    guard_lookahead = 0.04
    guard_patience = 1.5
    guard_reach = 1.0
    #: the guard reads the latest scan too: a point the step brings this much nearer (metres)
    #: and within the radius stops it (range noise moves all of them alike, not the difference)
    scan_guard_approach = 0.002
    #: the route keeps ``follow_margin`` beyond the robot radius from the mapped walls: points
    #: nearer are moved off, by at most ``follow_shift`` (see :meth:`_off_walls`)
    follow_margin = 0.03
    follow_shift = 0.1
    #: re-plans bounded by progress: one that is followed by less than ``replan_min_gain`` of
    #: coverage (ratio of the area) is fruitless; ``replans_without_gain`` fruitless ones in a
    #: row end the run short ("given up")
    replan_min_gain = 0.003
    replans_without_gain = 3
    #: a delta-A shift of a sweep keeps this much beyond the robot radius from the map's walls
    correction_clearance = 0.06
    #: the route is cut where its centre would come nearer than the radius plus this to the
    #: exact map's walls, and the gaps linked around (see :mod:`covplan.drivable`)
    drive_clearance = 0.02

    def __init__(
        self,
        mission: Mission,
        plan: Plan,
        out_dir: str | Path | None,
        *,
        figures: bool = True,
        registry: Registry | None = None,
        robot: Robot | None = None,
        slam: Slam | None = None,
        controller: Controller | None = None,
    ) -> None:
        self.mission = mission
        self.plan = plan
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.figures = figures
        self.registry = registry
        self.robot, self.slam, self.controller = robot, slam, controller
        self.online = mission.online
        self.rows: list[tuple[float, ...]] = []
        self.cte: list[float] = []
        self.bumps = 0
        self.skipped_legs = 0
        self.notes: list[str] = []
        self._writer: TrajectoryWriter | None = None

    # ----- setup -------------------------------------------------------------------------

    def build(self) -> None:
        """Instantiate the plugins the caller did not give and configure the robot."""
        from covplan.planner import instantiate

        if self.registry is None and None in (self.robot, self.slam, self.controller):
            from covplan.plugins import default_registry

            self.registry = default_registry()
        if self.robot is None:
            self.robot = instantiate(self.mission, "robot", self.registry)  # type: ignore[assignment]
        if self.slam is None:
            self.slam = instantiate(self.mission, "slam", self.registry)  # type: ignore[assignment]
        if self.controller is None:
            self.controller = instantiate(self.mission, "controller", self.registry)  # type: ignore[assignment]
        self.world = mission_world(self.mission, self.plan)
        self.start = start_pose(self.plan, clearance=self.mission.robot.radius + self.follow_margin)
        self._configure_robot()
        # the robot's own world where it has one (extra obstacles of its own): the ground truth
        robot_world = getattr(self.robot, "world", None)
        if robot_world is not None and not robot_world.is_empty:
            self.world = robot_world

    def _configure_robot(self) -> None:
        """``configure(world, start, seed)``, plus ``radius=`` (core robot.radius) if it takes it."""
        kwargs: dict[str, Any] = {}
        try:
            params = inspect.signature(self.robot.configure).parameters
            if "radius" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()):
                kwargs["radius"] = self.mission.robot.radius
        except (TypeError, ValueError):
            pass
        self.robot.configure(self.world, self.start, self.mission.seed, **kwargs)

    def begin(self) -> None:
        """Reset SLAM and the controller, open the trajectory file (robot already connected)."""
        self.slam.reset(self.start, self.mission.seed)
        self._senses, self._pose_at = 0, -1
        self.controller.reset(self.plan.path)
        self._writer = TrajectoryWriter(self.out_dir / "trajectory.csv" if self.out_dir else None, self.plan.frame)
        self.t0 = self.robot.now()
        self.wall0 = time.perf_counter()
        self._last_correct = -math.inf
        self._recover_until = -math.inf
        self._recover_turn_until = -math.inf
        self._recover_turn_dir = 0.0
        self._bumped = False
        self._bumps_here = 0
        self._progress_at_bump = -math.inf
        self.bump_log: list[dict[str, Any]] = []
        self.guard_log: list[dict[str, Any]] = []
        self.skip_log: list[dict[str, Any]] = []
        self._guarded_since = -math.inf
        self._guard_progress = -math.inf
        self._begin_online()
        self._record(0.0, 0.0)

    # ----- one control period ------------------------------------------------------------

    def step(self) -> str | None:
        """Command, drive ``dt``, sense, record, check. Returns a stop reason or None."""
        if self.controller.done:
            reason = self.route_done()
            if reason is not None:
                return reason
        v, w = self.command()
        self.robot.drive(v, w)
        self.robot.wait(self.online.dt)
        self.sense()
        self._record(v, w)
        self.check_health()
        self.update_coverage()
        self.supervise()
        return self.stop_reason()

    def slam_pose(self) -> Pose2D:
        """The SLAM pose, read once per :meth:`sense` (only that changes it; a particle filter
        composes it from its best particle on every read)."""
        if self._pose_at != self._senses:
            self._pose, self._pose_at = self.slam.pose, self._senses
        return self._pose

    def follow_pose(self) -> Pose2D:
        """The SLAM pose, shifted by the wall reference: what the follower steers by."""
        e = self.slam_pose()
        fix = getattr(self, "_wall_fix", None)
        if fix is None or not fix.any():
            return e
        return Pose2D(e.x + float(fix[0]), e.y + float(fix[1]), e.theta)

    def command(self) -> tuple[float, float]:
        """(v, omega) from the controller, or a back-off while recovering from a bump."""
        pose = self.follow_pose()
        now = self.robot.now()
        if now < self._recover_until:
            return -self.recovery_speed, 0.0
        if now < self._recover_turn_until:
            return 0.0, self._recover_turn_dir * self.recovery_omega
        v, w = self.controller.command(pose)
        self.cte.append(float(self.controller.cross_track_error))
        if v > 0 and self.online.guard and self._guard_blocks(v):
            self._on_guard(now)
            return 0.0, w
        self._guarded_since = -math.inf
        return v, w

    def _unmapped(self):
        """(grid, mask, tree) of the SLAM map's occupied cells that the mission map does not
        explain (see :func:`~covplan.area_update.unmapped_occupied`), with a k-d tree over their
        (ix, iy) indices (None when there are none); once per map refresh. The mapped walls are
        guarded against exactly, with the map's own edges: the SLAM grid blurs them by a cell or so."""
        grid, states = self._map()
        if grid is None or states is None:
            return None
        cached = getattr(self, "_unmapped_cache", None)
        if cached is None or cached[0] is not states:
            from scipy.spatial import cKDTree

            from covplan.area_update import unmapped_occupied

            occ = unmapped_occupied(grid, self.map_free, states=states)
            iy, ix = np.nonzero(occ)
            tree = cKDTree(np.column_stack([ix, iy])) if len(ix) else None
            cached = (states, grid, occ, tree)
            self._unmapped_cache = cached
        return cached[1:]

    def _clearance(self, points: np.ndarray) -> np.ndarray | None:
        """Metres from the cell of each of ``points`` to the nearest unmapped occupied cell (the
        Euclidean distance transform of the map at those cells), or None when there is none or a
        point lies off the grid."""
        um = self._unmapped()
        if um is None or um[2] is None:
            return None
        grid, _, tree = um
        c = grid.world_to_cell(points)
        if not grid.in_grid(c).all():
            return None
        d, _ = tree.query(c)
        return d * grid.resolution

    def _guard_blocks(self, v: float) -> bool:
        """True when driving on would bring the centre within the robot radius of a wall of the
        mission map or of an unmapped occupied cell of the SLAM map (both by the follower's pose:
        :meth:`_map` puts the grid in its frame), and closer to it than it is now."""
        step = v * self.online.dt + self.guard_lookahead
        # never past the stop point the controller is heading for (a sweep end facing a wall)
        remaining = getattr(self.controller, "leg_remaining", None)
        if remaining is not None:
            step = min(step, float(remaining) + 0.01)
        radius = self.mission.robot.radius

        def ahead(pose: Pose2D) -> np.ndarray:
            return np.array([[pose.x, pose.y],
                             [pose.x + step * math.cos(pose.theta), pose.y + step * math.sin(pose.theta)]])

        if self._scan_blocks(step, radius):
            self._guard_why = "an obstacle in the latest scan"
            return True
        walls = self._walls_near(self.follow_pose())
        if len(walls):
            from covplan.area_update import distance_to_edges

            here, there = distance_to_edges(walls, ahead(self.follow_pose()))
            if there < radius and there < here:
                self._guard_why = "mapped wall"
                return True
        dist = self._clearance(ahead(self.follow_pose()))
        if dist is None:
            return False
        here, there = dist
        self._guard_why = "unmapped obstacle in the SLAM map"
        return bool(there < radius and there < here)

    def _scan_blocks(self, step: float, radius: float) -> bool:
        """True when the latest scan's points (brought to the current pose by the odometry since)
        say that ``step`` m forward brings the footprint's centre within ``radius`` of one of
        them and nearer than it is now: what the robot sees, whatever the SLAM pose's error."""
        pts = getattr(self, "_scan_pts", None)
        if pts is None or not len(pts):
            return False
        d = self._since_scan
        c, s_ = math.cos(d.theta), math.sin(d.theta)
        q = (pts - np.array([d.x, d.y])) @ np.array([[c, -s_], [s_, c]])
        near = q[(np.abs(q[:, 1]) < radius + 0.05) & (q[:, 0] > -radius) & (q[:, 0] < step + radius + 0.05)]
        if not len(near):
            return False
        here = np.hypot(near[:, 0], near[:, 1])
        there = np.hypot(near[:, 0] - step, near[:, 1])
        return bool(((there < radius) & (there < here - self.scan_guard_approach)).any())

    def _walls_near(self, pose: Pose2D) -> np.ndarray:
        """The mapped walls within ``guard_reach`` m of ``pose`` (re-selected once the robot has
        moved half of that): an exact map has thousands of cell edges, the guard needs a few."""
        here = np.array([pose.x, pose.y])
        cached = getattr(self, "_near_walls", None)
        if cached is None or np.hypot(*(cached[0] - here)) > self.guard_reach / 2:
            from covplan.geometry import point_segment_distance

            w = self._all_walls
            d = point_segment_distance(here, w[:, :2], w[:, 2:]) if len(w) else np.zeros(0)
            cached = (here, w[d < self.guard_reach])
            self._near_walls = cached
        return cached[1]

    def _on_guard(self, now: float) -> None:
        """Forward motion refused; held too long without progress: detour or skip the leg."""
        progress = getattr(self.controller, "progress", None)
        if self._guarded_since == -math.inf or (progress is not None and progress > self._guard_progress + 0.05):
            self._guarded_since = now
            self._guard_progress = progress if progress is not None else -math.inf
            return
        if now - self._guarded_since < self.guard_patience:
            return
        self._guarded_since = -math.inf
        e = self.slam_pose()
        k = self._current_segment()
        kind = self._route[k].kind if 0 <= k < len(self._route) else None
        f = self.follow_pose()
        why = getattr(self, "_guard_why", "")
        rec: dict[str, Any] = {"t": now - self.t0, "est": [e.x, e.y, e.theta], "follow": [f.x, f.y, f.theta],
                               "segment": k, "kind": kind, "why": why}
        tp = self.robot.true_pose()
        if tp is not None:
            rec["true"] = [tp.x, tp.y, tp.theta]
        here = np.array([e.x, e.y])
        again = any(g["action"] == "detour" and np.hypot(*(np.array(g["est"][:2]) - here)) < 0.1
                    for g in self.guard_log[-3:])
        if kind == "transit" and not again and self._detour(k):
            rec["action"] = "detour"
        else:
            skipped = self._skip_leg(f"guard: {why or 'an obstacle'} within the robot radius ahead")
            rec["action"] = "skip leg" if skipped else "none"
        self.guard_log.append(rec)
        self.notes.append(f"t={rec['t']:.1f} s: the SLAM map blocks the {kind or 'route'} ahead: {rec['action']}")

    def _reach(self, grid, here: np.ndarray):
        """The free space the robot can reach from ``here`` as the SLAM map shows it (see
        :func:`_union_reach`): what re-plans and detours plan in."""
        import shapely

        args = (grid, self.safety_margin, here, self.mission.robot.radius)
        area = getattr(self, "_planning_area", None)
        if area is None:
            area = self.plan.area
            if not self._map_intrusions.is_empty:
                cut = self.plan.area.difference(self._map_intrusions)
                area = reachable_component_of(cut, np.array([self.start.x, self.start.y])) or self.plan.area
            self._planning_area = area
        try:
            return _union_reach(area, *args, mapped=self.map_free, specks=self._map_specks)
        except shapely.errors.GEOSException as exc:
            # a robustness failure of the overlay: once more on a 1 mm grid, else the map's area
            self.notes.append(f"t={self.robot.now() - self.t0:.1f} s: free space overlay failed ({exc}); retried")
            try:
                return shapely.set_precision(_union_reach(shapely.set_precision(self.plan.area, 1e-3), *args,
                                                          mapped=self.map_free, specks=None), 1e-3)
            except shapely.errors.GEOSException:
                return self.plan.area

    def _skip_leg(self, reason: str) -> bool:
        """Give up the controller's current leg (when it can) and log what, where and why in
        ``skip_log``: the leg left undriven goes back to the to-do list as uncovered area, which
        the next re-plan picks up if it is reachable."""
        skip = getattr(self.controller, "skip_leg", None)
        if skip is None:
            return False
        e, tp = self.follow_pose(), self.robot.true_pose()
        k = self._current_segment()
        leg = np.asarray(getattr(self.controller, "leg_points", np.zeros((0, 2))), float).reshape(-1, 2)
        rec: dict[str, Any] = {
            "t": self.robot.now() - self.t0, "reason": reason, "pose": [e.x, e.y, e.theta],
            "true": [tp.x, tp.y, tp.theta] if tp is not None else None,
            "segment": k, "kind": self._route[k].kind if 0 <= k < len(self._route) else None,
            "leg": leg.round(3).tolist(),
            "leg_m": float(np.linalg.norm(np.diff(leg, axis=0), axis=1).sum()) if len(leg) > 1 else 0.0,
        }
        self.skip_log.append(rec)
        self.skipped_legs += 1
        skip()
        return True

    def _detour(self, k: int) -> bool:
        """Re-link the current transit from the robot to its end around what the SLAM map shows."""
        grid, _ = self._map()
        e = self.follow_pose()
        here = np.array([e.x, e.y])
        reach = self._reach(grid, here)
        seg = self._route[k]
        link = self._transit_link(here, seg.points[-1], reach)
        if link is None:
            return False
        self._set_route([Segment("transit", link, seg.cell), *self._route[k + 1:]], origin=here)
        return True

    def sense(self) -> None:
        """Odometry into ``slam.predict``; the newest scan into ``slam.correct`` when due."""
        before = self.slam_pose()
        odometry = self.robot.read_odometry()
        self.slam.predict(odometry)
        scan = self.robot.read_scan()
        if scan is not None and scan.t - self._last_correct >= self.online.scan_period - 1e-9:
            self.slam.correct(scan)
            self._last_correct = scan.t
        self._senses += 1
        if scan is not None:
            self._scan_pts, self._since_scan = scan.points(), Pose2D(0.0, 0.0, 0.0)
        elif getattr(self, "_scan_pts", None) is not None and odometry is not None:
            self._since_scan = self._since_scan.compose(odometry.delta)
        self._absorb_slam_jump(before, odometry)
        self._update_wall_fix(scan)

    def _absorb_slam_jump(self, before: Pose2D, odometry) -> None:
        """Across the walls the wall reference is measuring, a jump of the SLAM pose (its motion
        beyond the odometry's) is taken out of the shift, so the pose the follower steers by stays
        where the walls put it: a particle filter re-weighting by 7 cm across a corridor would
        otherwise swing the robot toward the wall until the next scans correct the shift back."""
        if self._wall_normals is None or odometry is None:
            return
        predicted, now = before.compose(odometry.delta), self.slam_pose()
        jump = np.array([now.x - predicted.x, now.y - predicted.y])
        taken = self._wall_normals @ jump
        self._wall_fix -= taken
        if self._wall_fix_anchor is not None:
            self._wall_fix_anchor[1][:] -= taken

    def _update_wall_fix(self, scan) -> None:
        """The wall reference (see ``wall_reference``): update from ``scan``, or fade it out."""
        if not self.online.wall_reference or not len(self._walls):
            return
        if scan is not None:
            from covplan.area_update import wall_fixes

            # measured from the corrected pose: the scan is gated around where the walls should be
            # by the current correction, so an error growing past the gate is still tracked
            f = self.follow_pose()
            fixes = wall_fixes(scan.points(), (f.x, f.y, f.theta), self._walls, reach=self.wall_reach)
            step = np.zeros(2)
            for fx in fixes:  # one scalar update across each wall seen
                step += self.wall_gain * (fx.offset - float(step @ fx.normal)) * fx.normal
            self._wall_fix += step
            # the directions measured: a projector onto the normals of the walls seen
            self._wall_normals = _span_projector([fx.normal for fx in fixes]) if fixes else None
            if fixes:
                e = self.slam_pose()
                self._wall_fix_anchor = (np.array([e.x, e.y]), self._wall_fix.copy())
                self._wall_fix_count += 1
                n = float(np.linalg.norm(self._wall_fix))
                self._wall_fix_max = max(self._wall_fix_max, n)
                self._wall_fix_sum += n
                return
        if self._wall_fix_anchor is not None:
            e = self.slam_pose()
            where, fix = self._wall_fix_anchor
            away = float(np.hypot(e.x - where[0], e.y - where[1]))
            self._wall_fix = fix * math.exp(-away / self.wall_fade_distance)

    def check_health(self) -> None:
        """Raise RobotFault on reported faults; start a back-off on a new bump."""
        h = self.robot.health()
        if h.faults:
            raise RobotFault("; ".join(h.faults))
        bumped = h.bumper_left or h.bumper_right
        if bumped and not self._bumped:
            self.on_bump(h.bumper_left, h.bumper_right)
        self._bumped = bumped

    def on_bump(self, left: bool = True, right: bool = True) -> None:
        """Count the bump; schedule a back-off and a turn away from the bumped side."""
        self.bumps += 1
        e, f, tp = self.slam_pose(), self.follow_pose(), self.robot.true_pose()
        k = self._current_segment()
        self.bump_log.append({
            "t": self.robot.now() - self.t0, "est": [e.x, e.y, e.theta],
            "follow": [f.x, f.y],
            "true": [tp.x, tp.y, tp.theta] if tp is not None else None,
            "segment": k, "kind": self._route[k].kind if 0 <= k < len(self._route) else None,
            "left": bool(left), "right": bool(right)})
        progress = getattr(self.controller, "progress", None)
        if progress is not None and progress <= self._progress_at_bump + 0.1:
            self._bumps_here += 1
        else:
            self._bumps_here = 1
            self._progress_at_bump = progress if progress is not None else -math.inf
        self._recover_until = self.robot.now() + self.recovery_time
        if self._bumps_here >= self.skip_after_bumps and self._skip_leg(
                f"bumps: {self._bumps_here} without progress"):
            self.notes.append(f"t={self.robot.now():.1f} s: skipped an unreachable leg after {self._bumps_here} bumps")
            self._bumps_here = 0
            self._progress_at_bump = getattr(self.controller, "progress", -math.inf)
        self._recover_turn_dir = 0.0 if left == right else (-1.0 if left else 1.0)
        turn = self.recovery_turn / self.recovery_omega if self._recover_turn_dir else 0.0
        self._recover_turn_until = self._recover_until + turn

    def stop_reason(self) -> str | None:
        if self.controller.done:
            return None  # the next step decides (route_done): re-plan what is left, or end
        if getattr(self.robot, "recording_ended", False):  # a replayed recording is over
            return "end of recording"
        if self.online.coverage_target < 1.0 and self.coverage.ratio >= self.online.coverage_target:
            self.outcome = {"run_outcome": "target met", "target_met": True}
            return f"coverage target ({self.online.coverage_target:g})"
        elapsed = self.robot.now() - self.t0
        if elapsed >= self.online.max_duration:
            return self._short(f"time budget ({self.online.max_duration:g} s)", "given up")
        if self.online.max_distance is not None and self.driven_length() >= self.online.max_distance:
            return self._short(f"distance budget ({self.online.max_distance:g} m)", "given up")
        if self._bumps_here >= self.max_bumps_without_progress:
            return self._short(f"stuck ({self._bumps_here} bumps without progress)", "blocked")
        return None

    def route_done(self) -> str | None:
        """The route is driven: re-plan over what is left to cover from here (the legs skipped on
        the way are part of it), or end the run with an honest reason. None: a new route."""
        if self.online.coverage_target < 1.0 and self.coverage.ratio >= self.online.coverage_target:
            self.outcome = {"run_outcome": "target met", "target_met": True}
            return f"coverage target ({self.online.coverage_target:g})"
        left = self.left_to_cover()
        if not left["left_m2"]:
            self.outcome = {"run_outcome": "target met", "target_met": True, **left}
            return "finished"
        if not self.online.replan:
            return self._short("finished short", "given up", "re-planning is off")
        if not self.replan_budget_left():
            return self._short("finished short", "given up",
                               f"{self._stalled_replans} re-plans in a row without coverage gain"
                               if self._stalled_replans >= self.replans_without_gain
                               else f"{self._fruitless_replans} re-plans without coverage gain (max_replans)")
        self.replan(f"route driven with {left['left_m2']:.2f} m^2 in {left['pieces_left']} piece(s) left",
                    force=True)
        outcome = self.last_replan_outcome
        if outcome == "planned" and not self.controller.done:
            return None
        if outcome == "nothing left":
            self.outcome = {"run_outcome": "target met", "target_met": True, **left,
                            "note": "what is left is no cell worth a sweep"}
            return "finished"
        why = "; ".join(self.replans[-1].get("failures", [])[:1]) if self.replans else ""
        return self._short("finished short", "blocked", f"no route to what is left ({why or outcome})")

    def left_to_cover(self) -> dict[str, Any]:
        """What the estimated coverage leaves: pieces of the free space the robot can reach at
        least a swath squared (after an opening by a quarter swath, so slivers along covered
        edges do not count), and what lies beyond that space (``unreachable_m2``)."""
        width = self.mission.robot.coverage_width
        covered = self.coverage.covered_polygon()
        e = self.follow_pose()
        try:
            grid, _ = self._map()
            reach = self._reach(grid, np.array([e.x, e.y]))
        except Exception:  # noqa: BLE001 - a failed geometry must not lose the run's end
            reach = self.plan.area

        def pieces(region) -> list:
            if not covered.is_empty:
                region = region.difference(covered)
            region = region.buffer(-width / 4).buffer(width / 4)
            return [g for g in getattr(region, "geoms", [region]) if isinstance(g, Polygon) and g.area >= width * width]

        try:
            inside = pieces(reach)
            beyond = pieces(self.plan.area.difference(reach.buffer(1e-6)))
        except Exception:  # noqa: BLE001 - GEOS robustness: measured on a 1 mm grid instead
            import shapely

            covered = shapely.set_precision(covered, 1e-3)
            reach = shapely.set_precision(reach, 1e-3)
            inside = pieces(reach)
            beyond = pieces(shapely.set_precision(self.plan.area, 1e-3).difference(reach))
        return {"left_m2": float(sum(g.area for g in inside)), "pieces_left": len(inside),
                "unreachable_m2": float(sum(g.area for g in beyond)),
                "skipped_legs": self.skipped_legs}

    def _short(self, head: str, why: str, detail: str = "") -> str:
        """A stop reason for a run that ended short of its target, naming what is left and why
        (``why``: "unreachable", "blocked" or "given up")."""
        try:
            left = self.left_to_cover()
        except Exception:  # noqa: BLE001
            left = {"left_m2": math.nan, "pieces_left": 0, "unreachable_m2": math.nan}
        if left.get("left_m2") == 0.0 and not left.get("pieces_left"):
            # stopped (a budget) just as the last of it was swept: nothing reachable is left
            self.outcome = {"run_outcome": "target met", "target_met": True, **left}
            return f"{head}: nothing reachable left to cover"
        parts = [f"{left['left_m2']:.2f} m^2 in {left['pieces_left']} piece(s) left, {why}"]
        if detail:
            parts[0] += f" ({detail})"
        if left.get("unreachable_m2", 0) and left["unreachable_m2"] >= 0.01:
            parts.append(f"{left['unreachable_m2']:.2f} m^2 unreachable (beyond passages the robot cannot pass or blocked)")
        self.outcome = {"run_outcome": "short", "target_met": False, "short_why": why, **left}
        return f"{head}: " + "; ".join(parts)

    # ----- recording ---------------------------------------------------------------------

    def _record(self, v: float, w: float) -> None:
        t = self.robot.now() - self.t0
        tp = self.robot.true_pose()
        e = self.slam_pose()
        nan = math.nan
        row = (
            t,
            tp.x if tp else nan, tp.y if tp else nan, tp.theta if tp else nan,
            e.x, e.y, e.theta, v, w,
        )
        row = tuple(float(x) for x in row)
        self.rows.append(row)
        if self._writer is not None:
            self._writer.write(row)

    def trajectory(self) -> np.ndarray:
        return np.asarray(self.rows, dtype=float).reshape(-1, len(TRAJECTORY_COLUMNS))

    def driven_length(self) -> float:
        """Metres driven: from ground truth where there is some, else from the estimate."""
        if len(self.rows) < 2:
            return 0.0
        tr = self.trajectory()
        xy = tr[:, 1:3] if np.isfinite(tr[:, 1]).all() else tr[:, 4:6]
        return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())

    # ----- results -----------------------------------------------------------------------

    def metrics(self, reason: str) -> dict[str, Any]:
        tr = self.trajectory()
        m: dict[str, Any] = {
            "driven_length_m": self.driven_length(),
            "duration_s": float(tr[-1, 0]) if len(tr) else 0.0,
            "wall_time_s": time.perf_counter() - self.wall0 if hasattr(self, "wall0") else 0.0,
            "cross_track_rms_m": float(np.sqrt(np.mean(np.square(self.cte)))) if self.cte else None,
            "cross_track_max_m": float(np.max(self.cte)) if self.cte else None,
            "collisions": int(getattr(self.robot, "collisions", self.bumps)),
            "skipped_legs": self.skipped_legs,
            "ate_rmse_m": None,
            "run_completed": reason == "finished",
            "stop_reason": reason,
        }
        outcome = dict(getattr(self, "outcome", {}) or {})
        if reason.startswith("robot fault"):
            outcome = {"run_outcome": "robot fault", "target_met": False}
        elif reason == "interrupted":
            outcome = {"run_outcome": "interrupted", "target_met": False}
        elif not outcome:
            outcome = {"run_outcome": "short", "target_met": False}
        m.update(outcome)
        length = getattr(self.controller, "length", None)
        progress = getattr(self.controller, "progress", None)
        if length and progress is not None:
            m["path_progress_ratio"] = float(progress) / float(length)
        if len(tr) and np.isfinite(tr[:, 1]).all():
            err = np.hypot(tr[:, 1] - tr[:, 4], tr[:, 2] - tr[:, 5])
            m["ate_rmse_m"] = float(np.sqrt(np.mean(err**2)))
        m.update(self.online_metrics(tr))
        return m

    def finish(self, reason: str) -> RunResult:
        """Close the trajectory, merge the metrics into metrics.json, draw the figure."""
        if self._writer is not None:
            self._writer.close()
        metrics = self.metrics(reason)
        if self.out_dir is not None:
            merged: dict[str, Any] = {}
            mpath = self.out_dir / "metrics.json"
            if mpath.exists():
                try:
                    merged = json.loads(mpath.read_text(encoding="utf-8"))
                except (OSError, json.JSONDecodeError):
                    merged = {}
            merged.update(metrics)
            write_metrics(self.out_dir, merged)
            from covplan.tum import write_run_tum

            write_run_tum(self.out_dir, self.trajectory())  # TUM files for evo & co.
            self.write_online_outputs()
            if self.figures and len(self.rows) > 1:
                try:
                    self.draw(self.out_dir / "figures" / "driven.png")
                except Exception as exc:  # noqa: BLE001 - a figure must not lose a run
                    self.notes.append(f"figure not drawn: {exc}")
        grid = None
        if self.slam is not None:
            try:
                grid = self.slam.occupancy_grid()
            except Exception as exc:  # noqa: BLE001
                self.notes.append(f"no SLAM map: {exc}")
        return RunResult(metrics, self.out_dir, self.trajectory(), grid, reason, self.notes)

    def draw(self, path: Path) -> None:
        """Planned vs driven (true and estimated) path over the area (and the true world)."""

        from covplan.figures import draw_polygon, new_axes, save_figure

        fig, ax = new_axes(f"{self.mission.name}: planned vs driven")
        draw_polygon(ax, self.plan.area, label="area")
        world = getattr(self, "world", None)
        if world is not None and not world.equals(self.plan.area):
            for k, g in enumerate(getattr(world, "geoms", [world])):
                draw_polygon(ax, g, face="none", edge="#b22222", lw=0.6, label="true world" if k == 0 else None)
        p = self.plan.path
        ax.plot(p[:, 0], p[:, 1], color="#888888", lw=0.8, label="planned")
        tr = self.trajectory()
        if np.isfinite(tr[:, 1]).all():
            ax.plot(tr[:, 1], tr[:, 2], color="#1f77b4", lw=1.2, label="driven (true)")
        ax.plot(tr[:, 4], tr[:, 5], color="#ff7f0e", lw=1.0, ls="--", label="estimated")
        ax.plot([self.start.x], [self.start.y], "go", ms=5, label="start")
        ax.legend(loc="upper right", fontsize=8)
        save_figure(fig, path)

    # ----- the paper's online blocks -------------------------------------------------------

    def _begin_online(self) -> None:
        from covplan.area_update import default_epsilon
        from covplan.coverage import CoverageGrid

        width = self.mission.robot.coverage_width
        self.coverage = CoverageGrid.for_area(self.plan.area, width, self.online.coverage_resolution)
        self.replans: list[dict[str, Any]] = []
        self.corrections: list[dict[str, Any]] = []
        self.area_updates: list[dict[str, Any]] = []
        sweeps = [float(np.linalg.norm(ln[1] - ln[0])) for p in self.plan.patterns for ln in p.lines]
        self.epsilon = self.online.epsilon_th or default_epsilon(sweeps, width)
        self._last_area_update = self.robot.now()
        self._last_block_check = -math.inf
        self._last_replan = -math.inf
        self._last_replan_failed = False  # then even an urgent re-plan waits replan_min_interval
        self._prev_est = np.array([self.start.x, self.start.y])
        from covplan.area_update import map_edges

        # the map as it is: a map_server area's exact cell edges (the plan's polygon is simplified
        # and drops small obstacles, so a wall can stand a tenth of a metre inside it)
        self.map_free = mission_map(self.mission, self.plan)
        self._walls = map_edges(self.map_free, min_length=0.6)
        if not len(self._walls):
            self._walls = map_edges(self.plan.area, min_length=0.6)
        self._all_walls = map_edges(self.map_free)
        self._map_specks = map_specks(self.plan.area, self.map_free)
        self._map_intrusions = map_intrusions(self.plan.area, self.map_free)
        from covplan.drivable import SpaceLinker, footprint_space
        from covplan.planner import instantiate

        radius = self.mission.robot.radius
        self._drive_space = footprint_space(self.map_free, radius + self.drive_clearance,
                                            near=np.array([self.start.x, self.start.y]))
        self._drive_linker = SpaceLinker(lambda: instantiate(self.mission, "transit", self._registry()),
                                         self.map_free, radius, self.safety_margin, self.mission.seed)
        self.route_cuts: list[dict[str, Any]] = []
        self._slam_revision = self.slam.trajectory_revision
        self._rows_seen = np.zeros((0, 4))
        self.trajectory_corrections: list[dict[str, Any]] = []
        self._wall_fix = np.zeros(2)
        self._wall_fix_anchor: tuple[np.ndarray, np.ndarray] | None = None
        self._wall_normals: np.ndarray | None = None
        self._wall_fix_count, self._wall_fix_max, self._wall_fix_sum = 0, 0.0, 0.0
        self._set_route(list(self.plan.segments), reset=False)
        if self.online.return_to_start:
            self._append_return()
            self.controller.reset(self._route_path)
        self._stalled_replans = 0
        self._fruitless_replans = 0
        self._ratio_at_replan = 0.0
        self._reach_planned = None  # the reachable space the route was planned in (first: no SLAM map)
        self.last_replan_outcome = ""
        self.outcome: dict[str, Any] = {}

    def _off_walls(self, segments: list[Segment]) -> list[Segment]:
        """The segments with every point that lies within ``robot.radius + follow_margin`` of a
        mapped wall (the exact map's) moved off it to that distance, by at most ``follow_shift``:
        a route drawn on a simplified outline, or with a swath narrower than the robot, runs at
        the radius or inside it, where the follower's few centimetres of error are contacts."""
        walls = getattr(self, "_all_walls", None)
        if walls is None or not len(walls):
            return segments
        tree = getattr(self, "_wall_tree", None)
        if tree is None:
            import shapely

            tree = self._wall_tree = shapely.STRtree(shapely.linestrings(walls.reshape(-1, 2, 2)))
        from covplan.area_update import keep_off_walls

        lengths = [len(sg.points) for sg in segments]
        if not sum(lengths):
            return segments
        pts = np.vstack([sg.points for sg in segments if len(sg.points)])
        moved = keep_off_walls(pts, walls, self.mission.robot.radius + self.follow_margin, self.follow_shift, tree)
        out, k = [], 0
        for sg, n in zip(segments, lengths, strict=True):
            out.append(sg if not n or np.array_equal(moved[k:k + n], sg.points)
                       else Segment(sg.kind, moved[k:k + n], sg.cell))
            k += n
        return out

    def _set_route(self, segments: list[Segment], reset: bool = True, origin: np.ndarray | None = None) -> None:
        """Make ``segments`` the route; the controller follows it from ``origin`` (default its start)."""
        segments = self._drivable(self._off_walls(segments), origin)
        pts: list[np.ndarray] = [] if origin is None else [np.asarray(origin, float).reshape(1, 2)]
        ends: list[float] = []
        total = 0.0
        last = None if origin is None else np.asarray(origin, float)
        for seg in segments:
            p = seg.points
            if last is not None and len(p) and np.allclose(p[0], last):
                p = p[1:]
            if len(p):
                chain = np.vstack([last.reshape(1, 2), p]) if last is not None else p
                total += float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())
                pts.append(p)
                last = p[-1]
            ends.append(total)
        self._route = segments
        self._route_ends = np.asarray(ends)
        self._route_path = np.vstack(pts) if pts else np.zeros((0, 2))
        self._route_index = -1
        if reset:
            self.controller.reset(self._route_path)

    def _drivable(self, segments: list[Segment], origin: np.ndarray | None) -> list[Segment]:
        """``segments`` where the footprint fits in the exact map (see :mod:`covplan.drivable`):
        what lies outside is dropped (it stays uncovered, on the to-do list) and the gaps are
        linked inside; each cut is logged in ``route_cuts``."""
        from covplan.drivable import drivable_route

        space = getattr(self, "_drive_space", None)
        if space is None or space.is_empty:
            return segments
        r = drivable_route(segments, space, self._drive_linker, origin=origin)
        if r.total_cut_m > 0 or r.unlinked:
            now = self.robot.now() - self.t0 if hasattr(self, "t0") else 0.0
            self.route_cuts.append({"t": now, "cut_m": {k: round(v, 3) for k, v in r.cut_m.items()},
                                    "links": r.links, "link_m": round(r.link_m, 3), "unlinked": r.unlinked})
        return r.segments

    def _append_return(self) -> None:
        """A transit from the route's end back to the start, for the loop-closure figures."""
        if not len(self._route_path):
            return
        end = self._route_path[-1]
        home = np.array([self.start.x, self.start.y])
        if np.linalg.norm(end - home) < 1e-6:
            return
        link = self._transit_link(end, home, self.plan.area)
        if link is None:
            self.notes.append("no way back to the start was found: the route ends where it ends")
            return
        self._set_route([*self._route, Segment("transit", link)], reset=False)

    def _transit_link(self, a: np.ndarray, b: np.ndarray, free) -> np.ndarray | None:
        """A link from ``a`` to ``b`` in ``free`` with the mission's transit plugin, or None.

        The link runs in ``free`` shrunk by the robot radius plus ``safety_margin`` (less margin
        if that space falls apart); an end outside that space (a sweep end half a swath from a
        wall) joins it by a short straight stub to its nearest point. Linking in ``free`` itself
        would let the route graze hole corners with the robot's centre.
        """
        from covplan.planner import instantiate, transit_space

        a, b = np.asarray(a, float), np.asarray(b, float)
        radius = self.mission.robot.radius
        try:
            transit = instantiate(self.mission, "transit", self._registry())
        except CovplanError:
            return None
        for clearance in (radius + self.safety_margin, radius + self.safety_margin / 2, radius + 0.01):
            space, notes = transit_space(free, [], clearance)
            if notes or not isinstance(space, Polygon) or space.is_empty:
                continue
            a2, b2 = nearest_inside(space, a, inset=1e-3), nearest_inside(space, b, inset=1e-3)
            if np.linalg.norm(a2 - a) > clearance or np.linalg.norm(b2 - b) > clearance:
                continue  # an end in a pocket of its own: not joined by a short stub
            try:
                transit.prepare(space, self.mission.seed)
                mid = transit.link(a2, b2)
            except CovplanError:
                continue
            return _dedupe(np.vstack([a.reshape(1, 2), mid, b.reshape(1, 2)]))
        try:
            transit.prepare(free, self.mission.seed)
            return transit.link(a, b)
        except CovplanError:
            return None

    def _map(self):
        """(grid, states) of the SLAM map, refreshed at most once per simulated second.

        The grid is shifted by the wall reference (``follow_pose`` less the SLAM pose), so that it
        lies in the frame the route and the mission map are in: a SLAM map a little rotated about
        the start is off by that much across a corridor 20 m away, which would read as unmapped
        obstacles along the walls.
        """
        now = self.robot.now()
        cached = getattr(self, "_map_cache", None)
        if cached is None or now - cached[0] >= 1.0:
            try:
                grid = self.slam.occupancy_grid()
                fix = getattr(self, "_wall_fix", None)
                if fix is not None and fix.any():
                    # into the mission frame near the robot, as the follower sees it
                    grid = dataclasses.replace(grid, origin=(grid.origin[0] + float(fix[0]),
                                                             grid.origin[1] + float(fix[1])))
                cached = (now, grid, grid.states())
            except Exception:  # noqa: BLE001 - a back-end without a map
                cached = (now, None, None)
            self._map_cache = cached
        return cached[1], cached[2]

    def _registry(self) -> Registry:
        if self.registry is None:
            from covplan.plugins import default_registry

            self.registry = default_registry()
        return self.registry

    def update_coverage(self) -> None:
        """Sweep the swath from the previous estimated position to the current one (A_cov(t))."""
        if self.slam.trajectory_revision != self._slam_revision:
            self._follow_corrected_trajectory()
        e = self.follow_pose()
        cur = np.array([e.x, e.y])
        self.coverage.sweep(self._prev_est, cur, t=self.robot.now() - self.t0)
        self._prev_est = cur
        self._maybe_correct_sweep()

    def _follow_corrected_trajectory(self) -> None:
        """The SLAM moved past poses (a loop closure): the coverage swept so far is swept again
        along the corrected trajectory, and the wall reference starts afresh (its shift measured
        the old estimate's error). The route stays: it is anchored to the mission map."""
        self._slam_revision = self.slam.trajectory_revision
        tr = np.asarray(self.slam.trajectory(), float).reshape(-1, 4)
        seen, self._rows_seen = self._rows_seen, tr
        n = min(len(seen), len(tr))
        moved = float(np.hypot(*(tr[:n, 1:3] - seen[:n, 1:3]).T).max()) if n else math.inf
        if moved < self.coverage.resolution / 2:
            return  # an optimisation that moved no past pose by half a coverage cell
        old = self.coverage
        self.coverage = type(old).for_area(self.plan.area, old.width, old.resolution)
        self.coverage.history = list(old.history)
        for a, b in zip(tr[:-1], tr[1:], strict=False):
            self.coverage.sweep(a[1:3], b[1:3])
        self._wall_fix = np.zeros(2)
        self._wall_fix_anchor = None
        if len(tr):
            self._prev_est = tr[-1, 1:3].copy()
        self.trajectory_corrections.append({
            "t": self.robot.now() - self.t0, "revision": self._slam_revision, "poses": len(tr),
            "moved_max_m": moved if math.isfinite(moved) else None,
            "covered_before_m2": old.a_cov, "covered_after_m2": self.coverage.a_cov})

    def _current_segment(self) -> int:
        progress = getattr(self.controller, "progress", None)
        if progress is None or not len(self._route_ends):
            return -1
        return int(np.searchsorted(self._route_ends, progress + 1e-6, side="right"))

    def _maybe_correct_sweep(self) -> None:
        """delta-A maximisation: entering a sweep, shift it sideways if that covers more."""
        if not self.online.coverage_correction:
            return
        k = self._current_segment()
        if k == self._route_index or k < 0 or k >= len(self._route):
            return
        self._route_index = k
        seg = self._route[k]
        if seg.kind != "sweep" or len(seg.points) != 2:
            return
        p, q = seg.points
        free = self._free_for_corrections()
        offsets = np.asarray(self.online.correction_offsets, dtype=float)
        following = next((sg for sg in self._route[k + 1:] if sg.kind == "sweep" and len(sg.points) == 2
                          and sg.cell == seg.cell), None)
        then = (following.points[0], following.points[1]) if following is not None else None
        base_gain = self.coverage.gain(p, q) if then is None else self.coverage.gain_with(p, q, then)
        off, gain = self.coverage.best_offset(
            p, q, offsets, blocked=lambda a, b: not free.covers(shapely_line(a, b)), then=then
        )
        t = self.robot.now() - self.t0
        record = {"t": t, "segment": k, "offset_m": off, "gain_m2": gain, "gain_unshifted_m2": base_gain}
        if off != 0.0 and gain > base_gain * 1.02 + 1e-3:
            d = q - p
            normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
            shifted = [*self._route]
            shifted[k] = Segment("sweep", np.array([p + off * normal, q + off * normal]), seg.cell)
            if k + 1 < len(shifted) and len(shifted[k + 1].points):
                nxt = shifted[k + 1].points.copy()
                nxt[0] = q + off * normal
                shifted[k + 1] = Segment(shifted[k + 1].kind, nxt, shifted[k + 1].cell)
            e = self.follow_pose()
            rest = shifted[k:]
            self._set_route(rest, origin=np.array([e.x, e.y]))
            self._route_index = 0
            record["applied"] = True
        else:
            record["applied"] = False
        self.corrections.append(record)

    def _free_for_corrections(self):
        cached = getattr(self, "_free_cache", None)
        if cached is None:
            # the guard's radius plus its lookahead and a hair: a shifted sweep the guard would stop
            cached = self.plan.area.buffer(-(self.mission.robot.radius + self.correction_clearance))
            import shapely

            shapely.prepare(cached)
            self._free_cache = cached
        return cached

    def supervise(self) -> None:
        """The dynamic area update and the blocked-path check; either may re-plan."""
        now = self.robot.now()
        if now - self._last_area_update >= self.online.area_update_interval:
            self._last_area_update = now
            self.dynamic_area_update()
        if now - self._last_block_check >= 0.5:
            self._last_block_check = now
            if self.path_blocked():
                self.replan("blocked path: the SLAM map shows an obstacle on the route ahead", urgent=True)
        cte = abs(float(getattr(self.controller, "cross_track_error", 0.0)))
        if cte > self.online.deviation_tolerance:
            self.replan(f"deviation: {cte:.2f} m from the path")

    def dynamic_area_update(self) -> None:
        from covplan.area_update import area_error

        grid, _ = self._map()
        if grid is None:
            return
        e = self.follow_pose()
        upd = area_error(grid, self.plan.area, np.array([e.x, e.y]))
        base = getattr(self, "_e_area_base", 0.0)
        rec = {"t": self.robot.now() - self.t0, **upd.as_dict(), "epsilon_m2": self.epsilon, "e_area_base_m2": base}
        self.area_updates.append(rec)
        self._e_area_last = upd.e_area
        # E_area measured against the map the current route was planned on: a discrepancy
        # already planned around (at the last re-plan) does not trigger again
        if upd.e_area - base <= self.epsilon:
            return
        # a real map's walls are noisy: E_area grows with every wiggle the SLAM boundary has and
        # the map's outline has not. Re-plan only when the space the robot can reach shrank
        # (an obstacle, a closed door) by more than epsilon since the route was planned
        reach = self._reach(grid, np.array([e.x, e.y]))
        if self._reach_planned is None:
            self._reach_planned = self._reach(None, np.array([self.start.x, self.start.y]))
        lost = float(self._reach_planned.difference(reach).area)
        rec["reach_lost_m2"] = lost
        if lost <= self.epsilon:
            rec["action"] = "no re-plan: the reachable free space is unchanged"
            return
        if self.replan(
            f"area error {upd.e_area:.2f} m^2 (+{upd.e_area - base:.2f} since the last plan) > epsilon {self.epsilon:.2f} m^2, "
            f"{lost:.2f} m^2 of free space lost",
            extra={**upd.as_dict(), "reach_lost_m2": lost},
        ):
            self._e_area_base = upd.e_area

    def path_blocked(self) -> bool:
        """True when the next stretch of the route crosses an occupied cell of the SLAM map."""
        progress = getattr(self.controller, "progress", None)
        if progress is None or not len(self._route_path):
            return False
        um = self._unmapped()
        if um is None:
            return False
        grid, occ, _ = um
        path = self._route_path
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        s = np.concatenate(([0.0], np.cumsum(seg)))
        lo, hi = progress + self.mission.robot.radius, progress + self.online.block_check_distance
        if hi <= lo or lo >= s[-1]:
            return False
        samples = np.arange(lo, min(hi, s[-1]), grid.resolution)
        pts = np.column_stack([np.interp(samples, s, path[:, 0]), np.interp(samples, s, path[:, 1])])
        # the footprint, in cells: the most occupied samples under any one offset of it
        r = int(math.ceil(self.mission.robot.radius / grid.resolution))
        dx, dy = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
        disc = (dx * dx + dy * dy) <= r * r
        offsets = np.column_stack([dx[disc], dy[disc]])
        c = grid.world_to_cell(pts)[:, None, :] + offsets[None, :, :]
        ok = grid.in_grid(c)
        hit = np.zeros(ok.shape, dtype=bool)
        hit[ok] = occ[c[..., 1][ok], c[..., 0][ok]]
        return int(hit.sum(axis=0).max()) >= 2

    def replan_budget_left(self) -> bool:
        """Re-plans are bounded by progress, not by their number: ``online.max_replans`` counts
        only the re-plans after which the coverage did not grow by ``replan_min_gain`` (of the
        area) before the next one, and ``replans_without_gain`` such re-plans in a row give up."""
        return (self.online.replan and self._fruitless_replans < self.online.max_replans
                and self._stalled_replans < self.replans_without_gain)

    def _count_replan_gain(self) -> None:
        """Before a re-plan: did the coverage grow since the previous one?"""
        ratio = self.coverage.ratio
        if self.replans and ratio - self._ratio_at_replan < self.replan_min_gain:
            self._fruitless_replans += 1
            self._stalled_replans += 1
        else:
            self._stalled_replans = 0
        self._ratio_at_replan = ratio

    def replan(self, cause: str, extra: dict[str, Any] | None = None, urgent: bool = False,
               force: bool = False) -> bool:
        """Re-plan what is left to cover and can be reached, from the current pose.

        ``urgent`` (a blocked path) waits one second after the previous re-plan, not
        ``replan_min_interval``; ``force`` (the route is driven) does not wait. Sets
        ``last_replan_outcome``: "planned", "nothing left", "failed" or "refused".
        """
        now = self.robot.now()
        self.last_replan_outcome = "refused"
        if not self.replan_budget_left():
            return False
        wait = 0.0 if force else (1.0 if urgent and not self._last_replan_failed else self.online.replan_min_interval)
        if now - self._last_replan < wait:
            return False
        self._last_replan = now
        self._count_replan_gain()
        from covplan.planner import instantiate, plan_area

        e = self.follow_pose()  # the mission frame the route is in
        here = np.array([e.x, e.y])
        t_wall = time.perf_counter()
        self._map_cache = None
        grid, _ = self._map()
        self._e_area_base = getattr(self, "_e_area_last", 0.0)
        width = self.mission.robot.coverage_width
        # unmapped obstacles grow by a margin: seen from one side only, they are thicker than they look
        covered = self.coverage.covered_polygon()
        reach = self._reach(grid, here)
        left = reach.difference(covered) if not covered.is_empty else reach
        reg = self._registry()
        segments: list[Segment] = []
        planned, failed = 0, []

        def worth_sweeping(cell: Polygon) -> bool:
            """A cell still worth a pattern: a fair part of it is not yet covered."""
            return cell.intersection(left).area > max(0.05 * cell.area, width * width)

        try:
            sub = plan_area(
                # Douglas-Peucker within the margin kept from obstacles: the buffered, band-grown
                # outline of a closed door leaves notches that split the room into slivers
                reach.simplify(self.safety_margin), nearest_inside(reach, here, inset=1e-3),
                decomposer=instantiate(self.mission, "decomposition", reg),
                pattern=instantiate(self.mission, "pattern", reg),
                stitcher=instantiate(self.mission, "stitching", reg),
                transit=instantiate(self.mission, "transit", reg),  # type: ignore[arg-type]
                spacing=self.mission.robot.spacing, width=width, seed=self.mission.seed,
                clearance=self.mission.robot.radius, check=False, keep_cell=worth_sweeping,
            )
            link = self._transit_link(here, sub.path[0], reach)
            if link is None:
                raise CovplanError("the re-planned route cannot be reached from the current pose")
            segments.append(Segment("transit", link))
            segments.extend(sub.segments)
            planned = len(sub.cells)
        except NothingToCover:
            self.last_replan_outcome = "nothing left"  # an empty route finishes the run
        except CovplanError as exc:
            failed.append(str(exc))
        pieces = [g for g in getattr(left, "geoms", [left]) if g.area >= width * width]
        record: dict[str, Any] = {
            "t": now - self.t0,
            "cause": cause,
            "pose": [e.x, e.y, e.theta],
            "covered_ratio": self.coverage.ratio,
            "pieces_left": len(pieces),
            "cells_planned": planned,
            "remaining_m2": float(sum(p.area for p in pieces)),
            "new_route_m": float(sum(sg.length for sg in segments)),
            "planning_wall_s": time.perf_counter() - t_wall,
            **(extra or {}),
        }
        if failed:
            record["failures"] = failed[:5]
        self._reach_planned = reach
        if failed:
            self.last_replan_outcome = "failed"
        elif segments:
            self.last_replan_outcome = "planned"
        if failed and len(self._route_path) and not self.controller.done:
            # no new route: keep driving the current one rather than stop with area left to cover
            record["action"] = "kept the current route"
            self._last_replan_failed = True
            self.replans.append(record)
            self.notes.append(f"t={record['t']:.1f} s: re-plan ({cause}) failed ({failed[0]}): kept the current route")
            return False
        self._last_replan_failed = bool(failed)
        record["action"] = {"planned": "new route", "nothing left": "nothing left to cover",
                            "failed": "no route"}.get(self.last_replan_outcome, "")
        self.replans.append(record)
        self.notes.append(f"t={record['t']:.1f} s: re-plan ({cause}): {planned} cell(s), {record['new_route_m']:.1f} m")
        if self.online.return_to_start:
            self._set_route(segments, reset=False, origin=here)
            self._append_return()
            self.controller.reset(self._route_path)
        else:
            self._set_route(segments, origin=here)
        if not segments:
            self.controller.reset(np.array([here, here]))
        return True

    def online_metrics(self, tr: np.ndarray) -> dict[str, Any]:
        """Coverage (estimated and, where ground truth exists, actual), re-plans, loop closure."""
        m: dict[str, Any] = {
            "coverage_ratio_estimated": self.coverage.ratio,
            "covered_area_estimated_m2": self.coverage.a_cov,
            "replans": len(self.replans),
            "sweep_corrections": sum(1 for c in self.corrections if c.get("applied")),
            "guard_stops": len(self.guard_log),
            "route_cut_m": round(sum(sum(c["cut_m"].values()) for c in self.route_cuts), 3),
            "wall_reference_scans": self._wall_fix_count,
            "wall_reference_mean_m": self._wall_fix_sum / self._wall_fix_count if self._wall_fix_count else 0.0,
            "wall_reference_max_m": self._wall_fix_max,
            "coverage_ratio_actual": None,
            "overlap_ratio_actual": None,
            "loop_closure_error_m": None,
            "loop_closure_error_deg": None,
        }
        if not len(tr) or not np.isfinite(tr[:, 1]).all():
            return m
        from covplan.area_update import reachable_component
        from covplan.metrics import swath

        width = self.mission.robot.coverage_width
        world = getattr(self, "world", self.plan.area)
        reach = reachable_component(world, np.array([self.start.x, self.start.y])) or world
        xy = tr[:, 1:3]
        keep = np.concatenate(([True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-4))
        xy = xy[keep]
        if len(xy) >= 2:
            sw = swath(xy, width)
            inside = sw.intersection(reach).area
            m["coverage_ratio_actual"] = inside / reach.area
            driven = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
            m["overlap_ratio_actual"] = max(0.0, driven * width - sw.area) / reach.area
            try:
                coverable = coverable_area(world, np.array([self.start.x, self.start.y]),
                                           self.mission.robot.radius, width)
                if coverable is not None and coverable.area > 0:
                    m["coverable_area_m2"] = coverable.area
                    m["coverage_ratio_reachable"] = min(1.0, sw.intersection(coverable).area / coverable.area)
            except Exception as exc:  # noqa: BLE001 - a metric must not lose a run
                self.notes.append(f"coverage of the reachable area not measured: {exc}")
        try:
            m.update(footprint_contacts(world, xy, self.mission.robot.radius))
        except Exception as exc:  # noqa: BLE001
            self.notes.append(f"footprint contacts not measured: {exc}")
        home = np.array([self.start.x, self.start.y])
        if np.linalg.norm(tr[-1, 1:3] - home) < 1.0:
            m["loop_closure_error_m"] = float(np.hypot(tr[-1, 1] - tr[-1, 4], tr[-1, 2] - tr[-1, 5]))
            m["loop_closure_error_deg"] = float(abs(math.degrees(
                (tr[-1, 3] - tr[-1, 6] + math.pi) % (2 * math.pi) - math.pi)))
        return m

    def write_online_outputs(self) -> None:
        """coverage.csv, replans.json, events.json, the SLAM map and the online figures."""
        from covplan.outputs import atomic_write_json, atomic_write_text

        assert self.out_dir is not None
        hist = self.coverage.history
        step = max(1, len(hist) // 5000)
        target = self.coverage.target_area or 1.0
        lines = ["t,covered_ratio,covered_m2"] + [f"{t:.2f},{a / target:.5f},{a:.4f}" for t, a in hist[::step]]
        atomic_write_text(self.out_dir / "coverage.csv", "\n".join(lines) + "\n")
        poses = ("pose", "est", "true", "follow")  # in the caller's frame, as trajectory.csv
        replans = self.plan.frame.records_to_output(self.replans, poses)
        atomic_write_json(self.out_dir / "replans.json", replans)
        atomic_write_json(self.out_dir / "events.json", {
            "replans": replans, "area_updates": self.area_updates, "sweep_corrections": self.corrections,
            "route_cuts": self.route_cuts, "trajectory_corrections": self.trajectory_corrections,
            "bumps": self.plan.frame.records_to_output(self.bump_log, poses),
            "guard": self.plan.frame.records_to_output(self.guard_log, poses),
            "skips": self.plan.frame.records_to_output(self.skip_log, poses), "notes": self.notes})
        grid = None
        try:
            grid = self.slam.occupancy_grid()
            frame = self.plan.frame
            moved = frame.origin != (0.0, 0.0) and frame.yaw == 0.0 and frame.unit == 1.0
            out_grid = dataclasses.replace(  # in the caller's frame, as trajectory.csv
                grid, origin=tuple(float(v) for v in np.add(grid.origin, frame.origin))) if moved else grid
            out_grid.save_ros(self.out_dir / "map.yaml")
        except Exception as exc:  # noqa: BLE001 - keep the run without a map
            self.notes.append(f"no SLAM map written: {exc}")
        if self.figures and len(self.rows) > 1:
            try:
                self.draw_map(self.out_dir / "figures" / "trajectories.png", grid)
                self.draw_coverage(self.out_dir / "figures" / "coverage.png")
                self.draw_events(self.out_dir / "figures" / "events.png")
            except Exception as exc:  # noqa: BLE001 - a figure must not lose a run
                self.notes.append(f"online figures not drawn: {exc}")

    def draw_map(self, path: Path, grid) -> None:
        """True and estimated trajectories over the final SLAM map (the paper's Fig. 8 g, h)."""
        from covplan.figures import new_axes, save_figure

        fig, ax = new_axes(f"{self.mission.name}: trajectories over the SLAM map")
        if grid is not None:
            h, w = grid.shape
            x0, y0 = grid.origin
            ax.imshow(np.flipud(grid.to_image()), cmap="gray", origin="lower", vmin=0, vmax=255,
                      extent=(x0, x0 + w * grid.resolution, y0, y0 + h * grid.resolution))
        tr = self.trajectory()
        if np.isfinite(tr[:, 1]).all():
            ax.plot(tr[:, 1], tr[:, 2], color="#1f77b4", lw=1.0, label="true")
        ax.plot(tr[:, 4], tr[:, 5], color="#ff7f0e", lw=0.8, ls="--", label="estimated")
        for r in self.replans:
            ax.plot(r["pose"][0], r["pose"][1], "rx", ms=8)
        ax.plot([self.start.x], [self.start.y], "go", ms=5, label="start")
        ax.legend(loc="upper right", fontsize=8)
        save_figure(fig, path)

    def draw_coverage(self, path: Path) -> None:
        from covplan.figures import new_axes, save_figure

        fig, ax = new_axes(f"{self.mission.name}: coverage over time")
        ax.set_aspect("auto")
        hist = np.asarray(self.coverage.history) if self.coverage.history else np.zeros((0, 2))
        target = self.coverage.target_area or 1.0
        if len(hist):
            ax.plot(hist[:, 0], hist[:, 1] / target, lw=1.2, label="A_cov / A (estimated poses)")
        for r in self.replans:
            ax.axvline(r["t"], color="r", lw=0.8, ls=":")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("covered ratio")
        ax.set_ylim(0, 1.02)
        ax.legend(loc="lower right", fontsize=8)
        save_figure(fig, path)

    def draw_events(self, path: Path) -> None:
        """What the loop did and where: the skipped legs (numbered) and the re-plans over the
        map with the true trajectory, and a timeline of the coverage with every re-plan, skip,
        guard stop and bump."""
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt

        from covplan.figures import draw_polygon, save_figure

        fig, (ax, tl) = plt.subplots(1, 2, figsize=(14, 6), dpi=100, gridspec_kw={"width_ratios": [3, 2]})
        ax.set_aspect("equal")
        ax.set_title(f"{self.mission.name}: skipped legs (red) and re-plans (x)")
        draw_polygon(ax, self.plan.area, lw=0.6)
        tr = self.trajectory()
        if np.isfinite(tr[:, 1]).all():
            ax.plot(tr[:, 1], tr[:, 2], color="#1f77b4", lw=0.5, alpha=0.7, label="driven (true)")
        for i, sk in enumerate(self.skip_log):
            leg = np.asarray(sk["leg"], float).reshape(-1, 2)
            if len(leg) > 1:
                ax.plot(leg[:, 0], leg[:, 1], color="#d62728", lw=2.0, label="skipped" if i == 0 else None)
            ax.annotate(str(i + 1), sk["pose"][:2], fontsize=6, color="#d62728")
        for i, r in enumerate(self.replans):
            ax.plot(r["pose"][0], r["pose"][1], "kx", ms=7, label="re-plan" if i == 0 else None)
        ax.legend(loc="upper right", fontsize=7)
        tl.set_title("timeline")
        hist = np.asarray(self.coverage.history) if self.coverage.history else np.zeros((0, 2))
        target = self.coverage.target_area or 1.0
        if len(hist):
            tl.plot(hist[:, 0], hist[:, 1] / target, lw=1.2, label="A_cov / A (estimated)")
        for i, r in enumerate(self.replans):
            tl.axvline(r["t"], color="k", lw=0.8, ls=":", label="re-plan" if i == 0 else None)
        rows = [("skips", self.skip_log, "#d62728", 0.06), ("guard stops", self.guard_log, "#7f7f7f", 0.03),
                ("bumps", self.bump_log, "#000000", 0.0)]
        for name, log, colour, y in rows:
            if log:
                tl.plot([g["t"] for g in log], [y] * len(log), "|", color=colour, ms=10, label=name)
        tl.set_xlabel("t [s]")
        tl.set_ylabel("covered ratio")
        tl.set_ylim(-0.02, 1.02)
        tl.legend(loc="lower right", fontsize=7)
        save_figure(fig, path)

    # ----- observers: progress and a requested stop --------------------------------------

    #: called every ``progress_every`` control periods (and once at the end) with a
    #: :class:`covplan.progress.Progress` snapshot; it must be quick and must not raise
    progress: Any = None
    progress_every = 10
    _stop_requested = False
    _steps = 0

    def request_stop(self) -> None:
        """Stop at the end of the current control period with ``stop_reason`` ``interrupted``:
        the robot is stopped and every output written. Safe to call from a signal handler."""
        self._stop_requested = True

    def snapshot(self, reason: str | None = None):
        """The run so far as a :class:`covplan.progress.Progress`."""
        from covplan.progress import Progress

        done, length = getattr(self.controller, "progress", None), getattr(self.controller, "length", None)
        cov = getattr(self, "coverage", None)
        return Progress(
            t_s=self.robot.now() - self.t0, wall_s=time.perf_counter() - self.wall0, steps=self._steps,
            path_done_m=None if done is None else float(done), path_length_m=None if length is None else float(length),
            coverage_ratio=float(cov.ratio) if cov is not None else 0.0,
            replans=len(getattr(self, "replans", ())), stop_reason=reason,
        )

    def _observed_step(self) -> str | None:
        """:meth:`step`, then the progress observer and the stop request."""
        r = self.step()
        self._steps += 1
        if r is None and self._stop_requested:
            r = "interrupted"
        if self.progress is not None and (r is not None or self._steps % self.progress_every == 0):
            self.progress(self.snapshot(r))
        return r

    # ----- the whole run -----------------------------------------------------------------

    def run(self) -> RunResult:
        self.build()
        reason = "error"
        error: BaseException | None = None
        try:
            with self.robot:
                self.begin()
                try:
                    r = None
                    while r is None:
                        r = self._observed_step()
                    reason = r
                finally:
                    self.robot.stop()
        except RobotFault as exc:
            error, reason = exc, f"robot fault: {exc}"
        except KeyboardInterrupt as exc:
            error, reason = exc, "interrupted"
        finally:
            result = self.finish(reason)
        if error is not None:
            raise error
        return result


def run_online(
    mission: Mission,
    plan: Plan,
    out_dir: str | Path | None,
    figures: bool = True,
    *,
    registry: Registry | None = None,
) -> RunResult:
    """Drive ``plan`` with the mission's robot, SLAM and controller; see :class:`CoverageLoop`."""
    return CoverageLoop(mission, plan, out_dir, figures=figures, registry=registry).run()


def shapely_point(p: np.ndarray):
    from shapely.geometry import Point

    return Point(float(p[0]), float(p[1]))


def shapely_line(a: np.ndarray, b: np.ndarray):
    from shapely.geometry import LineString

    return LineString([a, b])


def _union_reach(area: Polygon, grid, margin: float, here: np.ndarray, radius: float | None = None,
                 mapped=None, specks=None):
    """The free space the robot can reach: the mission area less the obstacles the map does not
    know (``margin`` kept from them) and less ``specks`` (the map's own small obstacles the area
    leaves out, kept ``margin`` from too), the piece holding the robot.

    Unmapped obstacles (occupied cells not explained by ``mapped``, default the area) are first
    grown by the band that hides the map's own walls as well, so that a closed door (an obstacle
    between two mapped walls) really closes its gap; the free space is then grown back by that
    band, which leaves ``margin`` around the obstacles.
    """
    from covplan.area_update import observed_obstacles, reachable_component

    if grid is None and (specks is None or specks.is_empty):
        return area
    band = 3 * grid.resolution if grid is not None else 0.0
    near = Polygon()
    if grid is not None:
        near = observed_obstacles(grid, margin, area if mapped is None else mapped)
    if near.is_empty and (specks is None or specks.is_empty):
        return area
    keep_off = near
    if specks is not None and not specks.is_empty:
        keep_off = specks.buffer(margin, quad_segs=2) if near.is_empty else near.union(specks.buffer(margin, quad_segs=2))
    # the band hides an obstacle's cells next to a mapped wall: grown by it there only, the
    # obstacle closes its gap to the wall; in the open it keeps just ``margin``
    closing = near.buffer(band, quad_segs=2).intersection(area.boundary.buffer(2 * band + margin, quad_segs=2)) \
        if not near.is_empty else Polygon()
    free = area.difference(keep_off.union(closing) if not closing.is_empty else keep_off)
    piece = reachable_component(free, here)
    if piece is None:
        return area
    grown = piece.buffer(band, join_style="mitre").intersection(area).difference(keep_off) if band > 0 else piece
    grown = reachable_component(grown, here) or piece
    # open by the robot radius: spikes into a doorway the obstacle half closes, narrower than the
    # robot, are no free space to plan in (they made the re-planned cells slivers swept diagonally)
    r = 0.17 if radius is None else radius
    opened = grown.buffer(-r, join_style="mitre").buffer(r, join_style="mitre").intersection(grown)
    return (reachable_component(opened, here) or grown) if not opened.is_empty else grown


def coverable_area(world, start: np.ndarray, radius: float, width: float):
    """What a robot of ``radius`` with a ``width`` swath can cover from ``start``: the positions
    its centre can reach (the world shrunk by the radius, the piece holding the start, or the
    nearest one) grown by half the swath, within the world. The honest denominator of a true
    coverage ratio on a floor with passages narrower than the robot."""
    from covplan.area_update import reachable_component

    centres = world.buffer(-radius, quad_segs=4)
    piece = reachable_component(centres, start) if not centres.is_empty else None
    if piece is None:
        return None
    return piece.buffer(width / 2, quad_segs=4).intersection(world)


def footprint_contacts(world, xy: np.ndarray, radius: float) -> dict[str, Any]:
    """Ground-truth safety of a driven path: ``true_pose_in_obstacle`` counts the poses whose
    centre lies outside the free space, ``min_wall_clearance_m`` is the least distance between
    the footprint (a disc of ``radius``) and an edge of the world (negative: overlapping it)."""
    import shapely

    if world is None or world.is_empty or not len(xy):
        return {}
    pts = shapely.points(xy)
    inside = shapely.covers(world, pts)
    rings = [r for g in getattr(world, "geoms", [world]) for r in (g.exterior, *g.interiors)]
    segs = []
    for r in rings:
        c = np.asarray(r.coords)[:, :2]
        segs.append(np.column_stack((c[:-1], c[1:])))
    e = np.vstack(segs)
    tree = shapely.STRtree(shapely.linestrings(e.reshape(-1, 2, 2)))
    idx, dist = tree.query_nearest(pts, return_distance=True, all_matches=False)
    d = np.full(len(xy), np.inf)
    d[idx[0]] = dist
    clearance = np.where(inside, d, -d) - radius
    return {"true_pose_in_obstacle": int((~inside).sum()), "min_wall_clearance_m": float(clearance.min())}


def _span_projector(normals: list[np.ndarray]) -> np.ndarray:
    """The 2 x 2 orthogonal projector onto the span of ``normals`` (unit vectors): n n' for
    parallel walls, the identity once two walls more than ~50 deg apart are seen."""
    a = np.asarray(normals, dtype=float).reshape(-1, 2)
    u, sv, _ = np.linalg.svd(a.T @ a)
    keep = sv > 0.2 * sv[0]
    return (u[:, keep] @ u[:, keep].T) if keep.any() else np.zeros((2, 2))


def _dedupe(path: np.ndarray) -> np.ndarray:
    """``path`` without consecutive repeated points."""
    keep = np.concatenate(([True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9))
    return path[keep]
