"""Re-planning: the reachable free space, progress-bounded re-plans of what is left, detours
around what blocks a transit, the dynamic area update and the blocked-path check that trigger
re-plans, and the sideways sweep corrections (delta-A).

* :class:`Replanner` re-plans what is left to cover and can be reached, from the current pose;
* :class:`ReplanBudget` bounds re-plans by the coverage they gain, not by their number;
* :class:`AreaWatch` registers the SLAM map to the mission map every ``area_update_interval``
  (``E_area > epsilon`` re-plans when the reachable space shrank) and checks the route ahead
  against the SLAM map's unexplained obstacles;
* :class:`SweepCorrector` shifts a sweep sideways on entering it when that covers more.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from covplan.coverage import CoverageGrid
from covplan.errors import CovplanError, NothingToCover
from covplan.geometry import dedupe, nearest_inside, overlay, polyline_from
from covplan.interfaces import Controller
from covplan.mission import Mission, OnlineSpec
from covplan.online.context import Clock, Poses
from covplan.online.route import Route, transit_link
from covplan.online.settings import CorrectionSettings, GuardSettings, ReplanSettings, RouteSettings
from covplan.online.slam_map import SlamMap
from covplan.online.trail import Trail, way_back
from covplan.online.wall_reference import WallReference
from covplan.online.world import KnownMap, shapely_line, union_reach
from covplan.registry import Registry
from covplan.types import Plan, Pose2D, Segment


class ReplanBudget:
    """Re-plans are bounded by progress, not by their number: ``online.max_replans`` counts only
    the re-plans after which the coverage did not grow by ``min_gain`` (of the area) before the
    next one, and ``without_gain`` such re-plans in a row give up."""

    def __init__(self, settings: ReplanSettings, *, replan: bool, max_replans: int) -> None:
        self.settings, self.replan, self.max_replans = settings, replan, max_replans
        self.fruitless = 0  # re-plans that gained nothing, over the run
        self.stalled = 0  # the same, in a row
        self._ratio_at_replan = 0.0

    def left(self, ratio: float) -> bool:
        """May the run re-plan now, at covered ``ratio``? Coverage gained since the last re-plan
        ends a stall: re-plans that gained nothing early in a run do not forbid later ones."""
        return self.replan and self.fruitless < self.max_replans and self._stalled_now(ratio) < self.settings.without_gain

    def _stalled_now(self, ratio: float) -> int:
        return 0 if ratio - self._ratio_at_replan >= self.settings.min_gain else self.stalled

    def count(self, ratio: float, previous: bool) -> None:
        """Before a re-plan, at covered ``ratio``: did the coverage grow since the ``previous``
        re-plan (if there was one)?"""
        if previous and ratio - self._ratio_at_replan < self.settings.min_gain:
            self.fruitless += 1
            self.stalled += 1
        else:
            self.stalled = 0
        self._ratio_at_replan = ratio

    def why_not(self) -> str:
        """Why :meth:`left` is False, for the stop reason."""
        if self.stalled >= self.settings.without_gain:
            return f"{self.stalled} re-plans in a row without coverage gain"
        return f"{self.fruitless} re-plans without coverage gain (max_replans)"


class Replanner:
    """Re-plans what is left to cover and can be reached, from the current pose, with the
    mission's planning plugins; links the robot to the new route; logs each re-plan (cause,
    figures, action) in :attr:`replans`. Also re-links a blocked transit (:meth:`detour`) and
    adds the way back to the start (``online.return_to_start``)."""

    def __init__(self, mission: Mission, plan: Plan, settings: RouteSettings, *, budget: ReplanBudget,
                 registry: Callable[[], Registry], controller: Controller, clock: Clock, poses: Poses,
                 slam_map: SlamMap, known: KnownMap, route: Route, coverage: CoverageGrid, start: Pose2D,
                 notes: list[str], trail: Trail | None = None) -> None:
        self.mission, self.plan, self.online, self.settings = mission, plan, mission.online, settings
        self.budget, self.registry, self.controller = budget, registry, controller
        self.clock, self.poses, self.slam_map, self.known = clock, poses, slam_map, known
        self.route, self.coverage, self.start, self.notes = route, coverage, start, notes
        self.trail = trail  # the way the robot came: where no link starts from here, it backs out
        self.replans: list[dict[str, Any]] = []
        #: what the last route's swath was to sweep of what was left, and the part of an earlier
        #: route's that it missed: a part missed by two routes in a row is given up (left out of
        #: later re-plans), so a piece the routes reach for but never sweep (a recess narrower
        #: than the robot's clearance, a leg the guard refuses) does not take re-plan after re-plan
        self.aimed: Polygon | None = None
        self.missed_once: Polygon = Polygon()
        self.given_up: Polygon = Polygon()
        self.fills = 0  # fill rounds tried (see :meth:`fill`)
        self.fills_adopted = 0
        self.filled: Polygon = Polygon()  # the slivers they were for
        self.on_fill_route = False  # the route driven is a fill round's
        self.last_outcome = ""  # of the last call: "planned", "nothing left", "failed" or "refused"
        self.reach_planned: Polygon | None = None  # the reachable space the route was planned in
        self.e_area_base = 0.0  # the area error the route was planned on (see AreaWatch)
        self.e_area_last = 0.0  # the area error last measured
        self._last = -math.inf  # robot time of the last re-plan
        self._last_failed = False  # then even an urgent re-plan waits replan_min_interval
        self._last_rejoin = -math.inf  # robot time of the last re-join (:meth:`rejoin`)
        self._rejoined_to: np.ndarray | None = None  # the points of the segment it linked to
        self._last_pass = -math.inf  # robot time the route last went past a blocked stretch
        #: (key of the SLAM map's unexplained occupied cells, the reachable space computed for them)
        self._reach_cache: tuple[tuple, Polygon] | None = None
        self.reach_reused = 0  # reach() answered from that cache
        #: obstacles the robot was wedged against (discs round their nearest scan point): kept out
        #: of the free space as the map's specks are
        self.keep_out: list[Polygon] = []

    def reach(self, grid, here: np.ndarray, extra_margin: float = 0.0):
        """The free space the robot can reach from ``here`` as the SLAM map ``grid`` shows it
        (see :func:`~covplan.online.world.union_reach`): what re-plans and detours plan in.
        ``extra_margin`` (m) more is kept from the obstacles the mission map does not know."""
        import shapely
        from shapely.geometry import Point

        key = self._reach_key(grid)
        key = None if key is None else (*key, round(extra_margin, 6))
        hit = self._reach_cache
        if key is not None and hit is not None and hit[0] == key and hit[1].covers(Point(here)):
            self.reach_reused += 1
            return hit[1]  # the same unexplained obstacles, the robot in the same piece
        args = (grid, self.obstacle_margin + extra_margin, here, self.mission.robot.radius)
        area = self.known.planning_area
        # the map's specks are where it says (the re-plan's clearance keeps the margin from them);
        # the obstacles the robot was wedged against keep the links' safety margin
        specks = self.known.specks
        if self.keep_out:
            grown = [d.buffer(self.settings.safety_margin, quad_segs=4) for d in self.keep_out]
            specks = shapely.union_all([specks, *grown])
        try:
            out = union_reach(area, *args, mapped=self.known.free, specks=specks, speck_margin=0.0)
            if key is not None and isinstance(out, Polygon):
                self._reach_cache = (key, out)
            return out
        except shapely.errors.GEOSException as exc:
            # a robustness failure of the overlay: once more on a 1 mm grid, else the map's area
            self.notes.append(f"t={self.clock.elapsed():.1f} s: free space overlay failed ({exc}); retried")
            try:
                return shapely.set_precision(union_reach(shapely.set_precision(self.plan.area, 1e-3), *args,
                                                         mapped=self.known.free, specks=None), 1e-3)
            except shapely.errors.GEOSException:
                return self.plan.area

    @property
    def obstacle_margin(self) -> float:
        """What the reachable space keeps from obstacles the map does not know: the part of the
        robot radius plus ``safety_margin`` that a re-plan's own inset from the space's edges
        (half a swath, or the radius plus ``robot.margin``) does not keep already. Both together
        would keep the sweeps a band from the obstacle that no swath covers and the run's account
        calls unreachable."""
        r = self.mission.robot
        inset = max(r.coverage_width / 2.0, r.radius + r.margin)
        return max(0.0, r.radius + self.settings.safety_margin - inset)

    def _reach_key(self, grid) -> tuple | None:
        """What :func:`union_reach` reads of the SLAM map ``grid``: its unexplained occupied cells
        (and where the grid lies). None where that is not the map the SLAM map part holds."""
        if grid is None:
            return None
        um = self.slam_map.unmapped()
        if um is None or um[0] is not grid:
            return None
        import hashlib

        occ = np.asarray(um[1], bool)
        digest = hashlib.blake2b(np.packbits(occ).tobytes(), digest_size=16).digest()
        return (tuple(np.asarray(grid.origin, float).ravel()), float(grid.resolution), occ.shape, digest,
                len(self.keep_out))

    def escape(self, wedge: np.ndarray | None, guard: GuardSettings) -> bool:
        """The robot is wedged against ``wedge`` (the guard's :meth:`~covplan.online.guard.Guard.
        wedge_point`): keep a disc of ``guard.keep_out`` round it out of the free space and re-plan
        from here, at most ``guard.escapes`` times a run. True where that gave a new route, or
        nothing left to cover (a fill route wedged in a recess): the run then ends as a route
        driven to its end does, short by what it names, not "stuck"."""
        from shapely.geometry import Point

        if wedge is None or len(self.keep_out) >= guard.escapes:
            return False
        disc = Point(float(wedge[0]), float(wedge[1])).buffer(max(guard.keep_out, 1e-3), quad_segs=4)
        self.keep_out.append(disc)
        if self.on_fill_route and self._skip_fills_near(disc):
            return True
        self.notes.append(f"t={self.clock.elapsed():.1f} s: wedged against ({wedge[0]:.2f}, {wedge[1]:.2f}): "
                          "kept out of the free space, re-planned round it")
        self.replan(f"wedged against an obstacle at ({wedge[0]:.2f}, {wedge[1]:.2f})", force=True)
        return self.last_outcome in ("planned", "nothing left")

    def _skip_fills_near(self, disc: Polygon) -> bool:
        """On a fill route: go on with its first pass after the current segment that keeps the
        robot radius from ``disc`` (the wedge), linked from here round it; the passes between are
        left. False where no later pass is linked (then a re-plan decides)."""
        segs = self.route.segments
        clear = disc.buffer(self.mission.robot.radius, quad_segs=4)
        for j in range(max(self.route.current(), 0) + 1, len(segs)):
            sg = segs[j]
            if sg.kind != "sweep" or len(sg.points) < 2 or clear.intersects(shapely.LineString(sg.points)):
                continue
            if self._relink(sg.points[0], sg.cell, j) is not None:
                self.notes.append(f"t={self.clock.elapsed():.1f} s: wedged on a fill route: "
                                  f"on with its pass {j} ({len(segs) - j} segment(s) left)")
                return True
        return False

    def link(self, a: np.ndarray, b: np.ndarray, free) -> np.ndarray | None:
        """A transit link from ``a`` to ``b`` in ``free`` (see :func:`~covplan.online.route.transit_link`)."""
        return transit_link(self.mission, self.registry(), a, b, free, self.settings.safety_margin,
                            self.mission.robot.margin)

    def link_from(self, here: np.ndarray, to: np.ndarray, free) -> np.ndarray | None:
        """A link from the robot at ``here`` to ``to`` in ``free``; where none starts there (a
        recess, the keep-out round a wedge), the way the robot came back to where one does
        (:func:`~covplan.online.trail.way_back`), then that link. None where neither is found."""
        link = self.link(here, to, free)
        if link is not None or self.trail is None:
            return link
        back = way_back(self.trail.back_from(here), lambda p: self.link(p, to, free))
        if back is not None:
            self.notes.append(f"t={self.clock.elapsed():.1f} s: no link starts at ({here[0]:.2f}, {here[1]:.2f}): "
                              "backs out along the way it came")
        return back

    def detour(self, k: int) -> bool:
        """Re-link transit ``k`` from the robot to its end around what the SLAM map shows."""
        seg = self.route.segments[k]
        return self._relink(seg.points[-1], seg.cell, k + 1) is not None

    def _relink(self, to: np.ndarray, cell: int, rest: int) -> np.ndarray | None:
        """Make the route a link from the robot to ``to`` (round what the SLAM map shows), then
        the route's segments from ``rest`` on; the link, or None (the route unchanged)."""
        grid, _ = self.slam_map.read()
        e = self.poses.follow()
        here = np.array([e.x, e.y])
        link = self.link_from(here, to, self.reach(grid, here))
        if link is not None:
            self.route.set([Segment("transit", link, cell), *self.route.segments[rest:]], origin=here)
        return link

    def pass_block(self, to_s: float, cause: str) -> bool:
        """Go past a blocked stretch of the route: link the robot, round what the SLAM map shows,
        to the route's point ``to_s`` m along it, the route from there on kept; what the stretch
        was to sweep waits for a re-plan, as a skipped leg's area does. A blocked route is a local
        matter: a re-plan of all that is left would re-order the whole floor from here (and leave
        the cells it breaks off half swept). False where re-planning is off, a pass came within the
        last second (the way round is blocked too), or no link reaches the point (then a re-plan)."""
        now = self.clock.now()
        if not self.online.replan or now - self._last_pass < 1.0:
            return False
        segs, ends = self.route.segments, self.route.ends
        k = int(np.searchsorted(ends, to_s, side="left"))
        if not len(segs) or k >= len(segs) or not len(segs[k].points):
            return False
        self._last_pass = now
        path = self.route.path
        cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
        start = float(ends[k - 1]) if k > 0 else 0.0
        before = np.array([np.interp(start, cum, path[:, 0]), np.interp(start, cum, path[:, 1])])
        seg = segs[k]
        local = to_s - start - float(np.linalg.norm(seg.points[0] - before))  # past the jump onto it
        rest = Segment(seg.kind, polyline_from(seg.points, local), seg.cell)
        grid, _ = self.slam_map.read()
        e = self.poses.follow()
        here = np.array([e.x, e.y])
        link = self.link_from(here, rest.points[0], self.reach(grid, here))
        if link is None:
            return False
        progress = self.controller.progress or 0.0
        self.route.set([Segment("transit", link, seg.cell), *([rest] if len(rest.points) > 1 else []),
                        *segs[k + 1:]], origin=here)
        t = now - self.clock.t0
        self.replans.append({"t": t, "cause": cause, "pose": [e.x, e.y, e.theta], "action": "went past the blocked stretch",
                             "segment": k, "passed_m": float(to_s - progress), "covered_ratio": self.coverage.ratio,
                             "new_route_m": float(np.linalg.norm(np.diff(link, axis=0), axis=1).sum())})
        self.notes.append(f"t={t:.1f} s: went past {to_s - progress:.1f} m of the route the SLAM map blocks ({cause})")
        return True

    def rejoin(self, cause: str) -> bool:
        """Link the robot to the start of the route's next segment, the rest of the route kept:
        a robot pushed off its route (a skipped leg, a guard stop) goes on with the plan, and only
        what it left of the current segment waits for a re-plan. A segment the last re-join linked
        to and the robot did not reach is passed over: the link to it was refused or left, and
        linking to it again would repeat that (its area waits for a re-plan, as a skipped leg's).
        False where there is no next segment or no link to it, re-planning is off, or a re-join
        came within ``replan_min_interval`` (then a re-plan)."""
        now = self.clock.now()
        if not self.online.replan or now - self._last_rejoin < self.online.replan_min_interval:
            return False
        self._last_rejoin = now
        k = self.route.current()
        segs = self.route.segments
        if k < 0 or k + 1 >= len(segs):
            return False
        nxt, passed = k + 1, None
        if self._rejoined_to is not None and same_points(segs[nxt].points, self._rejoined_to):
            passed, nxt = nxt, nxt + 1
            if nxt >= len(segs):
                return False
        if not len(segs[nxt].points):
            return False
        e = self.poses.follow()
        target = np.array(segs[nxt].points, float)
        link = self._relink(target[0], segs[nxt].cell, nxt)
        if link is None:
            return False
        self._rejoined_to = target
        t = now - self.clock.t0
        record = {"t": t, "cause": cause, "pose": [e.x, e.y, e.theta], "action": "re-joined the route",
                  "segment": nxt, "covered_ratio": self.coverage.ratio,
                  "new_route_m": float(np.linalg.norm(np.diff(link, axis=0), axis=1).sum())}
        what = f"re-joined the route at segment {nxt} ({cause})"
        if passed is not None:
            record["passed_over"] = passed
            what += f", past segment {passed}, which the last re-join did not reach"
        self.replans.append(record)
        self.notes.append(f"t={t:.1f} s: {what}")
        return True

    def append_return(self) -> None:
        """A transit from the route's end back to the start, for the loop-closure figures."""
        if not len(self.route.path):
            return
        end = self.route.path[-1]
        home = np.array([self.start.x, self.start.y])
        if np.linalg.norm(end - home) < 1e-6:
            return
        link = self.link(end, home, self.plan.area)
        if link is None:
            self.notes.append("no way back to the start was found: the route ends where it ends")
            return
        self.route.set([*self.route.segments, Segment("transit", link)], reset=False)

    def replan(self, cause: str, extra: dict[str, Any] | None = None, urgent: bool = False,
               force: bool = False, driven: bool = False) -> bool:
        """Re-plan what is left to cover and can be reached, from the current pose.

        ``urgent`` (a blocked path) waits one second after the previous re-plan, not
        ``replan_min_interval``; ``force`` does not wait; ``driven``: the route was driven to its
        end, so what it was to sweep and did not counts as missed (see :attr:`aimed`). Sets
        :attr:`last_outcome`: "planned", "nothing left", "failed" or "refused".
        """
        now = self.clock.now()
        self.last_outcome = "refused"
        if not self.budget.left(self.coverage.ratio):
            return False
        wait = 0.0 if force else (1.0 if urgent and not self._last_failed else self.online.replan_min_interval)
        if now - self._last < wait:
            return False
        self._last = now
        self.budget.count(self.coverage.ratio, previous=bool(self.replans))
        e = self.poses.follow()  # the mission frame the route is in
        here = np.array([e.x, e.y])
        t_wall = time.perf_counter()
        self.slam_map.refresh()
        grid, _ = self.slam_map.read()
        self.e_area_base = self.e_area_last
        width = self.mission.robot.coverage_width
        # unmapped obstacles keep obstacle_margin (with the re-plan's inset: radius + safety_margin)
        covered = self.coverage.covered_polygon()
        reach = self.reach(grid, here)
        if driven:
            self._count_missed(covered, width)
        left = reach.difference(covered) if not covered.is_empty else reach
        if not self.given_up.is_empty:
            left = left.difference(self.given_up)
        segments, planned, failed = self._plan_left(here, reach, left)
        self.aimed = aimed_at(segments, left, width)
        pieces = pieces_left(left, width)
        if segments and not failed and pieces and self.aimed.area < width * width:
            # the route sweeps none of what is left (recesses its clearance keeps it out of):
            # driving it gains nothing, so what is left is given up now, not after the budget
            self._give_up(shapely.union_all(pieces), f"the re-planned route ({sum(sg.length for sg in segments):.1f} m) "
                          f"sweeps none of the {sum(p.area for p in pieces):.2f} m^2 left")
            segments, self.last_outcome = [], "nothing left"
        record: dict[str, Any] = {
            "t": now - self.clock.t0,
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
        if not self.given_up.is_empty:
            record["given_up_m2"] = self.given_up.area
        if failed:
            record["failures"] = failed[:5]
        self.reach_planned = reach
        if failed:
            self.last_outcome = "failed"
        elif segments:
            self.last_outcome = "planned"
        if not segments and not failed and not (force or urgent) and self.on_fill_route and not self.controller.done:
            # a fill route passes slivers no re-plan is for: a re-plan with nothing left in
            # pieces worth a cell (an area update, a deviation) leaves it to be driven on; a
            # blocked one (an obstacle on the route ahead) does not
            record["action"] = "kept the fill route"
            self.replans.append(record)
            return False
        return self._adopt(record, segments, failed, here, cause, planned)

    def fill(self) -> bool:
        """Once a route leaves nothing in pieces worth a re-plan: a route of single passes over
        the slivers of what is left (:func:`~covplan.online.fills.fill_passes`), the pieces given
        up on included, at most ``fill_rounds`` times a run; then one close-in round at
        ``close_in_margin`` (see :class:`~covplan.online.settings.ReplanSettings`). Each sliver
        a fill route is for leaves the later ordinary rounds (it is passed once, covered or not).
        True where such a route was adopted."""
        s = self.budget.settings
        if not self.online.replan:
            return False
        margin = self.mission.robot.margin
        close_in = s.close_in_margin is not None and s.close_in_margin < margin
        while self.fills < s.fill_rounds + int(close_in):
            self.fills += 1
            last = self.fills > s.fill_rounds
            if self._fill_round(s.close_in_margin if last else margin, close_in=last):
                return True
        return False

    def _fill_round(self, margin: float, close_in: bool) -> bool:
        """One fill round (see :meth:`fill`) whose passes keep ``margin`` beyond the radius from
        the edges of the reachable space; ``close_in``: over all that is left, the slivers earlier
        rounds were for included."""
        from covplan.drivable import SpaceLinker
        from covplan.online.fills import fill_passes, ordered
        from covplan.planner import instantiate

        s = self.budget.settings
        t_wall = time.perf_counter()
        e = self.poses.follow()
        here = np.array([e.x, e.y])
        self.slam_map.refresh()
        grid, _ = self.slam_map.read()
        robot = self.mission.robot
        # the close-in margin is for the mapped walls: an obstacle only the SLAM map shows keeps
        # robot.margin, as in the other rounds (its edge is known no better than the pose)
        reach = self.reach(grid, here, extra_margin=max(0.0, robot.margin - margin) if close_in else 0.0)
        try:
            covered = self.coverage.covered_polygon()
            left = reach.difference(covered) if not covered.is_empty else reach
            if not close_in and not self.filled.is_empty:
                left = left.difference(self.filled)
            centres = reach.buffer(-(robot.radius + margin), quad_segs=4)
            passes = ordered(fill_passes(left, centres, robot.coverage_width, s.fill_min_area), here)
            linker = SpaceLinker(lambda: instantiate(self.mission, "transit", self.registry()), reach, robot.radius,
                                 self.settings.safety_margin, self.mission.seed, least=margin)
            segments: list[Segment] = []
            at, aimed = here, []
            for p in passes:
                link = self.link_from(here, p.points[0], reach) if not segments else linker(at, p.points[0])
                if link is None:
                    continue
                segments += [Segment("transit", link), Segment("sweep", p.points)]
                aimed.append(p.sliver)
                at = p.points[-1]
        except shapely.errors.GEOSException as exc:  # a robustness failure must not lose the run's end
            self.notes.append(f"t={self.clock.elapsed():.1f} s: fill round {self.fills} failed ({exc}): none driven")
            return False
        if not segments:
            return False
        slivers = shapely.union_all(aimed)
        self.filled = slivers if self.filled.is_empty else self.filled.union(slivers)
        self.aimed = None  # a fill's misses are not counted against the re-plans
        self.last_outcome = "planned"
        kind = f"close-in round at {margin:g} m" if close_in else f"fill round {self.fills}"
        cause = f"{kind}: {len(aimed)} sliver(s), {slivers.area:.2f} m^2"
        record = {"t": self.clock.now() - self.clock.t0, "cause": cause, "pose": [e.x, e.y, e.theta],
                  "covered_ratio": self.coverage.ratio, "pieces_left": len(aimed), "cells_planned": 0,
                  "remaining_m2": float(slivers.area), "new_route_m": float(sum(sg.length for sg in segments)),
                  "planning_wall_s": time.perf_counter() - t_wall, "fill": True, "margin_m": margin}
        self.fills_adopted += 1
        adopted = self._adopt(record, segments, [], here, cause, 0, margin=margin)
        self.on_fill_route = adopted
        return adopted

    def _count_missed(self, covered, width: float) -> None:
        """The part of :attr:`aimed` still uncovered (pieces a quarter swath wide and a swath's
        square or more): where the route before missed it too, it is given up."""
        if self.aimed is None or self.aimed.is_empty:
            return
        again, self.missed_once = missed_again(self.aimed, covered, self.missed_once, width)
        if not again.is_empty:
            self._give_up(again, f"{again.area:.2f} m^2 that two routes were to sweep and did not")

    def _give_up(self, region, what: str) -> None:
        """Leave ``region`` out of later re-plans (:attr:`given_up`), with a note saying ``what``."""
        self.given_up = region if self.given_up.is_empty else self.given_up.union(region)
        self.notes.append(f"t={self.clock.elapsed():.1f} s: {what}: given up")

    def _plan_left(self, here: np.ndarray, reach, left) -> tuple[list[Segment], int, list[str]]:
        """(segments, cells planned, failures) of a plan over ``left`` in ``reach``, linked from
        ``here``; sets :attr:`last_outcome` to "nothing left" when nothing is worth a sweep."""
        from covplan.planner import instantiate, plan_area

        width = self.mission.robot.coverage_width
        reg = self.registry()
        segments: list[Segment] = []
        planned, failed = 0, []

        def worth_sweeping(cell: Polygon) -> bool:
            """A cell still worth a pattern: a fair part of it is not yet covered."""
            return cell.intersection(left).area > max(0.05 * cell.area, width * width)

        decomposer = instantiate(self.mission, "decomposition", reg)
        narrowed = getattr(decomposer, "narrowed", None)  # a choosing decomposer: what the plan chose
        if callable(narrowed) and self.plan.chosen:
            decomposer = narrowed(self.plan.chosen)

        def plan_over(space: Polygon, keep_cell) -> Plan:
            return plan_area(
                simplified_space(space, self.settings.safety_margin), nearest_inside(space, here, inset=1e-3),
                decomposer=decomposer,
                pattern=instantiate(self.mission, "pattern", reg).replanning(),
                stitcher=instantiate(self.mission, "stitching", reg),
                transit=instantiate(self.mission, "transit", reg),  # type: ignore[arg-type]
                spacing=self.mission.robot.spacing, width=width, seed=self.mission.seed,
                clearance=self.mission.robot.radius + self.mission.robot.margin, check=False,
                keep_cell=keep_cell,
            )

        try:
            try:
                sub = plan_over(reach, worth_sweeping)
            except (NothingToCover, CovplanError):
                # no cell of the reachable space has a fair share left, yet a piece of a swath's
                # square or more is: plan over the nearest such piece, grown by half a swath
                piece = nearest_piece(left, here, width)
                if piece is None:
                    raise
                around = piece.buffer(width / 2.0, quad_segs=4).intersection(reach)
                parts = [g for g in getattr(around, "geoms", [around]) if isinstance(g, Polygon) and not g.is_empty]
                if not parts:
                    raise
                sub = plan_over(max(parts, key=lambda g: g.intersection(piece).area), None)
            link = self.link_from(here, sub.path[0], reach)
            if link is None:
                raise CovplanError("the re-planned route cannot be reached from the current pose")
            segments.append(Segment("transit", link))
            segments.extend(sub.segments)
            planned = len(sub.cells)
        except NothingToCover:
            self.last_outcome = "nothing left"  # an empty route finishes the run
        except CovplanError as exc:
            failed.append(str(exc))
        except Exception as exc:  # noqa: BLE001 - a planner's fault must not end the drive: it is reported
            failed.append(f"{type(exc).__name__} in the planner: {exc}")
        return segments, planned, failed

    def _adopt(self, record: dict[str, Any], segments: list[Segment], failed: list[str], here: np.ndarray,
               cause: str, planned: int, margin: float | None = None) -> bool:
        """Log the re-plan and make its route the one driven, cut where its centre comes nearer
        the walls than the radius plus ``margin`` (default ``robot.margin``); a failed one keeps
        the current route while there is one (rather than stop with area left to cover)."""
        if failed and len(self.route.path) and not self.controller.done:
            record["action"] = "kept the current route"
            self._last_failed = True
            self.replans.append(record)
            self.notes.append(f"t={record['t']:.1f} s: re-plan ({cause}) failed ({failed[0]}): kept the current route")
            return False
        self._last_failed = bool(failed)
        self.on_fill_route = False
        self._rejoined_to = None
        record["action"] = {"planned": "new route", "nothing left": "nothing left to cover",
                            "failed": "no route"}.get(self.last_outcome, "")
        self.replans.append(record)
        self.notes.append(f"t={record['t']:.1f} s: re-plan ({cause}): {planned} cell(s), {record['new_route_m']:.1f} m")
        margin = self.mission.robot.margin if margin is None else margin
        if self.online.return_to_start:
            self.route.set(segments, reset=False, origin=here, margin=margin)
            self.append_return()
            self.controller.reset(self.route.path)
        else:
            self.route.set(segments, origin=here, margin=margin)
        if not segments:
            self.controller.reset(np.array([here, here]))
        return True


def same_points(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two segments' polylines are the same (same vertices, to a micrometre)."""
    return len(a) > 0 and a.shape == b.shape and bool(np.allclose(a, b, rtol=0.0, atol=1e-6))


def aimed_at(segments: list[Segment], left, width: float) -> Polygon:
    """What a route's swath is to sweep of ``left``: its pieces a swath's square or more."""
    from covplan.metrics import swath

    pts = [sg.points for sg in segments if len(sg.points)]
    if not pts or left.is_empty:
        return Polygon()
    xy = np.vstack(pts)
    if len(xy) < 2:
        return Polygon()
    return shapely.union_all(pieces_left(swath(xy, width).intersection(left), width))


def missed_again(aimed, covered, missed_before, width: float):
    """(what of ``aimed`` is still uncovered and was missed before too, what is missed now):
    the uncovered part in pieces a quarter swath wide and a swath's square or more, the part
    missed twice in pieces of a quarter of that."""
    missed = aimed.difference(covered) if not covered.is_empty else aimed
    missed = shapely.union_all(pieces_left(missed.buffer(-width / 4).buffer(width / 4), width))
    if missed.is_empty or missed_before.is_empty:
        return Polygon(), missed
    again = missed.intersection(missed_before)
    return shapely.union_all([g for g in shapely.get_parts(again) if g.area >= width * width / 4]), missed


def pieces_left(left, width: float) -> list[Polygon]:
    """The pieces of ``left`` (what is still to cover) of a swath's square or more."""
    return [g for g in getattr(left, "geoms", [left]) if isinstance(g, Polygon) and g.area >= width * width]


def nearest_piece(left, here: np.ndarray, width: float) -> Polygon | None:
    """The piece of ``left`` nearest ``here`` of those of a swath's square or more
    (:func:`pieces_left`); None where there is none."""
    from shapely.geometry import MultiPolygon

    from covplan.area_update import reachable_component

    pieces = pieces_left(left, width)
    return reachable_component(MultiPolygon(pieces), here) if pieces else None


class AreaWatch:
    """What triggers a re-plan while driving: the dynamic area update (every
    ``area_update_interval``), the blocked-path check (every half second) and a large deviation
    from the path. Logs each area update in :attr:`updates`."""

    def __init__(self, online: OnlineSpec, *, plan: Plan, radius: float, epsilon: float, controller: Controller,
                 clock: Clock, poses: Poses, slam_map: SlamMap, route: Route, replanner: Replanner,
                 start: Pose2D, wall: WallReference | None = None) -> None:
        self.online, self.plan, self.radius, self.epsilon = online, plan, radius, epsilon
        self.wall = wall  # takes each registration into its map alignment
        self.controller, self.clock, self.poses, self.slam_map = controller, clock, poses, slam_map
        self.route, self.replanner, self.start = route, replanner, start
        self.updates: list[dict[str, Any]] = []
        self._last_update = clock.now()
        self._last_block_check = -math.inf

    def supervise(self) -> None:
        """The dynamic area update and the blocked-path check; either may re-plan."""
        now = self.clock.now()
        if now - self._last_update >= self.online.area_update_interval:
            self._last_update = now
            self.area_update()
        if now - self._last_block_check >= 0.5:
            self._last_block_check = now
            if self.path_blocked():
                cause = "blocked path: the SLAM map shows an obstacle on the route ahead"
                clear = self.clear_after()
                if clear is None or not self.replanner.pass_block(clear, cause):
                    self.replanner.replan(cause, urgent=True)
        cte = abs(float(self.controller.cross_track_error))
        if cte > self.online.deviation_tolerance:
            cause = f"deviation: {cte:.2f} m from the path"
            if not self.replanner.rejoin(cause):
                self.replanner.replan(cause)

    def area_update(self) -> None:
        """Register the SLAM map to the mission map (E_area); re-plan when it grew by more than
        epsilon since the route was planned and the reachable space shrank by as much."""
        from covplan.area_update import area_error

        grid, _ = self.slam_map.read()
        if grid is None:
            return
        rp = self.replanner
        e = self.poses.follow()
        upd = area_error(grid, self.plan.area, np.array([e.x, e.y]))
        base = rp.e_area_base
        rec = {"t": self.clock.elapsed(), **upd.as_dict(), "epsilon_m2": self.epsilon, "e_area_base_m2": base}
        if self.wall is not None:
            rec["aligned"] = self.wall.align(upd.transform, n_inliers=upd.n_inliers, rms=upd.rms, spread=upd.spread,
                                             applied=self.slam_map.shift, at=self.poses.slam())
        self.updates.append(rec)
        rp.e_area_last = upd.e_area
        # E_area measured against the map the current route was planned on: a discrepancy
        # already planned around (at the last re-plan) does not trigger again
        if upd.e_area - base <= self.epsilon:
            return
        # a real map's walls are noisy: E_area grows with every wiggle the SLAM boundary has and
        # the map's outline has not. Re-plan only when the space the robot can reach shrank
        # (an obstacle, a closed door) by more than epsilon since the route was planned
        reach = rp.reach(grid, np.array([e.x, e.y]))
        if rp.reach_planned is None:
            rp.reach_planned = rp.reach(None, np.array([self.start.x, self.start.y]))
        lost_space = rp.reach_planned.difference(reach)
        lost = float(lost_space.area)
        rec["reach_lost_m2"] = lost
        if lost <= self.epsilon:
            rec["action"] = "no re-plan: the reachable free space is unchanged"
            return
        # only what the route ahead would drive through: free space lost elsewhere (a room behind
        # a door the route does not take, an obstacle where it does not go) leaves the route as
        # good as it was, and a re-plan of all that is left would re-order the floor for nothing
        on_route = self.lost_on_route(lost_space)
        rec["reach_lost_on_route_m2"] = on_route
        if on_route <= self.epsilon:
            rec["action"] = "no re-plan: the free space lost lies off the route ahead"
            return
        if rp.replan(
            f"area error {upd.e_area:.2f} m^2 (+{upd.e_area - base:.2f} since the last plan) > epsilon {self.epsilon:.2f} m^2, "
            f"{lost:.2f} m^2 of free space lost",
            extra={**upd.as_dict(), "reach_lost_m2": lost},
        ):
            rp.e_area_base = upd.e_area

    def lost_on_route(self, lost_space) -> float:
        """The area (m^2) of ``lost_space`` within the robot's radius of the route ahead."""
        progress = self.controller.progress
        if progress is None or len(self.route.path) < 2:
            return float(lost_space.area)
        ahead = dedupe(polyline_from(self.route.path, progress))
        if len(ahead) < 2:
            return 0.0
        return float(lost_space.intersection(shapely.LineString(ahead).buffer(self.radius, quad_segs=4)).area)

    def path_blocked(self) -> bool:
        """True when the next stretch of the route crosses an occupied cell of the SLAM map."""
        progress = self.controller.progress
        if progress is None or not len(self.route.path):
            return False
        um = self.slam_map.unmapped()
        if um is None:
            return False
        grid, occ, _ = um
        samples = self._samples(progress + self.radius, progress + self.online.block_check_distance, grid.resolution)
        if samples is None:
            return False
        pts = samples[1]
        # the footprint, in cells: the most occupied samples under any one offset of it
        r = int(math.ceil(self.radius / grid.resolution))
        dx, dy = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
        disc = (dx * dx + dy * dy) <= r * r
        offsets = np.column_stack([dx[disc], dy[disc]])
        c = grid.world_to_cell(pts)[:, None, :] + offsets[None, :, :]
        ok = grid.in_grid(c)
        hit = np.zeros(ok.shape, dtype=bool)
        hit[ok] = occ[c[..., 1][ok], c[..., 0][ok]]
        return int(hit.sum(axis=0).max()) >= 2

    def _samples(self, lo: float, hi: float, step: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(arc lengths, points) of the route every ``step`` m from ``lo`` to ``hi`` (its end at
        most); None where that is empty."""
        path = self.route.path
        s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
        if hi <= lo or lo >= s[-1]:
            return None
        at = np.arange(lo, min(hi, s[-1]), step)
        return at, np.column_stack([np.interp(at, s, path[:, 0]), np.interp(at, s, path[:, 1])])

    def clear_after(self) -> float | None:
        """The arc length (m along the route) where :meth:`Replanner.pass_block` rejoins the
        route: its first point past the first one whose footprint meets an unmapped obstacle of
        the SLAM map that lies clear of them by the radius plus the links' safety margin (a link
        can end there) and from which a robot's diameter of the route clears them by the radius
        (the guard lets it drive on). None where the route has no such point within
        :data:`PASS_SEARCH` m past the checked stretch, or no obstacle meets the footprint."""
        progress = self.controller.progress
        um = self.slam_map.unmapped()
        if progress is None or um is None or um[2] is None or not len(self.route.path):
            return None
        grid, _, tree = um
        lo = progress + self.radius
        samples = self._samples(lo, lo + self.online.block_check_distance + PASS_SEARCH, grid.resolution)
        if samples is None:
            return None
        at, pts = samples
        near, _ = tree.query(grid.world_to_cell(pts).astype(float))
        near = near * grid.resolution
        touched = np.flatnonzero(near <= self.radius)
        if not len(touched):
            return None
        drivable = near > self.radius
        linkable = near > self.radius + self.replanner.settings.safety_margin
        run = int(math.ceil(2 * self.radius / grid.resolution))
        for j in np.flatnonzero(linkable[touched[0]:]) + touched[0]:
            if j + run <= len(drivable) and drivable[j:j + run].all():
                return float(at[j])
        return None


#: how far (m) past the checked stretch a blocked route is searched for a point to rejoin it at
PASS_SEARCH = 5.0


def correction_space(area: Polygon, radius: float, clearance: float):
    """Where a shifted sweep may run: ``area`` shrunk by the robot radius plus ``clearance`` (the
    guard's lookahead and a hair: a shifted sweep the guard would stop is no gain), prepared."""
    import shapely

    free = area.buffer(-(radius + clearance))
    shapely.prepare(free)
    return free


class SweepCorrector:
    """delta-A maximisation (``online.coverage_correction``): entering a sweep, shift it sideways
    by the offset of ``online.correction_offsets`` that covers the most (with the next sweep of the
    same cell), if that beats the unshifted sweep and keeps clear of the walls. Logs every sweep it
    looked at in :attr:`records`."""

    def __init__(self, online: OnlineSpec, settings: CorrectionSettings, *, plan: Plan, radius: float,
                 clock: Clock, poses: Poses, route: Route, coverage: CoverageGrid,
                 slam_map: SlamMap | None = None) -> None:
        self.online, self.settings, self.plan, self.radius = online, settings, plan, radius
        self.clock, self.poses, self.route, self.coverage = clock, poses, route, coverage
        self.slam_map = slam_map
        self.records: list[dict[str, Any]] = []

    def blocked(self, a: np.ndarray, b: np.ndarray) -> bool:
        """A shifted sweep from ``a`` to ``b`` would come nearer than the radius and the clearance
        to the mission map's walls (:attr:`free`) or to an obstacle the SLAM map shows that the
        mission map does not (the path check would then re-plan it away at once)."""
        if not self.free.covers(shapely_line(a, b)):
            return True
        if self.slam_map is None:
            return False
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / 0.05)) + 1)
        d = self.slam_map.clearance(a + (b - a) * np.linspace(0.0, 1.0, n)[:, None])
        return d is not None and bool((d < self.radius + self.settings.clearance).any())

    def maybe_correct(self) -> None:
        """Entering a sweep, shift it sideways if that covers more."""
        if not self.online.coverage_correction:
            return
        route = self.route
        k = route.current()
        if k == route.index or k < 0 or k >= len(route.segments):
            return
        route.index = k
        seg = route.segments[k]
        if seg.kind != "sweep" or len(seg.points) != 2:
            return
        p, q = seg.points
        offsets = np.asarray(self.online.correction_offsets, dtype=float)
        following = next((sg for sg in route.segments[k + 1:] if sg.kind == "sweep" and len(sg.points) == 2
                          and sg.cell == seg.cell), None)
        then = (following.points[0], following.points[1]) if following is not None else None
        base_gain = self.coverage.gain(p, q) if then is None else self.coverage.gain_with(p, q, then)
        off, gain = self.coverage.best_offset(
            p, q, offsets, blocked=self.blocked, then=then
        )
        t = self.clock.elapsed()
        record = {"t": t, "segment": k, "offset_m": off, "gain_m2": gain, "gain_unshifted_m2": base_gain}
        if off != 0.0 and gain > base_gain * 1.02 + 1e-3:
            d = q - p
            normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
            shifted = [*route.segments]
            shifted[k] = Segment("sweep", np.array([p + off * normal, q + off * normal]), seg.cell)
            if k + 1 < len(shifted) and len(shifted[k + 1].points):
                nxt = shifted[k + 1].points.copy()
                nxt[0] = q + off * normal
                shifted[k + 1] = Segment(shifted[k + 1].kind, nxt, shifted[k + 1].cell)
            e = self.poses.follow()
            rest = shifted[k:]
            # only the shifted sweep and the segment after it are new: the rest was set before
            route.set(rest, origin=np.array([e.x, e.y]), prepared_from=2)
            route.index = 0
            record["applied"] = True
        else:
            record["applied"] = False
        self.records.append(record)

    @cached_property
    def free(self):
        """Where a shifted sweep may run (see :func:`correction_space`)."""
        return correction_space(self.plan.area, self.radius, self.settings.clearance)


def simplified_space(space: Polygon, tolerance: float) -> Polygon:
    """``space`` after Douglas-Peucker within ``tolerance`` (the buffered, band-grown outline of
    a closed door leaves notches that split a room into slivers), with its holes (the obstacles
    and the margin kept from them) whole again: a chord across a hole's rounded corner would
    bring the sweeps nearer the obstacle than the margin."""
    simple = space.simplify(tolerance)
    if not space.interiors or not isinstance(simple, Polygon) or simple.is_empty:
        return simple
    holes = shapely.union_all([Polygon(r) for r in space.interiors])
    out = overlay(simple, holes, "difference")
    parts = [g for g in shapely.get_parts(out) if isinstance(g, Polygon) and not g.is_empty]
    return max(parts, key=lambda g: g.area) if parts else simple
