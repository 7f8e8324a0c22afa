"""A SLAM's revisions of its past poses (a pose graph's loop closure), as the online loop follows
them: the coverage swept so far is swept again along the corrected trajectory."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from covplan.coverage import CoverageGrid
from covplan.interfaces import Slam
from covplan.online.context import Clock
from covplan.types import Plan


class TrajectoryRevisions:
    """Watches ``slam.trajectory_revision``; on a change that moved past poses by half a coverage
    cell or more, re-sweeps the coverage along the corrected trajectory. Logs each such
    correction in :attr:`log`."""

    def __init__(self, slam: Slam, plan: Plan, clock: Clock) -> None:
        self.slam, self.plan, self.clock = slam, plan, clock
        self.revision = slam.trajectory_revision
        self._rows_seen = np.zeros((0, 4))
        self.log: list[dict[str, Any]] = []

    def changed(self) -> bool:
        return self.slam.trajectory_revision != self.revision

    def follow(self, old: CoverageGrid) -> tuple[CoverageGrid, np.ndarray | None] | None:
        """The coverage swept again along the revised trajectory, and its last position (None
        without poses); None when the revision moved no past pose by half a coverage cell."""
        self.revision = self.slam.trajectory_revision
        tr = np.asarray(self.slam.trajectory(), float).reshape(-1, 4)
        seen, self._rows_seen = self._rows_seen, tr
        n = min(len(seen), len(tr))
        moved = float(np.hypot(*(tr[:n, 1:3] - seen[:n, 1:3]).T).max()) if n else math.inf
        if moved < old.resolution / 2:
            return None  # an optimisation that moved no past pose by half a coverage cell
        coverage = type(old).for_area(self.plan.area, old.width, old.resolution)
        coverage.history = list(old.history)
        for a, b in zip(tr[:-1], tr[1:], strict=False):
            coverage.sweep(a[1:3], b[1:3])
        self.log.append({
            "t": self.clock.elapsed(), "revision": self.revision, "poses": len(tr),
            "moved_max_m": moved if math.isfinite(moved) else None,
            "covered_before_m2": old.a_cov, "covered_after_m2": coverage.a_cov})
        return coverage, (tr[-1, 1:3].copy() if len(tr) else None)
