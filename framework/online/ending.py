"""How an online run ends: the stop reasons checked every period, what happens once the route is
driven (re-plan what is left, or end), and an honest account of what is left when it ends short."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from covplan.coverage import CoverageGrid
from covplan.interfaces import Controller, Robot
from covplan.mission import Mission
from covplan.online.context import Clock, Poses
from covplan.online.guard import BumpRecovery, Guard
from covplan.online.replanner import Replanner
from covplan.online.route import Route
from covplan.online.slam_map import SlamMap
from covplan.types import Plan


class RunEnd:
    """Decides when the run stops and says how it went (:attr:`outcome`: ``run_outcome``,
    ``target_met`` and, for a run that ended short, what is left and why)."""

    def __init__(self, mission: Mission, plan: Plan, *, robot: Robot, controller: Controller, clock: Clock,
                 poses: Poses, coverage: CoverageGrid, slam_map: SlamMap, route: Route, recovery: BumpRecovery,
                 guard: Guard, replanner: Replanner, driven_length: Callable[[], float]) -> None:
        self.mission, self.plan, self.online = mission, plan, mission.online
        self.robot, self.controller, self.clock, self.poses = robot, controller, clock, poses
        self.coverage, self.slam_map, self.route = coverage, slam_map, route
        self.recovery, self.guard = recovery, guard
        self.replanner, self.driven_length = replanner, driven_length
        self.outcome: dict[str, Any] = {}

    def stop_reason(self) -> str | None:
        """After a period: the reason to stop (target met, a budget, stuck), else None."""
        online = self.online
        if self.controller.done:
            return None  # the next step decides (route_done): re-plan what is left, or end
        if self.robot.recording_ended:  # a replayed recording is over
            return "end of recording"
        if online.coverage_target < 1.0 and self.coverage.ratio >= online.coverage_target:
            self.outcome = {"run_outcome": "target met", "target_met": True}
            return f"coverage target ({online.coverage_target:g})"
        if self.clock.elapsed() >= online.max_duration:
            return self.short(f"time budget ({online.max_duration:g} s)", "given up")
        if online.max_distance is not None and self.driven_length() >= online.max_distance:
            return self.short(f"distance budget ({online.max_distance:g} m)", "given up")
        if self.recovery.stuck:
            return self.short(f"stuck ({self.recovery.bumps_here} bumps without progress)", "blocked")
        if self.guard.stuck:
            if self.replanner.escape(self.guard.wedge_point(), self.guard.settings):
                self.guard.escaped()
                return None
            return self.short(f"stuck ({self.guard.stops_at_spot} guard stops at one spot)", "blocked")
        return None

    def route_done(self) -> str | None:
        """The route is driven: re-plan over what is left to cover from here (the legs skipped on
        the way are part of it), or end the run with an honest reason. None: a new route."""
        online, rp = self.online, self.replanner
        if online.coverage_target < 1.0 and self.coverage.ratio >= online.coverage_target:
            self.outcome = {"run_outcome": "target met", "target_met": True}
            return f"coverage target ({online.coverage_target:g})"
        left = self.left_to_cover()
        if not left["left_m2"]:
            if rp.fill() and not self.controller.done:
                return None  # the slivers the swaths left, once each
            self.outcome = {"run_outcome": "target met", "target_met": True, **left}
            return "finished"
        if not online.replan:
            return self.short("finished short", "given up", "re-planning is off")
        if not rp.budget.left(self.coverage.ratio):
            return self.short("finished short", "given up", rp.budget.why_not())
        rp.replan(f"route driven with {left['left_m2']:.2f} m^2 in {left['pieces_left']} piece(s) left",
                  force=True, driven=True)
        outcome = rp.last_outcome
        if outcome == "planned" and not self.controller.done:
            return None
        if outcome == "nothing left" and rp.fill() and not self.controller.done:
            return None  # the slivers the swaths left, once each
        if outcome == "nothing left" and rp.given_up.area >= self.mission.robot.coverage_width ** 2:
            return self.short("finished short", "given up",
                              f"{rp.given_up.area:.2f} m^2 of it the routes could not sweep: missed by two "
                              "in a row, or out of a re-planned route's reach")
        if outcome == "nothing left":
            self.outcome = {"run_outcome": "target met", "target_met": True, **left,
                            "note": "what is left is no cell worth a sweep"}
            return "finished"
        why = "; ".join(rp.replans[-1].get("failures", [])[:1]) if rp.replans else ""
        return self.short("finished short", "blocked", f"no route to what is left ({why or outcome})")

    def left_to_cover(self) -> dict[str, Any]:
        """What the estimated coverage leaves: pieces of the free space the robot can reach at
        least a swath squared (after an opening by a quarter swath, so slivers along covered
        edges do not count), and what lies beyond that space (``unreachable_m2``)."""
        width = self.mission.robot.coverage_width
        covered = self.coverage.covered_polygon()
        e = self.poses.follow()
        try:
            grid, _ = self.slam_map.read()
            reach = self.replanner.reach(grid, np.array([e.x, e.y]))
        except Exception:  # noqa: BLE001 - a failed geometry must not lose the run's end
            reach = self.plan.area

        def pieces(region) -> list:
            if not covered.is_empty:
                region = region.difference(covered)
            region = region.buffer(-width / 4).buffer(width / 4)
            return [g for g in getattr(region, "geoms", [region]) if isinstance(g, Polygon) and g.area >= width * width]

        try:
            inside = pieces(reach)
            beyond = pieces(self.plan.area.difference(reach.buffer(1e-6)))
        except Exception:  # noqa: BLE001 - GEOS robustness: measured on a 1 mm grid instead
            import shapely

            covered = shapely.set_precision(covered, 1e-3)
            reach = shapely.set_precision(reach, 1e-3)
            inside = pieces(reach)
            beyond = pieces(shapely.set_precision(self.plan.area, 1e-3).difference(reach))
        return {"left_m2": float(sum(g.area for g in inside)), "pieces_left": len(inside),
                "unreachable_m2": float(sum(g.area for g in beyond)),
                "skipped_legs": len(self.route.skips)}

    def short(self, head: str, why: str, detail: str = "") -> str:
        """A stop reason for a run that ended short of its target, naming what is left and why
        (``why``: "unreachable", "blocked" or "given up")."""
        try:
            left = self.left_to_cover()
        except Exception:  # noqa: BLE001
            left = {"left_m2": math.nan, "pieces_left": 0, "unreachable_m2": math.nan}
        if left.get("left_m2") == 0.0 and not left.get("pieces_left"):
            # stopped (a budget) just as the last of it was swept: nothing reachable is left
            self.outcome = {"run_outcome": "target met", "target_met": True, **left}
            return f"{head}: nothing reachable left to cover"
        parts = [f"{left['left_m2']:.2f} m^2 in {left['pieces_left']} piece(s) left, {why}"]
        if detail:
            parts[0] += f" ({detail})"
        if left.get("unreachable_m2", 0) and left["unreachable_m2"] >= 0.01:
            parts.append(f"{left['unreachable_m2']:.2f} m^2 unreachable (beyond passages the robot cannot pass or blocked)")
        self.outcome = {"run_outcome": "short", "target_met": False, "short_why": why, **left}
        return f"{head}: " + "; ".join(parts)
