"""The SLAM map as the online loop reads it: the grid in the mission frame, refreshed at most once
per simulated second, and the occupied cells the mission map does not explain."""

from __future__ import annotations

import dataclasses

import numpy as np

from covplan.interfaces import Slam
from covplan.online.context import Clock
from covplan.online.wall_reference import WallReference
from covplan.online.world import KnownMap


class SlamMap:
    """The back-end's occupancy grid, shifted by the wall reference, and what it shows that the
    mission map does not (with a k-d tree over those cells, for the guard's clearance)."""

    def __init__(self, slam: Slam, clock: Clock, wall: WallReference, known: KnownMap) -> None:
        self._slam, self._clock, self._wall, self._known = slam, clock, wall, known
        self._grid: tuple | None = None  # (time read, grid, states)
        self.shift = np.zeros(2)  # the wall reference's shift the grid was last read with
        self._unmapped: tuple | None = None  # (states, grid, mask, tree)

    def read(self):
        """(grid, states) of the SLAM map, refreshed at most once per simulated second; (None,
        None) for a back-end without a map.

        The grid is shifted by the wall reference (the follower's pose less the SLAM pose), so that
        it lies in the frame the route and the mission map are in: a SLAM map a little rotated
        about the start is off by that much across a corridor far away, which would read as
        unmapped obstacles along the walls.
        """
        now = self._clock.now()
        cached = self._grid
        if cached is None or now - cached[0] >= 1.0:
            try:
                grid = self._slam.occupancy_grid()
                fix = self._wall.fix
                self.shift = fix.copy()
                if fix.any():
                    # into the mission frame near the robot, as the follower sees it
                    grid = dataclasses.replace(grid, origin=(grid.origin[0] + float(fix[0]),
                                                             grid.origin[1] + float(fix[1])))
                cached = (now, grid, grid.states())
            except Exception:  # noqa: BLE001 - a back-end without a map
                cached = (now, None, None)
            self._grid = cached
        return cached[1], cached[2]

    def refresh(self) -> None:
        """Read the back-end's map again on the next :meth:`read` (before a re-plan)."""
        self._grid = None

    def unmapped(self):
        """(grid, mask, tree) of the SLAM map's occupied cells that the mission map does not
        explain (see :func:`~covplan.area_update.unmapped_occupied`), with a k-d tree over their
        (ix, iy) indices (None when there are none); once per map refresh. The mapped walls are
        guarded against exactly, with the map's own edges: the SLAM grid blurs them by a cell or so."""
        grid, states = self.read()
        if grid is None or states is None:
            return None
        cached = self._unmapped
        if cached is None or cached[0] is not states:
            from scipy.spatial import cKDTree

            from covplan.area_update import unmapped_occupied

            occ = unmapped_occupied(grid, self._known.free, states=states)
            iy, ix = np.nonzero(occ)
            tree = cKDTree(np.column_stack([ix, iy])) if len(ix) else None
            cached = (states, grid, occ, tree)
            self._unmapped = cached
        return cached[1:]

    def clearance(self, points: np.ndarray) -> np.ndarray | None:
        """Metres from the cell of each of ``points`` to the nearest unmapped occupied cell (the
        Euclidean distance transform of the map at those cells), or None when there is none or a
        point lies off the grid."""
        um = self.unmapped()
        if um is None or um[2] is None:
            return None
        grid, _, tree = um
        c = grid.world_to_cell(points)
        if not grid.in_grid(c).all():
            return None
        d, _ = tree.query(c)
        return d * grid.resolution
