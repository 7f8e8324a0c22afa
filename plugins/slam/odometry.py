"""Dead reckoning: integrates odometry, maps with the resulting poses (the baseline of every comparison)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from covplan.grid import OccupancyGrid
from covplan.interfaces import Options, Slam
from covplan.types import Odometry, Pose2D, Scan
from covplan_plugins.slam._mapping import PoseMapper


class OdometryParams(Options):
    delta: float = Field(0.05, gt=0, description="map resolution, m")
    maxUrange: float = Field(20.0, gt=0, description="usable laser range for mapping, m")
    linearUpdate: float = Field(0.1, ge=0, description="map update after this travel, m")
    angularUpdate: float = Field(0.1, ge=0, description="map update after this rotation, rad")
    srr: float = Field(0.1, ge=0, description="translational std per metre travelled (covariance only)")
    stt: float = Field(0.2, ge=0, description="rotational std per radian turned (covariance only)")


class OdometrySlam(Slam):
    """Dead reckoning with an occupancy grid built from its poses."""

    name = "odometry"
    description = "dead reckoning (odometry only) with an occupancy grid from its poses; the baseline"
    Params = OdometryParams

    def __init__(self, params: OdometryParams | None = None) -> None:
        super().__init__(params)
        self.reset(Pose2D(0.0, 0.0, 0.0), 0)

    def reset(self, initial_pose: Pose2D, seed: int) -> None:
        super().reset(initial_pose, seed)
        p: OdometryParams = self.params  # type: ignore[assignment]
        self._pose = initial_pose
        self._cov = np.zeros((3, 3))
        self._rows: list[tuple[float, float, float, float]] = []
        self._mapper = PoseMapper(p.delta, p.maxUrange, p.linearUpdate, p.angularUpdate)

    def predict(self, odometry: Odometry) -> None:
        p: OdometryParams = self.params  # type: ignore[assignment]
        d = odometry.delta
        th = self._pose.theta
        c, s = np.cos(th), np.sin(th)
        # first-order covariance propagation with a noise proportional to the motion
        jx = np.array([[1, 0, -s * d.x - c * d.y], [0, 1, c * d.x - s * d.y], [0, 0, 1]])
        ju = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        trans = float(np.hypot(d.x, d.y))
        q = np.diag([(p.srr * trans) ** 2, (p.srr * trans) ** 2, (p.stt * abs(d.theta) + 0.1 * p.stt * trans) ** 2])
        self._cov = jx @ self._cov @ jx.T + ju @ q @ ju.T
        self._pose = self._pose.compose(d)

    def correct(self, scan: Scan) -> None:
        self._rows.append((scan.t, self._pose.x, self._pose.y, self._pose.theta))
        self._mapper.maybe_integrate(scan, self._pose.as_array())

    @property
    def pose(self) -> Pose2D:
        return self._pose

    @property
    def covariance(self) -> np.ndarray:
        return self._cov.copy()

    def trajectory(self) -> np.ndarray:
        return np.array(self._rows, dtype=float).reshape(-1, 4)

    def occupancy_grid(self) -> OccupancyGrid:
        return self._mapper.grid.to_grid()
