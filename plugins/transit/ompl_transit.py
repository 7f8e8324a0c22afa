"""Transit links planned by OMPL 2.0 (nanobind bindings): RRTConnect / RRT*, optionally car-like.

When to pick ``ompl`` instead of the default ``visibility``: for a point robot the visibility
graph is exact and faster, whereas RRTConnect + simplification returns longer links
(shortcutting cannot change homotopy) and, with OMPL's discrete validity checking, can cut hole
corners (docs/results.md has the comparison). So use ``ompl`` when the robot is car-like
(``turning_radius > 0``: Dubins or Reeds-Shepp links that a non-holonomic base can drive), or
to compare sampling-based links with the exact ones.

How it is made safe and reproducible:

* validity: a three-state occupancy grid precomputed once per area (free / blocked / near the
  boundary); only near-boundary cells fall back to an exact shapely point test. The callback
  always returns a Python ``bool`` (a ``numpy.bool_`` raises ``std::bad_cast`` inside OMPL).
* motions: in 2D an exact segment :class:`~ompl.base.MotionValidator` (shapely ``covers`` on
  the prepared area), so no link cuts a corner; Dubins/Reeds-Shepp use OMPL's own validators at
  a fine resolution on the area shrunk by ``clearance`` (sampled arcs are only checked at their
  states), and every returned link is re-checked exactly against the area; a link
  that fails is re-planned (``attempts``) and then handed to the fallback (``visibility``) or
  refused with :class:`~covplan.errors.PlanningError`.
* headings (car-like): the interface gives points only, so a link starts and ends with the
  headings of the exact point-robot path there (its first and last segment).
* determinism: ``ou.RNG.setSeed`` before every query with a seed derived from the mission seed
  and the query's end points, RRTConnect stops at the first exact solution and RRT* after a
  fixed number of iterations (``time_limit`` is only a safety cap).
* no nanobind leak warnings: every OMPL object lives inside :func:`_plan_link` and only numpy
  arrays leave it. OMPL's console logging is off unless ``COVPLAN_VERBOSE=1``.
* ``ompl`` is imported lazily, so listing plugins stays fast.

Stitching costs (:meth:`OmplTransit.cost_matrix`) come from the visibility graph by default
(``cost_model: visibility``, the exact point-robot length, a lower bound of any drivable link);
``cost_model: planned`` plans every blocked pair with OMPL (slow: 4n x 4n queries).
"""

from __future__ import annotations

import math
import os
import time
import zlib
from typing import Literal

import numpy as np
import shapely
from pydantic import Field
from shapely.geometry import LineString, Polygon

from covplan.errors import PlanningError
from covplan.interfaces import Options, TransitPlanner


class OmplParams(Options):
    planner: Literal["rrtconnect", "rrtstar"] = Field("rrtconnect", description="OMPL planner")
    time_limit: float = Field(1.0, gt=0, description="seconds per link (a safety cap for RRT*)")
    iterations: int = Field(3000, ge=1, description="RRT* iterations per link (reproducible stop)")
    turning_radius: float = Field(0.0, ge=0, description="> 0 plans car-like links of this minimum radius")
    curve: Literal["dubins", "reedsshepp"] = Field("reedsshepp", description="car model when turning_radius > 0")
    grid_resolution: float = Field(
        0.05, gt=0, description="validity grid cell, metres (coarsened to at most 2048 cells a side)"
    )
    motion_resolution: float = Field(0.02, gt=0, description="Dubins/RS motion check step, metres")
    clearance: float | None = Field(
        None, ge=0, description="keep car-like links this far from walls (default: motion_resolution)"
    )
    simplify: bool = Field(True, description="shortcut the raw planner path")
    attempts: int = Field(2, ge=1, description="re-plans with another seed before the fallback")
    fallback: Literal["visibility", "error"] = Field("visibility", description="what a failed link does")
    cost_model: Literal["visibility", "planned"] = Field(
        "visibility", description="stitching costs: exact point-robot lengths, or OMPL-planned lengths"
    )


def _silence(ou) -> None:
    if os.environ.get("COVPLAN_VERBOSE", "") == "1":
        ou.setLogLevel(ou.LOG_INFO)
    else:
        ou.setLogLevel(ou.LOG_NONE)


def _query_seed(seed: int, a: np.ndarray, b: np.ndarray, attempt: int) -> int:
    """A positive 31-bit seed from the mission seed and the query (order-independent results)."""
    h = zlib.crc32(np.round(np.concatenate([a, b]), 9).tobytes())
    return int((seed * 1_000_003 + h * 31 + attempt * 7919) % (2**31 - 2)) + 1


class _Grid:
    """Three-state validity grid: 1 free, 0 blocked, 2 near the boundary (exact test)."""

    def __init__(self, area: Polygon, free, res: float) -> None:
        x0, y0, x1, y1 = area.bounds
        self.x0, self.y0, self.inv = x0 - res, y0 - res, 1.0 / res
        self.nx = int(math.ceil((x1 - x0) / res)) + 3
        self.ny = int(math.ceil((y1 - y0) / res)) + 3
        xs = self.x0 + (np.arange(self.nx) + 0.5) * res
        ys = self.y0 + (np.arange(self.ny) + 0.5) * res
        gx, gy = np.meshgrid(xs, ys)
        half = 0.75 * res  # > half the cell diagonal
        inner = area.buffer(-half)
        outer = area.buffer(half)
        shapely.prepare(inner)
        shapely.prepare(outer)
        state = np.full(gx.shape, 2, dtype=np.uint8)
        state[shapely.contains_xy(inner, gx, gy)] = 1
        state[~shapely.contains_xy(outer, gx, gy)] = 0
        self.cells = state.tobytes()
        self.free = free

    def valid(self, x: float, y: float) -> bool:
        ix = int((x - self.x0) * self.inv)
        iy = int((y - self.y0) * self.inv)
        if ix < 0 or iy < 0 or ix >= self.nx or iy >= self.ny:
            return False
        s = self.cells[iy * self.nx + ix]
        if s == 1:
            return True
        if s == 0:
            return False
        return bool(shapely.contains_xy(self.free, x, y))


def _plan_link(
    a: np.ndarray,
    b: np.ndarray,
    grid: _Grid,
    free,
    bounds: tuple,
    params: OmplParams,
    seed: int,
    yaws: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray | None:
    """One OMPL query; returns (n, 2) points or None. Every OMPL object stays local."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    _silence(ou)
    ou.RNG.setSeed(seed)
    car = params.turning_radius > 0
    space = _state_space(ob, bounds, params)
    ss = og.SimpleSetup(space)
    if car:
        ss.setStateValidityChecker(lambda st: grid.valid(st.getX(), st.getY()))
    else:
        ss.setStateValidityChecker(lambda st: grid.valid(st[0], st[1]))
    si = ss.getSpaceInformation()
    mv = _motion_validator(ob, si, space, params, free)
    si.setMotionValidator(mv)
    s, g = space.allocState(), space.allocState()
    if car:
        s.setXY(float(a[0]), float(a[1]))
        s.setYaw(yaws[0])
        g.setXY(float(b[0]), float(b[1]))
        g.setYaw(yaws[1])
    else:
        s[0], s[1] = float(a[0]), float(a[1])
        g[0], g[1] = float(b[0]), float(b[1])
    ss.setStartAndGoalStates(s, g)
    ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    status = _solve(ob, og, ss, si, params)
    if status != ob.PlannerStatus.EXACT_SOLUTION:
        return None
    if params.simplify:
        ss.simplifySolution()
    path = ss.getSolutionPath()
    xy = _path_points(path, params)
    del path, ss, si, mv, s, g, space
    if len(xy) < 2 or np.linalg.norm(xy[0] - a) > 1e-6 or np.linalg.norm(xy[-1] - b) > 1e-6:
        return None
    xy[0], xy[-1] = a, b
    return xy


def _state_space(ob, bounds: tuple, params: OmplParams):
    """The planning space within ``bounds``: the plane, or Dubins / Reeds-Shepp poses for a
    robot with a turning radius."""
    x0, y0, x1, y1 = bounds
    rb = ob.RealVectorBounds(2)
    rb.setLow(0, x0)
    rb.setLow(1, y0)
    rb.setHigh(0, x1)
    rb.setHigh(1, y1)
    if params.turning_radius > 0:
        r = params.turning_radius
        space = ob.DubinsStateSpace(r) if params.curve == "dubins" else ob.ReedsSheppStateSpace(r)
    else:
        space = ob.RealVectorStateSpace(2)
    space.setBounds(rb)
    return space


def _motion_validator(ob, si, space, params: OmplParams, free):
    """Straight motions are checked exactly against ``free``; curves at their states, every
    ``motion_resolution`` m (OMPL's own Dubins / Reeds-Shepp validators)."""
    if params.turning_radius > 0:
        extent = max(space.getMaximumExtent(), 1e-9)
        si.setStateValidityCheckingResolution(min(0.5, params.motion_resolution / extent))
        if params.curve == "dubins":
            return ob.DubinsMotionValidator(si)
        return ob.ReedsSheppMotionValidator(si)

    class _Exact(ob.MotionValidator):
        def checkMotion(self, s1, s2):  # noqa: N802 - OMPL's name
            return bool(free.covers(LineString([(s1[0], s1[1]), (s2[0], s2[1])])))

    return _Exact(si)


def _solve(ob, og, ss, si, params: OmplParams):
    """Run the chosen planner until the time limit (RRT*: also its iteration budget)."""
    deadline = time.perf_counter() + params.time_limit
    if params.planner == "rrtstar":
        ss.setPlanner(og.RRTstar(si))
        count = [0]

        def stop() -> bool:
            count[0] += 1
            return count[0] > params.iterations or time.perf_counter() > deadline

        return ss.solve(ob.PlannerTerminationCondition(stop))
    ss.setPlanner(og.RRTConnect(si))
    return ss.solve(ob.PlannerTerminationCondition(lambda: time.perf_counter() > deadline))


def _path_points(path, params: OmplParams) -> np.ndarray:
    """The solution's (n, 2) points; a curve interpolated every ``motion_resolution`` m."""
    if params.turning_radius > 0:
        n = max(2, int(math.ceil(path.length() / params.motion_resolution)) + 1)
        path.interpolate(n)
        return np.array([(st.getX(), st.getY()) for st in path.getStates()], dtype=float)
    return np.array([(st[0], st[1]) for st in path.getStates()], dtype=float)


class OmplTransit(TransitPlanner):
    """Sampling-based links (RRTConnect or RRT*) with exact collision checks; car-like with a
    turning radius. Deterministic per mission seed; falls back to ``visibility`` on failure."""

    name = "ompl"
    description = "OMPL RRTConnect/RRT* links (2D exact, or Dubins/Reeds-Shepp with turning_radius > 0)"
    Params = OmplParams

    def prepare(self, area: Polygon, seed: int) -> None:
        from covplan_plugins.transit.visibility import Visibility

        super().prepare(area, seed)
        scale = max(1.0, max(abs(c) for c in area.bounds))
        self._free = area.buffer(1e-7 * scale, join_style="mitre")
        shapely.prepare(self._free)
        grid_area, grid_free = area, self._free
        if self.params.turning_radius > 0:
            # sampled arcs are checked only at their states: keep them a step away from the walls
            clear = self.params.clearance if self.params.clearance is not None else self.params.motion_resolution
            if clear > 0:
                grid_area = area.buffer(-clear)
                grid_free = grid_area.buffer(1e-7 * scale)
                shapely.prepare(grid_free)
        x0, y0, x1, y1 = area.bounds
        res = max(self.params.grid_resolution, max(x1 - x0, y1 - y0) / 2048.0)
        self._grid = _Grid(grid_area, grid_free, res)
        self._bounds = area.bounds
        self._exact = Visibility()
        self._exact.prepare(area, seed)
        self.fallbacks = 0
        self.queries = 0

    def _inside(self, p: np.ndarray) -> bool:
        return bool(self._free.covers(LineString(p)))

    def link(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float).reshape(2)
        b = np.asarray(b, dtype=float).reshape(2)
        self.queries += 1
        if np.allclose(a, b, atol=1e-12):
            return np.array([a, b])
        seg = np.array([a, b])
        if self.params.turning_radius == 0 and self._inside(seg):
            return seg
        yaws = (0.0, 0.0)
        if self.params.turning_radius > 0:
            # headings: those of the shortest point-robot path where it leaves a and reaches b
            vg = self._exact.link(a, b)
            d0, d1 = vg[1] - vg[0], vg[-1] - vg[-2]
            yaws = (math.atan2(d0[1], d0[0]), math.atan2(d1[1], d1[0]))
        for attempt in range(self.params.attempts):
            seed = _query_seed(self.seed, a, b, attempt)
            xy = _plan_link(a, b, self._grid, self._free, self._bounds, self.params, seed, yaws)
            if xy is not None and self._inside(xy):
                return xy
        if self.params.fallback == "visibility":
            self.fallbacks += 1
            return self._exact.link(a, b)
        raise PlanningError(
            f"OMPL ({self.params.planner}) found no valid link from ({a[0]:.3f}, {a[1]:.3f}) to "
            f"({b[0]:.3f}, {b[1]:.3f}) in {self.params.attempts} attempt(s); raise time_limit or use "
            "fallback: visibility"
        )

    def cost(self, a: np.ndarray, b: np.ndarray) -> float:
        if self.params.cost_model == "visibility":
            return self._exact.cost(a, b)
        return super().cost(a, b)

    def cost_matrix(self, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
        exact = self._exact.cost_matrix(sources, targets)
        if self.params.cost_model == "visibility":
            return exact
        s = np.asarray(sources, dtype=float).reshape(-1, 2)
        t = np.asarray(targets, dtype=float).reshape(-1, 2)
        out = exact.copy()
        straight = np.hypot(*(s[:, None, :] - t[None, :, :]).transpose(2, 0, 1))
        for i, j in zip(*np.nonzero((exact > straight + 1e-9) | (self.params.turning_radius > 0)), strict=True):
            p = self.link(s[i], t[j])
            out[i, j] = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
        return out
