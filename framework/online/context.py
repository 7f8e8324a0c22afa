"""What the online loop's parts share: the run's clock and the poses of the current period."""

from __future__ import annotations

from typing import TYPE_CHECKING

from covplan.interfaces import Robot, Slam
from covplan.types import Pose2D

if TYPE_CHECKING:
    from covplan.online.wall_reference import WallReference


class Clock:
    """The robot's clock, and the run's time since ``t0`` (when the loop began)."""

    def __init__(self, robot: Robot, t0: float) -> None:
        self.robot, self.t0 = robot, t0

    def now(self) -> float:
        return self.robot.now()

    def elapsed(self) -> float:
        return self.robot.now() - self.t0


class Poses:
    """The SLAM pose, read once per sense (only a sense changes it; a particle filter composes it
    from its best particle on every read), and the pose the follower steers by: the SLAM pose
    shifted by the wall reference."""

    def __init__(self, slam: Slam, wall: WallReference) -> None:
        self._slam, self._wall = slam, wall
        self._senses, self._pose_at = 0, -1
        self._pose = Pose2D(0.0, 0.0, 0.0)

    def sensed(self) -> None:
        """A new sense: the next read asks the SLAM back-end again."""
        self._senses += 1

    def slam(self) -> Pose2D:
        if self._pose_at != self._senses:
            self._pose, self._pose_at = self._slam.pose, self._senses
        return self._pose

    def follow(self) -> Pose2D:
        return self._wall.shift(self.slam())
