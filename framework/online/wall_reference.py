"""The wall reference: the SLAM pose corrected onto the mission map.

Two corrections, global then local. The map alignment is the SLAM map's rigid offset from the
mission map (the dynamic area update's ICP): it moves every pose by the same rotation and
translation. Then each scan measures the robot's distance to the mapped walls in reach, and the pose
the follower steers by (and the coverage grid sweeps with) is shifted by the filtered difference.
Where no wall is seen that local shift fades with the distance from where one was last seen.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from covplan.online.settings import AlignmentSettings, WallSettings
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


class MapAlignment:
    """The rigid transform from the SLAM map's frame to the mission map's (rotation ``dtheta``
    about the origin, then ``dx``, ``dy``), filtered over the ICP registrations it accepts."""

    def __init__(self, settings: AlignmentSettings) -> None:
        self.settings = settings
        self.dx = self.dy = self.dtheta = 0.0
        self.accepted = self.rejected = 0

    def observe(self, transform: tuple[float, float, float], *, n_inliers: int, rms: float, spread: float,
                applied: np.ndarray) -> bool:
        """One ICP registration of the SLAM map, read shifted by ``applied`` (m), onto the mission
        map; kept (blended in) when it is well supported. Returns whether it was."""
        dx, dy, dth = transform
        s = self.settings
        if (n_inliers < s.min_inliers or rms > s.max_rms or abs(dth) > math.radians(s.max_deg)
                or spread <= 0 or rms / spread > math.radians(s.max_se_deg)):
            self.rejected += 1
            return False
        c, sn = math.cos(dth), math.sin(dth)  # the raw map's transform: the shift, then the ICP's
        tx, ty = c * applied[0] - sn * applied[1] + dx, sn * applied[0] + c * applied[1] + dy
        g = s.gain if self.accepted else 1.0
        self.dx += g * (float(tx) - self.dx)
        self.dy += g * (float(ty) - self.dy)
        self.dtheta += g * (dth - self.dtheta)
        self.accepted += 1
        return True

    def displacement(self, x: float, y: float) -> np.ndarray:
        """Where the transform moves the SLAM-frame point (x, y), less the point."""
        c, s = math.cos(self.dtheta), math.sin(self.dtheta)
        return np.array([c * x - s * y + self.dx - x, s * x + c * y + self.dy - y])

    def reset(self) -> None:
        self.dx = self.dy = self.dtheta = 0.0
        self.accepted = 0


class WallReference:
    """The shift from the SLAM pose to the pose the mission map puts the robot at: the map
    alignment's displacement at the robot (``prior``) plus what the walls seen add (``local``).

    ``walls`` are the mapped wall segments ((n, 4) rows x0, y0, x1, y1); ``enabled`` is the
    mission's ``online.wall_reference``. Without walls or disabled the shift stays zero.
    """

    def __init__(self, walls: np.ndarray, settings: WallSettings, enabled: bool = True,
                 alignment: AlignmentSettings | None = None) -> None:
        self.walls = walls
        self.settings = settings
        self.enabled = enabled
        self.alignment = MapAlignment(alignment if alignment is not None else AlignmentSettings())
        self.prior = np.zeros(2)  # the alignment's displacement at the robot, metres
        self.local = np.zeros(2)  # the walls' correction beyond it, metres
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None  # where and what it was last measured
        self._normals: np.ndarray | None = None  # projector onto the normals of the walls last seen
        self.scans, self.max_m, self.sum_m = 0, 0.0, 0.0

    @property
    def fix(self) -> np.ndarray:
        """The shift, metres, added to the SLAM pose's position."""
        return self.prior + self.local

    def shift(self, pose: Pose2D) -> Pose2D:
        """``pose`` moved by the shift and turned by the alignment's rotation."""
        fix = self.fix
        if not fix.any() and not self.alignment.dtheta:
            return pose
        return Pose2D(pose.x + float(fix[0]), pose.y + float(fix[1]), pose.theta + self.alignment.dtheta)

    def align(self, transform: tuple[float, float, float], *, n_inliers: int, rms: float, spread: float,
              applied: np.ndarray, at: Pose2D) -> bool:
        """Take one registration of the SLAM map (read shifted by ``applied``) onto the mission
        map into the alignment; the local shift keeps the follower where it was (``at``: the SLAM
        pose), so only its change from now on moves the robot. Returns whether it was taken."""
        if not self.enabled or not self.alignment.observe(transform, n_inliers=n_inliers, rms=rms, spread=spread,
                                                          applied=applied):
            return False
        before = self.fix
        self.prior = self.alignment.displacement(at.x, at.y)
        self.local = before - self.prior
        if self._anchor is not None:
            self._anchor[1][:] = self.local
        return True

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
        self.local -= taken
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
            e = poses.slam()
            self.prior = self.alignment.displacement(e.x, e.y)
            f = poses.follow()
            fixes = wall_fixes(scan.points(), (f.x, f.y, f.theta), self.walls, reach=self.settings.reach)
            step = np.zeros(2)
            for fx in fixes:  # one scalar update across each wall seen
                step += self.settings.gain * (fx.offset - float(step @ fx.normal)) * fx.normal
            self.local += step
            # the directions measured: a projector onto the normals of the walls seen
            self._normals = span_projector([fx.normal for fx in fixes]) if fixes else None
            if fixes:
                self._anchor = (np.array([e.x, e.y]), self.local.copy())
                self.scans += 1
                n = float(np.linalg.norm(self.fix))
                self.max_m = max(self.max_m, n)
                self.sum_m += n
                return
        e = poses.slam()
        self.prior = self.alignment.displacement(e.x, e.y)
        if self._anchor is not None:
            where, local = self._anchor
            away = float(np.hypot(e.x - where[0], e.y - where[1]))
            self.local = local * math.exp(-away / self.settings.fade_distance)

    def restart(self) -> None:
        """Start afresh (after the SLAM revised its past poses: the shift and the alignment
        measured the old estimate's error)."""
        self.prior, self.local = np.zeros(2), np.zeros(2)
        self.alignment.reset()
        self._anchor = None

    def metrics(self) -> dict[str, Any]:
        return {
            "wall_reference_scans": self.scans,
            "wall_reference_mean_m": self.sum_m / self.scans if self.scans else 0.0,
            "wall_reference_max_m": self.max_m,
            "map_alignment_deg": math.degrees(self.alignment.dtheta),
            "map_alignment_dx_m": self.alignment.dx,
            "map_alignment_dy_m": self.alignment.dy,
            "map_alignments_accepted": self.alignment.accepted,
            "map_alignments_rejected": self.alignment.rejected,
        }
