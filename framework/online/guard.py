"""The motion guard and the bump recovery: what stands between the route and a contact.

The guard refuses forward motion that would bring the robot's centre within its radius of a mapped
wall, of an occupied cell of the SLAM map the mission map does not explain, or of a point of the
latest scan; held too long, it detours a transit or skips a sweep leg. After a bump the robot
backs off and turns away from the bumped side; bumps without progress skip the leg, then stop
the run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from covplan.interfaces import Controller, Robot
from covplan.online.context import Clock, Poses
from covplan.online.route import Route
from covplan.online.settings import GuardSettings, RecoverySettings
from covplan.online.slam_map import SlamMap
from covplan.types import Health, Odometry, Pose2D, Scan


def scan_blocks(points: np.ndarray | None, since: Pose2D, step: float, radius: float, approach: float,
                backward: bool = False) -> bool:
    """True when the scan ``points`` (robot frame of the scan; ``since``: the motion since then)
    say that ``step`` m forward (``backward``: in reverse) brings the footprint's centre within
    ``radius`` of one of them and ``approach`` m nearer than it is now: what the robot sees,
    whatever the SLAM pose's error."""
    if points is None or not len(points):
        return False
    c, s_ = math.cos(since.theta), math.sin(since.theta)
    q = (points - np.array([since.x, since.y])) @ np.array([[c, -s_], [s_, c]])
    if backward:
        q = -q  # the frame of a robot facing the way it reverses
    near = q[(np.abs(q[:, 1]) < radius + 0.05) & (q[:, 0] > -radius) & (q[:, 0] < step + radius + 0.05)]
    if not len(near):
        return False
    here = np.hypot(near[:, 0], near[:, 1])
    there = np.hypot(near[:, 0] - step, near[:, 1])
    return bool(((there < radius) & (there < here - approach)).any())


class Guard:
    """Refuses forward steps into what the robot knows of; held ``patience`` s without progress,
    re-links a transit around the obstacle (``detour``) or skips the leg. Logs each such
    decision in :attr:`log`."""

    def __init__(self, settings: GuardSettings, *, dt: float, radius: float, controller: Controller,
                 robot: Robot, clock: Clock, poses: Poses, slam_map: SlamMap, all_walls: np.ndarray,
                 route: Route, detour: Callable[[int], bool], notes: list[str]) -> None:
        self.settings, self.dt, self.radius = settings, dt, radius
        self.controller, self.robot, self.clock, self.poses = controller, robot, clock, poses
        self.slam_map, self.all_walls, self.route, self.detour = slam_map, all_walls, route, detour
        self.notes = notes
        self.log: list[dict[str, Any]] = []
        self._since = -math.inf  # refusing since (robot time), -inf while not
        self._progress = -math.inf  # the controller's progress when the refusals began
        self._why = ""
        self._scan: np.ndarray | None = None  # the latest scan's points, in its robot frame
        self._since_scan = Pose2D(0.0, 0.0, 0.0)  # the odometry since that scan
        self._near: tuple[np.ndarray, np.ndarray] | None = None  # (where selected, walls near)
        self.stops_at_spot = 0  # consecutive stops (detour or skip) within spot_radius of each other
        self._spot: np.ndarray | None = None
        #: set when the robot is wedged: the turn direction (+1 left, -1 right) of a back-off the
        #: loop should drive now; cleared by whoever takes it
        self.back_off: float | None = None

    def see(self, scan: Scan | None, odometry: Odometry | None) -> None:
        """Keep the newest scan, or move the one kept by the odometry since."""
        if scan is not None:
            self._scan, self._since_scan = scan.points(), Pose2D(0.0, 0.0, 0.0)
        elif self._scan is not None and odometry is not None:
            self._since_scan = self._since_scan.compose(odometry.delta)

    def blocks(self, v: float) -> bool:
        """True when driving on at ``v`` would bring the centre within the robot radius of a point
        of the latest scan, a wall of the mission map or an unmapped occupied cell of the SLAM map
        (both by the follower's pose: the SLAM map is read in its frame), and closer to it than it
        is now. A negative ``v`` (a back-off) is checked behind the robot: the LiDAR sees all
        round, the bumpers only ahead."""
        backward = v < 0
        step = abs(v) * self.dt + self.settings.lookahead
        # never past the stop point the controller is heading for (a sweep end facing a wall)
        remaining = self.controller.leg_remaining if not backward else None
        if remaining is not None:
            step = min(step, float(remaining) + 0.01)
        radius = self.radius
        way = math.pi if backward else 0.0

        def ahead(pose: Pose2D) -> np.ndarray:
            return np.array([[pose.x, pose.y], [pose.x + step * math.cos(pose.theta + way),
                                                pose.y + step * math.sin(pose.theta + way)]])

        if scan_blocks(self._scan, self._since_scan, step, radius, self.settings.scan_approach, backward):
            self._why = "an obstacle in the latest scan"
            return True
        walls = self.walls_near(self.poses.follow())
        if len(walls):
            from covplan.area_update import distance_to_edges

            here, there = distance_to_edges(walls, ahead(self.poses.follow()))
            if there < radius and there < here:
                self._why = "mapped wall"
                return True
        dist = self.slam_map.clearance(ahead(self.poses.follow()))
        if dist is None:
            return False
        here, there = dist
        self._why = "unmapped obstacle in the SLAM map"
        return bool(there < radius and there < here)

    def walls_near(self, pose: Pose2D) -> np.ndarray:
        """The mapped walls within ``reach`` m of ``pose`` (re-selected once the robot has moved
        half of that): an exact map has thousands of cell edges, the guard needs a few."""
        here = np.array([pose.x, pose.y])
        reach = self.settings.reach
        cached = self._near
        if cached is None or np.hypot(*(cached[0] - here)) > reach / 2:
            from covplan.geometry import point_segment_distance

            w = self.all_walls
            d = point_segment_distance(here, w[:, :2], w[:, 2:]) if len(w) else np.zeros(0)
            cached = (here, w[d < reach])
            self._near = cached
        return cached[1]

    def clear(self) -> None:
        """A step was allowed: the patience starts again at the next refusal; a robot that got
        well away from the spot of its last stops is no longer wedged there."""
        self._since = -math.inf
        if self._spot is not None:
            f = self.poses.follow()
            if math.hypot(f.x - self._spot[0], f.y - self._spot[1]) > 3 * self.settings.spot_radius:
                self._spot, self.stops_at_spot = None, 0

    def refused(self, now: float) -> None:
        """Forward motion refused; held too long without progress: detour or skip the leg."""
        progress = self.controller.progress
        if self._since == -math.inf or (progress is not None and progress > self._progress + 0.05):
            self._since = now
            self._progress = progress if progress is not None else -math.inf
            return
        if now - self._since < self.settings.patience:
            return
        self._since = -math.inf
        e = self.poses.slam()
        k = self.route.current()
        kind = self.route.kind(k)
        f = self.poses.follow()
        why = self._why
        rec: dict[str, Any] = {"t": now - self.clock.t0, "est": [e.x, e.y, e.theta], "follow": [f.x, f.y, f.theta],
                               "segment": k, "kind": kind, "why": why}
        tp = self.robot.true_pose()
        if tp is not None:
            rec["true"] = [tp.x, tp.y, tp.theta]
        here = np.array([e.x, e.y])
        again = any(g["action"] == "detour" and np.hypot(*(np.array(g["est"][:2]) - here)) < 0.1
                    for g in self.log[-3:])
        if kind == "transit" and not again and self.detour(k):
            rec["action"] = "detour"
        else:
            skipped = self.route.skip_leg(f"guard: {why or 'an obstacle'} within the robot radius ahead")
            rec["action"] = "skip leg" if skipped else "none"
        self._count_at_spot(here, rec)
        self.log.append(rec)
        self.notes.append(f"t={rec['t']:.1f} s: the SLAM map blocks the {kind or 'route'} ahead: {rec['action']}")

    def _count_at_spot(self, here: np.ndarray, rec: dict[str, Any]) -> None:
        """Count the stops at one spot; from ``back_off_after`` of them, ask for a back-off turning
        away from the nearest point of the latest scan (the side the robot is wedged against)."""
        s = self.settings
        if self._spot is not None and float(np.hypot(*(here - self._spot))) <= s.spot_radius:
            self.stops_at_spot += 1
        else:
            self._spot, self.stops_at_spot = here.copy(), 1
        if self.stops_at_spot >= s.back_off_after:
            pts = self._scan
            side = 0.0
            if pts is not None and len(pts):
                nearest = pts[int(np.argmin(np.hypot(pts[:, 0], pts[:, 1])))]
                side = -1.0 if nearest[1] > 0 else 1.0  # obstacle on the left: turn right
            self.back_off = side
            rec["back_off"] = True

    def wedge_point(self) -> np.ndarray | None:
        """The nearest point of the latest scan, in the frame of the follower's pose: what the
        robot is wedged against. None without a scan."""
        pts = self._scan
        if pts is None or not len(pts):
            return None
        since = self._since_scan
        c, s_ = math.cos(since.theta), math.sin(since.theta)
        q = (pts - np.array([since.x, since.y])) @ np.array([[c, -s_], [s_, c]])  # the robot frame now
        near = q[int(np.argmin(np.hypot(q[:, 0], q[:, 1])))]
        f = self.poses.follow()
        cf, sf = math.cos(f.theta), math.sin(f.theta)
        return np.array([f.x + cf * near[0] - sf * near[1], f.y + sf * near[0] + cf * near[1]])

    def escaped(self) -> None:
        """The wedge was dealt with (a re-plan round it): the stops at the spot count afresh."""
        self._spot, self.stops_at_spot = None, 0

    @property
    def stuck(self) -> bool:
        """Stopped ``max_stops_at_spot`` times at one spot, backing off between: the run gives up."""
        return self.stops_at_spot >= self.settings.max_stops_at_spot


class BumpRecovery:
    """After a bump: back off, then turn away from the bumped side before the controller takes
    over again. Bumps without progress along the path skip the current leg and, past a limit,
    stop the run (:attr:`stuck`). Logs every bump in :attr:`log`."""

    def __init__(self, settings: RecoverySettings, *, controller: Controller, robot: Robot, clock: Clock,
                 poses: Poses, route: Route, notes: list[str]) -> None:
        self.settings = settings
        self.controller, self.robot, self.clock, self.poses, self.route = controller, robot, clock, poses, route
        self.notes = notes
        self.log: list[dict[str, Any]] = []
        self.bumps = 0
        self.bumps_here = 0  # bumps since the progress last moved on
        self._progress_at_bump = -math.inf
        self._bumped = False
        self._back_until = -math.inf
        self._turn_until = -math.inf
        self._turn_dir = 0.0
        self.rear_stops = 0  # back-offs the guard cut short (something behind the robot)

    def command(self, now: float) -> tuple[float, float] | None:
        """The back-off or the turn while recovering, else None (the controller drives)."""
        s = self.settings
        if now < self._back_until:
            return -s.speed, 0.0
        if now < self._turn_until:
            return 0.0, self._turn_dir * s.omega
        return None

    def on_health(self, health: Health) -> None:
        """Start a recovery on a new bump (a bumper that was not pressed the period before)."""
        bumped = health.bumper_left or health.bumper_right
        if bumped and not self._bumped:
            self.on_bump(health.bumper_left, health.bumper_right)
        self._bumped = bumped

    def on_bump(self, left: bool = True, right: bool = True) -> None:
        """Count the bump; schedule a back-off and a turn away from the bumped side."""
        s = self.settings
        self.bumps += 1
        e, f, tp = self.poses.slam(), self.poses.follow(), self.robot.true_pose()
        k = self.route.current()
        self.log.append({
            "t": self.clock.elapsed(), "est": [e.x, e.y, e.theta],
            "follow": [f.x, f.y],
            "true": [tp.x, tp.y, tp.theta] if tp is not None else None,
            "segment": k, "kind": self.route.kind(k),
            "left": bool(left), "right": bool(right)})
        progress = self.controller.progress
        if progress is not None and progress <= self._progress_at_bump + 0.1:
            self.bumps_here += 1
        else:
            self.bumps_here = 1
            self._progress_at_bump = progress if progress is not None else -math.inf
        self._back_until = self.robot.now() + s.time
        if self.bumps_here >= s.skip_after_bumps and self.route.skip_leg(
                f"bumps: {self.bumps_here} without progress"):
            # the count goes on (the next bump at no further progress skips the next leg) until
            # the progress moves on or the run is stuck
            self.notes.append(f"t={self.robot.now():.1f} s: skipped an unreachable leg after {self.bumps_here} bumps")
            after = self.controller.progress
            self._progress_at_bump = after if after is not None else -math.inf
        self._turn_dir = 0.0 if left == right else (-1.0 if left else 1.0)
        turn = s.turn / s.omega if self._turn_dir else 0.0
        self._turn_until = self._back_until + turn

    def rear_blocked(self) -> None:
        """The guard refuses the back-off (something behind): it ends here and the turn follows."""
        now = self.robot.now()
        if now < self._back_until:
            turn = self._turn_until - self._back_until
            self._back_until, self._turn_until = now, now + turn
            self.rear_stops += 1

    def back_off(self, turn_dir: float) -> None:
        """Back off and turn by ``turn_dir`` (+1 left, -1 right, 0 none) as after a bump, without
        counting one: the guard found the robot wedged."""
        s = self.settings
        self._back_until = self.robot.now() + s.time
        self._turn_dir = float(np.sign(turn_dir))
        self._turn_until = self._back_until + (s.turn / s.omega if self._turn_dir else 0.0)

    @property
    def stuck(self) -> bool:
        """Too many bumps without progress: the run gives up."""
        return self.bumps_here >= self.settings.max_bumps_without_progress
