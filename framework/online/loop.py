"""The closed loop itself: each control period commands, drives, senses and covers, until a stop reason.

Every control period (``online.dt``): the controller turns the SLAM pose into (v, omega), the
robot drives for ``dt``, its odometry goes to ``slam.predict`` and, at most every
``online.scan_period``, its newest scan to ``slam.correct``. The loop stops when the controller
has finished the path, on the time or distance budget, or on a robot fault (the robot is stopped,
everything recorded so far is kept, then the fault is re-raised).

Outputs in the run directory: ``trajectory.csv`` (appended and flushed row by row, so a crash
keeps what was driven), the online metrics merged into ``metrics.json`` and the figure
``figures/driven.png``. Plugins are found through the registry only; the core never imports
``covplan_plugins``.

The paper's online blocks (Sec. V, Fig. 1) run inside the loop:

* the *area coverage function*: a :class:`covplan.coverage.CoverageGrid` accumulates the swath at
  the estimated poses (``A_cov(t)`` in ``coverage.csv``); before each sweep it tries lateral
  offsets of the sweep and takes the one with the largest delta-A that stays in the free space
  (``corrections`` in ``events.json``);
* the *dynamic area update*: every ``area_update_interval`` the SLAM grid's boundary is registered
  to the mission map by ICP (:func:`covplan.area_update.area_error`); ``E_area > epsilon_th``
  triggers a re-plan over what is left, from the current pose;
* obstacles the map does not know: the next ``block_check_distance`` of the path is checked
  against the SLAM map's occupied cells (inflated by the robot radius); a blocked path re-plans.

Re-plans are logged with their cause and figures in ``replans.json``.

:class:`CoverageLoop` runs the periods and owns the parts, each with its own state and settings
(:class:`~covplan.online.settings.LoopSettings`): the wall reference
(:mod:`~covplan.online.wall_reference`), the guard and the bump recovery
(:mod:`~covplan.online.guard`), the route (:mod:`~covplan.online.route`), re-planning, the area
update and the sweep corrections (:mod:`~covplan.online.replanner`), the stop decisions
(:mod:`~covplan.online.ending`) and the record (:mod:`~covplan.online.recorder`).
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from covplan.coverage import CoverageGrid
from covplan.errors import RobotFault
from covplan.interfaces import Controller, Robot, Slam
from covplan.mission import Mission
from covplan.online.context import Clock
from covplan.online.parts import Parts
from covplan.online.recorder import Recorder, RunLogs, RunResult
from covplan.online.settings import LoopSettings
from covplan.online.world import mission_world, start_pose
from covplan.registry import Registry
from covplan.types import Plan, Pose2D


class CoverageLoop:
    """One online run. ``run()`` = build, begin, ``step()`` until a stop reason, finish.

    :meth:`build` instantiates the plugins the caller did not give; :meth:`begin` resets them and
    builds the parts afresh. ``settings`` tunes the parts (default :class:`LoopSettings`).
    """

    def __init__(
        self,
        mission: Mission,
        plan: Plan,
        out_dir: str | Path | None,
        *,
        figures: bool = True,
        registry: Registry | None = None,
        robot: Robot | None = None,
        slam: Slam | None = None,
        controller: Controller | None = None,
        settings: LoopSettings | None = None,
    ) -> None:
        self.mission = mission
        self.plan = plan
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.figures = figures
        self.registry = registry
        self.robot, self.slam, self.controller = robot, slam, controller
        self.online = mission.online
        self.settings = settings if settings is not None else LoopSettings()
        self.notes: list[str] = []
        self.recorder = Recorder(mission, plan, self.out_dir, figures, self.notes)
        #: called every ``settings.progress_every`` control periods (and once at the end) with a
        #: :class:`covplan.progress.Progress` snapshot; it must be quick and must not raise
        self.progress: Callable[[Any], None] | None = None
        self._stop_requested = False
        self._steps = 0
        # set by build(): the true world and the start pose
        self.world: Any = None
        self.start = Pose2D(0.0, 0.0, 0.0)
        self.parts: Parts | None = None  # built by begin()
        self._last_correct = -math.inf
        self._prev_est = np.zeros(2)

    # ----- setup -------------------------------------------------------------------------

    def build(self) -> None:
        """Instantiate the plugins the caller did not give and configure the robot."""
        from covplan.planner import instantiate

        if self.registry is None and None in (self.robot, self.slam, self.controller):
            from covplan.plugins import default_registry

            self.registry = default_registry()
        if self.robot is None:
            self.robot = instantiate(self.mission, "robot", self.registry)  # type: ignore[assignment]
        if self.slam is None:
            self.slam = instantiate(self.mission, "slam", self.registry)  # type: ignore[assignment]
        if self.controller is None:
            self.controller = instantiate(self.mission, "controller", self.registry)  # type: ignore[assignment]
        self.world = mission_world(self.mission, self.plan)
        self.start = start_pose(self.plan, clearance=self.mission.robot.radius + self.settings.route.follow_margin)
        configure_robot(self.robot, self.world, self.start, self.mission.seed, self.mission.robot.radius)
        # the robot's own world where it has one (extra obstacles of its own): the ground truth
        robot_world = self.robot.world
        if robot_world is not None and not robot_world.is_empty:
            self.world = robot_world

    def begin(self) -> None:
        """Reset SLAM and the controller, open the trajectory file, build the parts and set the
        planned route (robot already connected)."""
        self.slam.reset(self.start, self.mission.seed)
        self.controller.reset(self.plan.path)
        self.recorder.open()
        self._last_correct = -math.inf
        self.parts = p = Parts.build(
            self.mission, self.plan, self.settings, robot=self.robot, slam=self.slam, controller=self.controller,
            start=self.start, clock=Clock(self.robot, self.robot.now()), notes=self.notes,
            registry=self._registry, driven_length=self.recorder.driven_length)
        self._prev_est = np.array([self.start.x, self.start.y])
        p.route.set(list(self.plan.segments), reset=False)
        if self.online.return_to_start:
            p.replanner.append_return()
            self.controller.reset(p.route.path)
        self._record(0.0, 0.0)

    @property
    def coverage(self) -> CoverageGrid | None:
        """The estimated coverage (once begun)."""
        return self.parts.coverage if self.parts is not None else None

    def _registry(self) -> Registry:
        if self.registry is None:
            from covplan.plugins import default_registry

            self.registry = default_registry()
        return self.registry

    # ----- one control period ------------------------------------------------------------

    def step(self) -> str | None:
        """Command, drive ``dt``, sense, record, check. Returns a stop reason or None."""
        if self.controller.done:
            reason = self.parts.ending.route_done()
            if reason is not None:
                return reason
        v, w = self.command()
        self.robot.drive(v, w)
        self.robot.wait(self.online.dt)
        self.sense()
        self._record(v, w)
        self.check_health()
        self.update_coverage()
        self.parts.area_watch.supervise()
        return self.parts.ending.stop_reason()

    def slam_pose(self) -> Pose2D:
        """The SLAM pose, read once per :meth:`sense`."""
        return self.parts.poses.slam()

    def follow_pose(self) -> Pose2D:
        """The SLAM pose, shifted by the wall reference: what the follower steers by."""
        return self.parts.poses.follow()

    def command(self) -> tuple[float, float]:
        """(v, omega) from the controller, or a back-off while recovering from a bump; no forward
        motion the guard refuses."""
        pose = self.follow_pose()
        now = self.robot.now()
        recovering = self.parts.recovery.command(now)
        if recovering is not None:
            if recovering[0] < 0 and self.online.guard and self.parts.guard.blocks(recovering[0]):
                self.parts.recovery.rear_blocked()  # no reversing into what is behind: turn now
                return 0.0, 0.0
            return recovering
        v, w = self.controller.command(pose)
        self.recorder.cte.append(float(self.controller.cross_track_error))
        if v > 0 and self.online.guard and self.parts.guard.blocks(v):
            guard = self.parts.guard
            guard.refused(now)
            if guard.back_off is not None:  # wedged: back off and turn away, as after a bump
                self.parts.recovery.back_off(guard.back_off)
                guard.back_off = None
            return 0.0, w
        self.parts.guard.clear()
        return v, w

    def sense(self) -> None:
        """Odometry into ``slam.predict``; the newest scan into ``slam.correct`` when due; the
        guard and the wall reference read them too."""
        before = self.slam_pose()
        odometry = self.robot.read_odometry()
        self.slam.predict(odometry)
        scan = self.robot.read_scan()
        if scan is not None and scan.t - self._last_correct >= self.online.scan_period - 1e-9:
            self.slam.correct(scan)
            self._last_correct = scan.t
        p = self.parts
        p.poses.sensed()
        p.guard.see(scan, odometry)
        p.wall.absorb_jump(before, odometry, p.poses)
        p.wall.update(scan, p.poses)

    def check_health(self) -> None:
        """Raise RobotFault on reported faults; start a back-off on a new bump."""
        h = self.robot.health()
        if h.faults:
            raise RobotFault("; ".join(h.faults))
        self.parts.recovery.on_health(h)

    def update_coverage(self) -> None:
        """Sweep the swath from the previous estimated position to the current one (A_cov(t)),
        then let the sweep corrections look at the segment the robot is on. After the SLAM moved
        past poses (a loop closure), the coverage is swept again along them first and the wall
        reference starts afresh; the route stays: it is anchored to the mission map."""
        p = self.parts
        last = p.follow_revisions()
        if last is not None:
            self._prev_est = last
        e = self.follow_pose()
        cur = np.array([e.x, e.y])
        self.parts.coverage.sweep(self._prev_est, cur, t=self.parts.clock.elapsed())
        self.parts.trail.add(cur)
        self._prev_est = cur
        self.parts.corrector.maybe_correct()

    def stop_reason(self) -> str | None:
        return self.parts.ending.stop_reason()

    def left_to_cover(self) -> dict[str, Any]:
        return self.parts.ending.left_to_cover()

    def replan(self, cause: str, extra: dict[str, Any] | None = None, urgent: bool = False,
               force: bool = False) -> bool:
        """See :meth:`Replanner.replan <covplan.online.replanner.Replanner.replan>`."""
        return self.parts.replanner.replan(cause, extra, urgent=urgent, force=force)

    @property
    def replans(self) -> list[dict[str, Any]]:
        return self.parts.replanner.replans if self.parts is not None else []

    @property
    def trajectory_corrections(self) -> list[dict[str, Any]]:
        return self.parts.revisions.log if self.parts is not None else []

    # ----- recording and results ---------------------------------------------------------

    def _record(self, v: float, w: float) -> None:
        t = self.parts.clock.elapsed()
        tp = self.robot.true_pose()
        self.recorder.record(t, tp, self.slam_pose(), v, w, follow=self.follow_pose())

    def trajectory(self) -> np.ndarray:
        return self.recorder.trajectory()

    def driven_length(self) -> float:
        return self.recorder.driven_length()

    def metrics(self, reason: str) -> dict[str, Any]:
        """The run's metrics: the drive, the outcome, then the parts' own and the ground truth's."""
        c, p = self.controller, self.parts
        m = self.recorder.metrics(reason, collisions=self.robot.collisions, skipped_legs=len(p.route.skips),
                                  outcome=p.ending.outcome, progress=c.progress, length=c.length)
        m.update({
            "coverage_ratio_estimated": p.coverage.ratio,
            "covered_area_estimated_m2": p.coverage.a_cov,
            "replans": sum(1 for r in p.replanner.replans if not r.get("fill")),
            "fill_routes": p.replanner.fills_adopted,
            "sweep_corrections": sum(1 for r in p.corrector.records if r.get("applied")),
            "guard_stops": len(p.guard.log),
            "back_offs_cut_short": p.recovery.rear_stops,
            "route_cut_m": round(sum(sum(c["cut_m"].values()) for c in p.route.cuts), 3),
            **p.wall.metrics(),
        })
        m.update(self.recorder.ground_truth_metrics(self.world, self.start))
        return m

    def finish(self, reason: str) -> RunResult:
        """Close the trajectory, merge the metrics into metrics.json, write the outputs and figures."""
        self.recorder.close()
        metrics = self.metrics(reason)
        p = self.parts
        logs = RunLogs(replans=p.replanner.replans, area_updates=p.area_watch.updates,
                       corrections=p.corrector.records, route_cuts=p.route.cuts,
                       trajectory_corrections=p.revisions.log, bumps=p.recovery.log, guard=p.guard.log,
                       skips=p.route.skips)
        return self.recorder.finish(reason, metrics, logs=logs, coverage=p.coverage, slam=self.slam,
                                    world=self.world, start=self.start)

    # ----- observers: progress and a requested stop --------------------------------------

    def request_stop(self) -> None:
        """Stop at the end of the current control period with ``stop_reason`` ``interrupted``:
        the robot is stopped and every output written. Safe to call from a signal handler."""
        self._stop_requested = True

    def snapshot(self, reason: str | None = None):
        """The run so far as a :class:`covplan.progress.Progress`."""
        from covplan.progress import Progress

        done, length = self.controller.progress, self.controller.length
        cov = self.coverage
        return Progress(
            t_s=self.parts.clock.elapsed(), wall_s=time.perf_counter() - self.recorder.wall0, steps=self._steps,
            path_done_m=None if done is None else float(done), path_length_m=None if length is None else float(length),
            coverage_ratio=float(cov.ratio) if cov is not None else 0.0,
            replans=len(self.replans), stop_reason=reason,
        )

    def _observed_step(self) -> str | None:
        """:meth:`step`, then the progress observer and the stop request."""
        r = self.step()
        self._steps += 1
        if r is None and self._stop_requested:
            r = "interrupted"
        if self.progress is not None and (r is not None or self._steps % self.settings.progress_every == 0):
            self.progress(self.snapshot(r))
        return r

    # ----- the whole run -----------------------------------------------------------------

    def run(self) -> RunResult:
        self.build()
        reason = "error"
        error: BaseException | None = None
        try:
            with self.robot:
                self.begin()
                try:
                    r = None
                    while r is None:
                        r = self._observed_step()
                    reason = r
                finally:
                    self.robot.stop()
        except RobotFault as exc:
            error, reason = exc, f"robot fault: {exc}"
        except KeyboardInterrupt as exc:
            error, reason = exc, "interrupted"
        finally:
            if self.parts is None:  # it never began (the robot did not connect): nothing to record
                self.recorder.never_began(reason)
            else:
                result = self.finish(reason)
        if error is not None:
            raise error
        return result


def configure_robot(robot: Robot, world: Any, start: Pose2D, seed: int, radius: float) -> None:
    """``robot.configure(world, start, seed)``, plus ``radius=`` (the core's robot.radius) where
    the plugin's ``configure`` takes it (older plugins do not)."""
    kwargs: dict[str, Any] = {}
    try:
        params = inspect.signature(robot.configure).parameters
        if "radius" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()):
            kwargs["radius"] = radius
    except (TypeError, ValueError):
        pass
    robot.configure(world, start, seed, **kwargs)


def run_online(
    mission: Mission,
    plan: Plan,
    out_dir: str | Path | None,
    figures: bool = True,
    *,
    registry: Registry | None = None,
) -> RunResult:
    """Drive ``plan`` with the mission's robot, SLAM and controller; see :class:`CoverageLoop`."""
    return CoverageLoop(mission, plan, out_dir, figures=figures, registry=registry).run()
