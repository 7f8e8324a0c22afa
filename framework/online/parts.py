"""The parts of one online run, built together (each with its own state and settings) and wired
to what each needs of the others."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from covplan.coverage import CoverageGrid
from covplan.interfaces import Controller, Robot, Slam
from covplan.mission import Mission
from covplan.online.context import Clock, Poses
from covplan.online.ending import RunEnd
from covplan.online.guard import BumpRecovery, Guard
from covplan.online.replanner import AreaWatch, ReplanBudget, Replanner, SweepCorrector
from covplan.online.revisions import TrajectoryRevisions
from covplan.online.route import Route
from covplan.online.settings import LoopSettings
from covplan.online.slam_map import SlamMap
from covplan.online.trail import Trail
from covplan.online.wall_reference import WallReference
from covplan.online.world import KnownMap
from covplan.registry import Registry
from covplan.types import Plan, Pose2D


@dataclass
class Parts:
    """Everything one run keeps besides the plugins and the record."""

    clock: Clock
    coverage: CoverageGrid
    known: KnownMap
    wall: WallReference
    poses: Poses
    slam_map: SlamMap
    route: Route
    replanner: Replanner
    guard: Guard
    recovery: BumpRecovery
    corrector: SweepCorrector
    area_watch: AreaWatch
    ending: RunEnd
    revisions: TrajectoryRevisions
    trail: Trail

    @classmethod
    def build(cls, mission: Mission, plan: Plan, settings: LoopSettings, *, robot: Robot, slam: Slam,
              controller: Controller, start: Pose2D, clock: Clock, notes: list[str],
              registry: Callable[[], Registry], driven_length: Callable[[], float]) -> Parts:
        """The parts of a run that begins now (the robot connected, SLAM and the controller reset)."""
        from covplan.area_update import default_epsilon
        from covplan.drivable import SpaceLinker, footprint_space
        from covplan.planner import instantiate

        s, online = settings, mission.online
        radius, width = mission.robot.radius, mission.robot.coverage_width
        coverage = CoverageGrid.for_area(plan.area, width, online.coverage_resolution)
        sweeps = [float(np.linalg.norm(ln[1] - ln[0])) for p in plan.patterns for ln in p.lines]
        epsilon = online.epsilon_th or default_epsilon(sweeps, width)
        known = KnownMap(mission, plan, start)
        drives: dict[float, tuple[Any, Any]] = {}

        def drive_at(margin: float) -> tuple[Any, Any]:
            """Where the centre fits at the radius plus ``margin`` (the piece the start is in) and
            the linker of the gaps cut there: the robot's margin for routes, less for close-in fills."""
            if margin not in drives:
                space = footprint_space(known.free, radius + margin, near=np.array([start.x, start.y]))
                linker = SpaceLinker(lambda: instantiate(mission, "transit", registry()), known.free, radius,
                                     s.route.safety_margin, mission.seed, least=margin)
                drives[margin] = (space, linker)
            return drives[margin]

        drive_space, drive_linker = drive_at(mission.robot.margin)
        wall = WallReference(known.walls, s.wall, enabled=online.wall_reference, alignment=s.alignment)
        poses = Poses(slam, wall)
        slam_map = SlamMap(slam, clock, wall, known)
        route = Route(controller, robot, clock, poses, known, radius, s.route, drive_space, drive_linker, drive_at)
        trail = Trail()
        budget = ReplanBudget(s.replan, replan=online.replan, max_replans=online.max_replans)
        rp = Replanner(mission, plan, s.route, budget=budget, registry=registry, controller=controller,
                       clock=clock, poses=poses, slam_map=slam_map, known=known, route=route, coverage=coverage,
                       start=start, notes=notes, trail=trail)
        guard = Guard(s.guard, dt=online.dt, radius=radius, controller=controller, robot=robot, clock=clock,
                      poses=poses, slam_map=slam_map, all_walls=known.all_walls, route=route, detour=rp.detour,
                      notes=notes)
        recovery = BumpRecovery(s.recovery, controller=controller, robot=robot, clock=clock, poses=poses,
                                route=route, notes=notes)
        corrector = SweepCorrector(online, s.correction, plan=plan, radius=radius, clock=clock, poses=poses,
                                   route=route, coverage=coverage, slam_map=slam_map)
        area_watch = AreaWatch(online, plan=plan, radius=radius, epsilon=epsilon, controller=controller,
                               clock=clock, poses=poses, slam_map=slam_map, route=route, replanner=rp, start=start,
                               wall=wall)
        ending = RunEnd(mission, plan, robot=robot, controller=controller, clock=clock, poses=poses,
                        coverage=coverage, slam_map=slam_map, route=route, recovery=recovery, guard=guard, replanner=rp,
                        driven_length=driven_length)
        return cls(clock, coverage, known, wall, poses, slam_map, route, rp, guard, recovery, corrector,
                   area_watch, ending, TrajectoryRevisions(slam, plan, clock), trail)

    def follow_revisions(self) -> np.ndarray | None:
        """After the SLAM moved past poses: the coverage swept again along them and the wall
        reference afresh (see :class:`TrajectoryRevisions`). Returns the position the coverage now
        ends at, None when nothing changed."""
        if not self.revisions.changed():
            return None
        followed = self.revisions.follow(self.coverage)
        if followed is None:
            return None
        self.set_coverage(followed[0])
        self.wall.restart()
        self.trail.clear()  # recorded in the poses the SLAM has since moved
        return followed[1]

    def set_coverage(self, coverage: CoverageGrid) -> None:
        """Every part that reads the coverage reads ``coverage`` from now on."""
        self.coverage = coverage
        self.replanner.coverage = self.corrector.coverage = self.ending.coverage = coverage
