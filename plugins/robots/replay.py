"""A recorded robot played back from a ROS 1/2 bag (``robot: {plugin: replay, bag: run.bag}``).

The recording drives: its odometry and laser scans go into the online loop as they were
recorded, on the recording's clock (``wait(dt)`` advances it by ``dt``, as fast as the loop runs),
so a recorded run goes through SLAM, coverage tracking and the area update like a live one.
Commands are ignored (counted in ``ignored_commands``; the first is logged): the path follower
and re-planner run, but nothing they say moves the recording. When the recording (or
``duration``) ends the robot says so (``recording_ended``) and the run stops.

* Odometry: the bag's ``nav_msgs/Odometry`` or ``/tf`` (see :mod:`covplan.rosbag_io`),
  interpolated at the loop's clock; increments only, so the recording's odometry frame does
  not matter: SLAM starts at the mission's ``start``.
* Scans: each scan at its stamp, in the base frame (a laser mounted off the base's centre has its
  beams moved into that frame).
* No ground truth (``true_pose`` is None): a recording has none.

``bag`` is a path relative to the working directory (or absolute).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from pydantic import Field

from covplan.interfaces import Options, Robot
from covplan.types import Odometry, Pose2D, Scan

log = logging.getLogger(__name__)


class ReplayParams(Options):
    bag: str | None = Field(None, description="the bag to play (required): a ROS 1 .bag file or a ROS 2 bag folder")
    scan_topic: str | None = Field(None, description="sensor_msgs/LaserScan topic; default the only one")
    odom_topic: str | None = Field(None, description="nav_msgs/Odometry topic or /tf; default the only Odometry topic, else /tf")
    odom_frame: str = Field("odom", description="parent frame of odometry read from /tf")
    base_frame: str = Field("base_link", description="the robot's frame")
    skip: float = Field(0.0, ge=0, description="seconds of the recording to skip at its start")
    duration: float | None = Field(None, gt=0, description="seconds of the recording to play; default all")


def scan_in_base_frame(angles: np.ndarray, ranges: np.ndarray, mount: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    """Beams of a laser at ``mount`` (its pose in the base frame) as (angles, ranges) from the
    base's centre, sorted by angle; a beam without return keeps the laser's direction."""
    if mount == Pose2D(0.0, 0.0, 0.0):
        return angles, ranges
    a = angles + mount.theta
    with np.errstate(invalid="ignore"):
        px = mount.x + ranges * np.cos(a)
        py = mount.y + ranges * np.sin(a)
    ok = np.isfinite(ranges)
    out_a = np.where(ok, np.arctan2(py, px), (a + math.pi) % (2 * math.pi) - math.pi)
    out_r = np.where(ok, np.hypot(px, py), np.nan)
    order = np.argsort(out_a, kind="stable")
    return out_a[order], out_r[order]


class ReplayRobot(Robot):
    """Plays a recorded robot's odometry and scans from a bag; ignores commands."""

    name = "replay"
    description = "a recorded robot played back from a ROS 1/2 bag (scans + odometry); commands are ignored"
    Params = ReplayParams

    def __init__(self, params: ReplayParams | None = None) -> None:
        super().__init__(params)
        self.ignored_commands = 0
        self.scans_delivered = 0
        self._loaded = False
        self._t = 0.0

    # ----- lifecycle ---------------------------------------------------------------------

    def connect(self) -> None:
        if not self._loaded:
            self._load()

    def _load(self) -> None:
        from covplan.errors import MissionError
        from covplan.rosbag_io import BagTopics, interpolate_poses, read_bag

        p = self.params
        if p.bag is None:
            raise MissionError("robot.bag: the replay robot needs the bag to play (a .bag file or a ROS 2 bag folder)")
        path = Path(p.bag)
        if not path.exists():
            raise MissionError(f"robot.bag: no such bag {p.bag!r} (relative to the working directory {Path.cwd()})")
        data = read_bag(path, BagTopics(scan_topic=p.scan_topic, odom_topic=p.odom_topic,
                                        odom_frame=p.odom_frame, base_frame=p.base_frame))
        t0 = data.scans[0].t + p.skip
        t1 = data.scans[-1].t if p.duration is None else min(data.scans[-1].t, t0 + p.duration)
        scans = [s for s in data.scans if t0 <= s.t <= t1]
        if not scans:
            raise MissionError(f"robot.bag: no scan between {p.skip:g} s and {t1 - data.scans[0].t:g} s "
                               f"of the recording ({data.duration:.1f} s long)")
        self._t0, self._t1 = t0, t1
        self._odom_t = np.array([o.t for o in data.odometry])
        self._odom_p = np.array([o.pose.as_array() for o in data.odometry])
        self._interp = interpolate_poses
        self._scan_t = np.array([s.t for s in scans]) - t0
        self._scans = []
        for s in scans:
            mount = s.odom_pose.between(s.laser_pose)
            if max(abs(mount.x), abs(mount.y), abs(mount.theta)) < 1e-12:
                mount = Pose2D(0.0, 0.0, 0.0)
            a, r = scan_in_base_frame(s.angles, s.ranges, mount)
            self._scans.append((a, r, s.max_range))
        self._next_scan = 0
        self._t = 0.0
        self._odo_read = self._pose_at(0.0)
        self._loaded = True
        log.info("replay: %d scans over %.1f s from %s (%s)", len(scans), t1 - t0, path,
                 data.params.get("odometry"))

    def _pose_at(self, t: float) -> Pose2D:
        q = min(self._t0 + t, self._t1)
        x, y, th = self._interp(self._odom_t, self._odom_p, np.array([q]))[0]
        return Pose2D(float(x), float(y), float(th))

    # ----- the recording drives ---------------------------------------------------------------

    def drive(self, v: float, omega: float) -> None:
        if self.ignored_commands == 0 and (v or omega):
            log.info("replay: commands are ignored, the recording drives (first: v=%.3f, omega=%.3f)", v, omega)
        if v or omega:
            self.ignored_commands += 1

    def stop(self) -> None:
        """Nothing to stop: the recording goes on only while the loop waits."""

    def wait(self, dt: float) -> None:
        self._t += max(0.0, float(dt))

    def now(self) -> float:
        return self._t

    @property
    def recording_ended(self) -> bool:
        """True once the clock has passed the last scan played."""
        return self._loaded and self._t0 + self._t >= self._t1

    @property
    def length(self) -> float:
        """Seconds of recording played in all."""
        return self._t1 - self._t0

    def read_odometry(self) -> Odometry:
        now = self._pose_at(self._t)
        delta = self._odo_read.between(now)
        self._odo_read = now
        return Odometry(self._t, delta)

    def read_scan(self) -> Scan | None:
        k = int(np.searchsorted(self._scan_t, self._t + 1e-9, side="right")) - 1
        if k < self._next_scan:
            return None
        self._next_scan = k + 1
        a, r, max_range = self._scans[k]
        self.scans_delivered += 1
        return Scan(float(self._scan_t[k]), a.copy(), r.copy(), max_range)


def straight_recording(path: str | Path, speed: float = 0.1, duration: float = 2.0, rate: float = 10.0,
                       ros: int = 1) -> Path:
    """Write a bag of a robot driving straight at ``speed`` along a wall 1 m to its left (scans
    at ``rate`` Hz, 181 beams over 180 deg): a recording for tests and demos."""
    from covplan.rosbag_io import write_bag
    from covplan.slam_eval import CarmenLog, LaserRecord

    angles = -math.pi / 2 + np.arange(181) * (math.pi / 180)
    with np.errstate(divide="ignore"):
        ranges = np.where(angles > 0.05, 1.0 / np.sin(angles), np.nan)
    ranges[ranges > 8.0] = np.nan
    recs = []
    for k in range(int(round(duration * rate)) + 1):
        t = 1000.0 + k / rate
        pose = Pose2D(speed * k / rate, 0.0, 0.0)
        recs.append(LaserRecord(t, angles, np.round(ranges, 3), 8.0, pose, pose, t))
    return write_bag(CarmenLog(recs), Path(path), ros=ros)  # type: ignore[arg-type]
