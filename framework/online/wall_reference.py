"""The wall reference: the SLAM pose corrected across the mapped walls each scan measures.

Each scan measures the robot's distance to the mapped walls in reach; the pose the follower steers
by (and the coverage grid sweeps with) is the SLAM pose shifted by the filtered difference. Where
no wall is seen the shift fades with the distance from where one was last seen.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from covplan.online.settings import WallSettings
from covplan.types import Odometry, Pose2D, Scan

if TYPE_CHECKING:
    from covplan.online.context import Poses


def span_projector(normals: list[np.ndarray]) -> np.ndarray:
    """The 2 x 2 orthogonal projector onto the span of ``normals`` (unit vectors): n n' for
    parallel walls, the identity once two walls more than ~50 deg apart are seen."""
    a = np.asarray(normals, dtype=float).reshape(-1, 2)
    u, sv, _ = np.linalg.svd(a.T @ a)
    keep = sv > 0.2 * sv[0]
    return (u[:, keep] @ u[:, keep].T) if keep.any() else np.zeros((2, 2))


class WallReference:
    """The shift from the SLAM pose to the pose the walls put the robot at.

    ``walls`` are the mapped wall segments ((n, 4) rows x0, y0, x1, y1); ``enabled`` is the
    mission's ``online.wall_reference``. Without walls or disabled the shift stays zero.
    """

    def __init__(self, walls: np.ndarray, settings: WallSettings, enabled: bool = True) -> None:
        self.walls = walls
        self.settings = settings
        self.enabled = enabled
        self.fix = np.zeros(2)  # the shift, metres, added to the SLAM pose's position
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None  # where and what it was last measured
        self._normals: np.ndarray | None = None  # projector onto the normals of the walls last seen
        self.scans, self.max_m, self.sum_m = 0, 0.0, 0.0

    def shift(self, pose: Pose2D) -> Pose2D:
        """``pose`` moved by the shift (heading unchanged)."""
        if not self.fix.any():
            return pose
        return Pose2D(pose.x + float(self.fix[0]), pose.y + float(self.fix[1]), pose.theta)

    def absorb_jump(self, before: Pose2D, odometry: Odometry | None, poses: Poses) -> None:
        """Across the walls being measured, a jump of the SLAM pose since ``before`` (its motion
        beyond the odometry's) is taken out of the shift, so the pose the follower steers by stays
        where the walls put it: a particle filter re-weighting onto another hypothesis across a
        corridor would otherwise swing the robot toward a wall until the next scans correct the
        shift back."""
        if self._normals is None or odometry is None:
            return
        predicted, now = before.compose(odometry.delta), poses.slam()
        jump = np.array([now.x - predicted.x, now.y - predicted.y])
        taken = self._normals @ jump
        self.fix -= taken
        if self._anchor is not None:
            self._anchor[1][:] -= taken

    def update(self, scan: Scan | None, poses: Poses) -> None:
        """Update the shift from ``scan`` (read from the corrected pose), or fade it out."""
        if not self.enabled or not len(self.walls):
            return
        if scan is not None:
            from covplan.area_update import wall_fixes

            # measured from the corrected pose: the scan is gated around where the walls should be
            # by the current correction, so an error growing past the gate is still tracked
            f = poses.follow()
            fixes = wall_fixes(scan.points(), (f.x, f.y, f.theta), self.walls, reach=self.settings.reach)
            step = np.zeros(2)
            for fx in fixes:  # one scalar update across each wall seen
                step += self.settings.gain * (fx.offset - float(step @ fx.normal)) * fx.normal
            self.fix += step
            # the directions measured: a projector onto the normals of the walls seen
            self._normals = span_projector([fx.normal for fx in fixes]) if fixes else None
            if fixes:
                e = poses.slam()
                self._anchor = (np.array([e.x, e.y]), self.fix.copy())
                self.scans += 1
                n = float(np.linalg.norm(self.fix))
                self.max_m = max(self.max_m, n)
                self.sum_m += n
                return
        if self._anchor is not None:
            e = poses.slam()
            where, fix = self._anchor
            away = float(np.hypot(e.x - where[0], e.y - where[1]))
            self.fix = fix * math.exp(-away / self.settings.fade_distance)

    def restart(self) -> None:
        """Start afresh (after the SLAM revised its past poses: the shift measured the old
        estimate's error)."""
        self.fix = np.zeros(2)
        self._anchor = None

    def metrics(self) -> dict[str, Any]:
        return {
            "wall_reference_scans": self.scans,
            "wall_reference_mean_m": self.sum_m / self.scans if self.scans else 0.0,
            "wall_reference_max_m": self.max_m,
        }
